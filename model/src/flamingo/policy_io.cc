// FlamingoPolicy checkpoints: one safetensors file with every parameter, the BatchNorm
// running statistics and the FlamingoConfig in __metadata__.
#include <set>
#include <stdexcept>

#include "vlmhrl/model/flamingo/policy.h"
#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::model {

namespace {
constexpr const char* kFormat = "vlmhrl-flamingo";
std::string bn_name(int k, const char* what) {
  return "vision.bn" + std::to_string(k + 1) + "." + what;
}
}  // namespace

void FlamingoPolicy::save(const std::filesystem::path& path,
                          const std::map<std::string, std::string>& metadata) const {
  SafetensorsWriter w;
  for (const auto& [k, v] : metadata) w.set_metadata(k, v);
  w.set_metadata("format", kFormat);
  w.set_metadata("config", config_.to_json());
  for (size_t id = 0; id < store_.count(); ++id) {
    const ParamInfo& pi = store_.info(static_cast<ParamStore::Id>(id));
    w.add_f32(pi.name, std::vector<int64_t>(pi.shape.begin(), pi.shape.begin() + pi.ndim),
              store_.values(static_cast<ParamStore::Id>(id)));
  }
  for (int k = 0; k < 2; ++k) {
    const TensorView m = vision_.running_mean(k), v = vision_.running_var(k);
    w.add_f32(bn_name(k, "running_mean"), {m.numel()},
              std::span<const float>(m.data, static_cast<size_t>(m.numel())));
    w.add_f32(bn_name(k, "running_var"), {v.numel()},
              std::span<const float>(v.data, static_cast<size_t>(v.numel())));
  }
  w.write(path);
}

FlamingoConfig FlamingoPolicy::config_from_checkpoint(const SafetensorsFile& file) {
  const auto& md = file.metadata();
  const auto f = md.find("format");
  if (f == md.end() || f->second != kFormat)
    throw std::runtime_error("flamingo checkpoint " + file.path().string() +
                             ": __metadata__ format is not \"" + kFormat + "\"");
  const auto c = md.find("config");
  if (c == md.end())
    throw std::runtime_error("flamingo checkpoint " + file.path().string() +
                             ": __metadata__ has no \"config\"");
  return FlamingoConfig::from_json(c->second);
}

void FlamingoPolicy::load(const SafetensorsFile& file) {
  FlamingoConfig fc = config_from_checkpoint(file);
  fc.lm_mode = config_.lm_mode;
  if (!(fc == config_))
    throw std::runtime_error("flamingo checkpoint " + file.path().string() + ": its config " +
                             fc.to_json() + " differs from the policy's " + config_.to_json());
  std::set<std::string> extra;
  for (int k = 0; k < 2; ++k) {
    extra.insert(bn_name(k, "running_mean"));
    extra.insert(bn_name(k, "running_var"));
  }
  const LoadParamsReport r = load_params(file, store_, {false, true});
  for (const std::string& u : r.unexpected)
    if (!extra.contains(u))
      throw std::runtime_error("flamingo checkpoint " + file.path().string() +
                               ": unexpected tensor \"" + u + "\"");
  for (int k = 0; k < 2; ++k) {
    TensorView m = vision_.running_mean(k), v = vision_.running_var(k);
    file.read_f32(file.at(bn_name(k, "running_mean")),
                  std::span<float>(m.data, static_cast<size_t>(m.numel())));
    file.read_f32(file.at(bn_name(k, "running_var")),
                  std::span<float>(v.data, static_cast<size_t>(v.numel())));
  }
  apply_lm_mode();
}

std::unique_ptr<FlamingoPolicy> FlamingoPolicy::from_checkpoint(const std::filesystem::path& path) {
  const SafetensorsFile file = SafetensorsFile::open(path);
  auto p = std::make_unique<FlamingoPolicy>(config_from_checkpoint(file));
  p->load(file);
  return p;
}

}  // namespace vlmhrl::model
