// Configuration of the Flamingo actor-critic (docs/design/flamingo.md): every size of the vision
// encoder, the Perceiver Resampler, the gated cross-attention blocks, the heads and the GPT-2 LM,
// plus the LM training mode and the media/BatchNorm modes. Serialised to JSON for checkpoint
// metadata.
//
// Presets:
// - distilgpt2 (the paper): d = 768, 6 LM blocks, cross-attention after blocks 0 and 3
//   (cross_attn_every 3), symbolic vision trunk 768 wide, resampler depth 2 with 64 latents,
//   8 heads x 64, ff x4, num_media_embeds 129 (the authors' default was 16, which fits
//   abstract histories of up to 7 subgoals only; 129 = 1 + 128 holds the full history of any
//   episode of the testing levels' 128-step limit).
// - small (the CPU default): the PyTorch yardstick's `small` LM (torch_ref.py LM_CONFIGS):
//   d = 128, 4 GPT-2 blocks, 4 heads of 32, GPT-2 vocabulary and 1024 positions;
//   cross-attention after blocks 0 and 3 (cross_attn_every 3, as distilgpt2 and the
//   yardstick), vision trunk 128 wide (= d, so no projection), resampler depth 1 with 16
//   latents, 4 heads x 32, ff x4, num_media_embeds 129 (1 + 128: a full history of 128 steps,
//   or 64 subgoals of abstract history). The yardstick's own defaults for the resampler are depth 2
//   and 64 latents: run it with --perceiver-depth 1 --latents 16 to compare like with like.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "vlmhrl/model/gpt2.h"

namespace vlmhrl::model {

// docs/design/flamingo.md §3.7. kRandomInit: HF random init (docs/design/gpt2.md §4.5), everything
// trains. kTuneAll: imported GPT-2 weights, everything trains. kFrozenAll: imported GPT-2 weights,
// every LM parameter is frozen (only vision, resampler, cross-attention and heads train).
enum class LmMode { kRandomInit, kTuneAll, kFrozenAll };
// docs/design/flamingo.md §3.3: attend to all media so far (the paper) or only to the most recent
// one.
enum class MediaMode { kAllPrevious, kOnlyImmediate };
// docs/design/high-level-policy.md §6.4. kBatchStats: BatchNorm normalises with the statistics of
// the images of the forward call (the authors' train mode). kRunningStats: BatchNorm normalises
// with its running statistics, so every image is encoded independently of its batch and rollout
// outputs equal update outputs exactly (with dropout 0).
enum class BnMode { kBatchStats, kRunningStats };
// kSymbolic: BabyAI 7x7x3 encoding (uint8 object/colour/state). kRgb: an RGB agent-view image
// of rgb_size x rgb_size x 3 uint8 (rgb_size a multiple of 7, e.g. 56 or 147).
enum class VisionInput { kSymbolic, kRgb };

std::string_view to_string(LmMode mode);
std::string_view to_string(MediaMode mode);
std::string_view to_string(BnMode mode);
std::string_view to_string(VisionInput input);
LmMode parse_lm_mode(std::string_view s);            // "random_init" | "tune_all" | "frozen_all"
MediaMode parse_media_mode(std::string_view s);      // "all_previous" | "only_immediate"
BnMode parse_bn_mode(std::string_view s);            // "batch_stats" | "running_stats"
VisionInput parse_vision_input(std::string_view s);  // "symbolic" | "rgb"

struct FlamingoVisionConfig {
  VisionInput input = VisionInput::kSymbolic;
  // Channels of the conv trunk; when different from the model width d, a bias-free Linear
  // width -> d maps each of the 49 tokens to d.
  int width = 768;
  int bow_max_value = 147;  // BOW embedding rows per channel (3 channels: 441 rows)
  int rgb_size = 56;        // kRgb only: side of the square input image, a multiple of 7
  float bn_momentum = 0.1f;
  float bn_eps = 1e-5f;
  BnMode bn_mode = BnMode::kBatchStats;
  bool operator==(const FlamingoVisionConfig&) const = default;
};

struct FlamingoResamplerConfig {
  int depth = 2;
  int heads = 8;
  int dim_head = 64;
  int num_latents = 64;
  int num_media_embeds = 129;  // images per episode; more is an error
  int ff_mult = 4;
  bool operator==(const FlamingoResamplerConfig&) const = default;
};

struct FlamingoCrossAttnConfig {
  int every = 3;  // a gated block after LM block i when i % every == 0
  int heads = 8;
  int dim_head = 64;
  int ff_mult = 4;
  MediaMode media_mode = MediaMode::kAllPrevious;
  bool operator==(const FlamingoCrossAttnConfig&) const = default;
};

struct FlamingoHeadsConfig {
  int num_actions = 84;  // the full subgoal set (docs/design/high-level-policy.md §6.1)
  int hidden = 64;
  bool operator==(const FlamingoHeadsConfig&) const = default;
};

struct FlamingoConfig {
  Gpt2Config lm = Gpt2Config::distilgpt2();
  LmMode lm_mode = LmMode::kRandomInit;
  FlamingoVisionConfig vision;
  FlamingoResamplerConfig resampler;
  FlamingoCrossAttnConfig xattn;
  FlamingoHeadsConfig heads;

  static FlamingoConfig distilgpt2();
  static FlamingoConfig small();
  static FlamingoConfig preset(std::string_view name);  // "distilgpt2" | "small"

  int d() const { return lm.n_embd; }
  // Number of gated cross-attention blocks: ceil(n_layer / every).
  int num_xattn_blocks() const;
  // 49 for both vision inputs.
  static constexpr int kTokensPerImage = 49;
  // Bytes of one image: 147 (symbolic) or rgb_size^2 * 3.
  int64_t image_bytes() const;
  // Throws std::invalid_argument naming the field and the value.
  void validate() const;

  std::string to_json() const;
  // Missing keys keep the values of the distilgpt2 preset; unknown enum strings throw.
  static FlamingoConfig from_json(std::string_view json);
  bool operator==(const FlamingoConfig&) const = default;
};

}  // namespace vlmhrl::model
