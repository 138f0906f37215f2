#include "vlmhrl/skills/checkpoint.h"

#include <nlohmann/json.hpp>
#include <span>
#include <stdexcept>
#include <vector>

#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::skills {

namespace {

void add_store(model::SafetensorsWriter& w, model::ParamStore& ps) {
  for (size_t i = 0; i < ps.count(); ++i) {
    const model::ParamInfo& info = ps.info(static_cast<int>(i));
    std::vector<int64_t> shape(info.shape.begin(), info.shape.begin() + info.ndim);
    w.add_f32(info.name, shape,
              std::span<const float>(ps.data() + info.offset, static_cast<size_t>(info.numel)));
  }
}

}  // namespace

std::string acmodel_config_json() {
  nlohmann::json j = {{"arch", "bow_endpool_res"}, {"instr_arch", "gru"},
                      {"image_dim", kChannels},    {"instr_dim", kChannels},
                      {"memory_dim", kChannels},   {"num_actions", kNumActions},
                      {"word_rows", kWordRows},    {"bow_max_value", kBowMaxValue}};
  return j.dump();
}

void save_checkpoint(const std::filesystem::path& path, ACModel& model, const Vocab& vocab,
                     const Metadata& metadata, model::Adam* adam) {
  model::SafetensorsWriter w;
  w.set_metadata("format", "vlmhrl-skill/1");
  w.set_metadata("config", acmodel_config_json());
  w.set_metadata("vocab", vocab.to_json());
  for (const auto& [k, v] : metadata) w.set_metadata(k, v);
  add_store(w, model.params());
  add_store(w, model.buffers());
  if (adam) {
    const size_t n = model.params().size();
    w.add_f32("adam.m", {static_cast<int64_t>(n)}, std::span<const float>(adam->m(), n));
    w.add_f32("adam.v", {static_cast<int64_t>(n)}, std::span<const float>(adam->v(), n));
    w.set_metadata("adam_steps", std::to_string(adam->steps()));
  }
  if (!path.parent_path().empty()) std::filesystem::create_directories(path.parent_path());
  w.write(path);
}

Metadata load_checkpoint(const std::filesystem::path& path, ACModel& model, Vocab& vocab,
                         model::Adam* adam) {
  const auto file = model::SafetensorsFile::open(path);
  const auto& meta = file.metadata();
  auto cfg = meta.find("config");
  if (cfg != meta.end() &&
      nlohmann::json::parse(cfg->second) != nlohmann::json::parse(acmodel_config_json())) {
    throw std::runtime_error(path.string() + ": config " + cfg->second +
                             " differs from this network's " + acmodel_config_json());
  }
  model::LoadParamsOptions opt;
  opt.allow_unexpected = true;  // the other store's tensors and the optimizer state
  model::load_params(file, model.params(), opt);
  model::load_params(file, model.buffers(), opt);
  model.params_changed();
  auto voc = meta.find("vocab");
  if (voc == meta.end()) throw std::runtime_error(path.string() + ": no vocab in __metadata__");
  vocab = Vocab::from_json(voc->second);
  if (adam && file.find("adam.m") && file.find("adam.v")) {
    const size_t n = model.params().size();
    const auto m = file.read_f32("adam.m");
    const auto v = file.read_f32("adam.v");
    if (m.size() != n || v.size() != n) {
      throw std::runtime_error(path.string() + ": Adam state has " + std::to_string(m.size()) +
                               " values, expected " + std::to_string(n));
    }
    std::copy(m.begin(), m.end(), adam->m());
    std::copy(v.begin(), v.end(), adam->v());
    auto st = meta.find("adam_steps");
    adam->set_steps(st == meta.end() ? 0 : std::stoll(st->second));
  }
  return Metadata(meta.begin(), meta.end());
}

}  // namespace vlmhrl::skills
