// FlamingoConfig presets, validation and JSON.
#include "vlmhrl/model/flamingo/config.h"

#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

namespace vlmhrl::model {

std::string_view to_string(LmMode mode) {
  switch (mode) {
    case LmMode::kRandomInit:
      return "random_init";
    case LmMode::kTuneAll:
      return "tune_all";
    case LmMode::kFrozenAll:
      return "frozen_all";
  }
  return "?";
}
std::string_view to_string(MediaMode mode) {
  return mode == MediaMode::kAllPrevious ? "all_previous" : "only_immediate";
}
std::string_view to_string(BnMode mode) {
  return mode == BnMode::kBatchStats ? "batch_stats" : "running_stats";
}
std::string_view to_string(VisionInput input) {
  return input == VisionInput::kSymbolic ? "symbolic" : "rgb";
}

namespace {
[[noreturn]] void bad_enum(const char* field, std::string_view s, const char* allowed) {
  throw std::invalid_argument(std::string("flamingo config: ") + field + " \"" + std::string(s) +
                              "\" is not one of " + allowed);
}
}  // namespace

LmMode parse_lm_mode(std::string_view s) {
  if (s == "random_init") return LmMode::kRandomInit;
  if (s == "tune_all") return LmMode::kTuneAll;
  if (s == "frozen_all") return LmMode::kFrozenAll;
  bad_enum("lm_mode", s, "random_init, tune_all, frozen_all");
}
MediaMode parse_media_mode(std::string_view s) {
  if (s == "all_previous") return MediaMode::kAllPrevious;
  if (s == "only_immediate") return MediaMode::kOnlyImmediate;
  bad_enum("media_mode", s, "all_previous, only_immediate");
}
BnMode parse_bn_mode(std::string_view s) {
  if (s == "batch_stats") return BnMode::kBatchStats;
  if (s == "running_stats") return BnMode::kRunningStats;
  bad_enum("bn_mode", s, "batch_stats, running_stats");
}
VisionInput parse_vision_input(std::string_view s) {
  if (s == "symbolic") return VisionInput::kSymbolic;
  if (s == "rgb") return VisionInput::kRgb;
  bad_enum("vision.input", s, "symbolic, rgb");
}

FlamingoConfig FlamingoConfig::distilgpt2() {
  return FlamingoConfig{};
}

FlamingoConfig FlamingoConfig::small() {
  FlamingoConfig c;
  // The PyTorch yardstick's `small` LM (shared/bench/pytorch-yardstick/torch_ref.py): 4 blocks,
  // 128 wide, 4 heads of 32. Gpt2Config::small() (256 wide) is the stand-alone GPT-2 preset.
  c.lm = Gpt2Config::small();
  c.lm.n_embd = 128;
  c.lm.n_head = 4;
  c.vision.width = 128;
  c.resampler.depth = 1;
  c.resampler.heads = 4;
  c.resampler.dim_head = 32;
  c.resampler.num_latents = 16;
  c.resampler.num_media_embeds = 129;
  c.xattn.every = 3;
  c.xattn.heads = 4;
  c.xattn.dim_head = 32;
  return c;
}

FlamingoConfig FlamingoConfig::preset(std::string_view name) {
  if (name == "distilgpt2") return distilgpt2();
  if (name == "small") return small();
  throw std::invalid_argument("flamingo: unknown preset \"" + std::string(name) +
                              "\" (expected distilgpt2 or small)");
}

int FlamingoConfig::num_xattn_blocks() const {
  return xattn.every > 0 ? (lm.n_layer + xattn.every - 1) / xattn.every : 0;
}

int64_t FlamingoConfig::image_bytes() const {
  return vision.input == VisionInput::kSymbolic
             ? 7 * 7 * 3
             : static_cast<int64_t>(vision.rgb_size) * vision.rgb_size * 3;
}

void FlamingoConfig::validate() const {
  lm.validate();
  const auto positive = [](const char* field, int v) {
    if (v <= 0)
      throw std::invalid_argument(std::string("flamingo config: ") + field +
                                  " must be positive, got " + std::to_string(v));
  };
  positive("vision.width", vision.width);
  positive("vision.bow_max_value", vision.bow_max_value);
  if (vision.bow_max_value > 256)
    throw std::invalid_argument("flamingo config: vision.bow_max_value " +
                                std::to_string(vision.bow_max_value) + " exceeds 256 (uint8)");
  if (vision.input == VisionInput::kRgb && (vision.rgb_size <= 0 || vision.rgb_size % 7 != 0))
    throw std::invalid_argument("flamingo config: vision.rgb_size " +
                                std::to_string(vision.rgb_size) +
                                " must be a positive multiple of 7");
  if (!(vision.bn_momentum >= 0.0f && vision.bn_momentum <= 1.0f))
    throw std::invalid_argument("flamingo config: vision.bn_momentum must be in [0, 1]");
  if (!(vision.bn_eps > 0.0f))
    throw std::invalid_argument("flamingo config: vision.bn_eps must be positive");
  positive("resampler.depth", resampler.depth);
  positive("resampler.heads", resampler.heads);
  positive("resampler.dim_head", resampler.dim_head);
  positive("resampler.num_latents", resampler.num_latents);
  positive("resampler.num_media_embeds", resampler.num_media_embeds);
  positive("resampler.ff_mult", resampler.ff_mult);
  positive("xattn.every", xattn.every);
  positive("xattn.heads", xattn.heads);
  positive("xattn.dim_head", xattn.dim_head);
  positive("xattn.ff_mult", xattn.ff_mult);
  positive("heads.num_actions", heads.num_actions);
  positive("heads.hidden", heads.hidden);
}

std::string FlamingoConfig::to_json() const {
  nlohmann::ordered_json j;
  j["format"] = "vlmhrl-flamingo-config/1";
  j["lm"] = nlohmann::ordered_json::parse(lm.to_json());
  j["lm_mode"] = to_string(lm_mode);
  j["vision"] = {{"input", to_string(vision.input)},      {"width", vision.width},
                 {"bow_max_value", vision.bow_max_value}, {"rgb_size", vision.rgb_size},
                 {"bn_momentum", vision.bn_momentum},     {"bn_eps", vision.bn_eps},
                 {"bn_mode", to_string(vision.bn_mode)}};
  j["resampler"] = {{"depth", resampler.depth},
                    {"heads", resampler.heads},
                    {"dim_head", resampler.dim_head},
                    {"num_latents", resampler.num_latents},
                    {"num_media_embeds", resampler.num_media_embeds},
                    {"ff_mult", resampler.ff_mult}};
  j["xattn"] = {{"every", xattn.every},
                {"heads", xattn.heads},
                {"dim_head", xattn.dim_head},
                {"ff_mult", xattn.ff_mult},
                {"media_mode", to_string(xattn.media_mode)}};
  j["heads"] = {{"num_actions", heads.num_actions}, {"hidden", heads.hidden}};
  return j.dump();
}

FlamingoConfig FlamingoConfig::from_json(std::string_view text) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(std::string("flamingo config: invalid JSON: ") + e.what());
  }
  if (!j.is_object()) throw std::invalid_argument("flamingo config: JSON is not an object");
  FlamingoConfig c;
  try {
    if (j.contains("lm")) c.lm = Gpt2Config::from_json(j["lm"].dump());
    if (j.contains("lm_mode")) c.lm_mode = parse_lm_mode(j["lm_mode"].get<std::string>());
    if (j.contains("vision")) {
      const auto& v = j["vision"];
      if (v.contains("input")) c.vision.input = parse_vision_input(v["input"].get<std::string>());
      c.vision.width = v.value("width", c.vision.width);
      c.vision.bow_max_value = v.value("bow_max_value", c.vision.bow_max_value);
      c.vision.rgb_size = v.value("rgb_size", c.vision.rgb_size);
      c.vision.bn_momentum = v.value("bn_momentum", c.vision.bn_momentum);
      c.vision.bn_eps = v.value("bn_eps", c.vision.bn_eps);
      if (v.contains("bn_mode")) c.vision.bn_mode = parse_bn_mode(v["bn_mode"].get<std::string>());
    }
    if (j.contains("resampler")) {
      const auto& r = j["resampler"];
      c.resampler.depth = r.value("depth", c.resampler.depth);
      c.resampler.heads = r.value("heads", c.resampler.heads);
      c.resampler.dim_head = r.value("dim_head", c.resampler.dim_head);
      c.resampler.num_latents = r.value("num_latents", c.resampler.num_latents);
      c.resampler.num_media_embeds = r.value("num_media_embeds", c.resampler.num_media_embeds);
      c.resampler.ff_mult = r.value("ff_mult", c.resampler.ff_mult);
    }
    if (j.contains("xattn")) {
      const auto& x = j["xattn"];
      c.xattn.every = x.value("every", c.xattn.every);
      c.xattn.heads = x.value("heads", c.xattn.heads);
      c.xattn.dim_head = x.value("dim_head", c.xattn.dim_head);
      c.xattn.ff_mult = x.value("ff_mult", c.xattn.ff_mult);
      if (x.contains("media_mode"))
        c.xattn.media_mode = parse_media_mode(x["media_mode"].get<std::string>());
    }
    if (j.contains("heads")) {
      const auto& h = j["heads"];
      c.heads.num_actions = h.value("num_actions", c.heads.num_actions);
      c.heads.hidden = h.value("hidden", c.heads.hidden);
    }
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(std::string("flamingo config: ") + e.what());
  }
  c.validate();
  return c;
}

}  // namespace vlmhrl::model
