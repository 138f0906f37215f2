// GPT-2 checkpoints: our own format and Hugging Face model.safetensors import.
#include <algorithm>
#include <charconv>
#include <map>
#include <set>
#include <stdexcept>

#include "vlmhrl/model/gpt2.h"
#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::model {
namespace {

constexpr std::string_view kHfPrefix = "transformer.";

std::string_view strip_prefix(std::string_view name) {
  if (name.starts_with(kHfPrefix)) name.remove_prefix(kHfPrefix.size());
  return name;
}

// Buffers and tied copies that Hugging Face files carry but that are not parameters.
bool is_ignored(std::string_view name) {
  if (name == "lm_head.weight") return true;
  if (!name.starts_with("h.")) return false;
  return name.ends_with(".attn.bias") || name.ends_with(".attn.masked_bias");
}

// Block index of "h.N.<rest>", or -1.
int block_index(std::string_view name) {
  if (!name.starts_with("h.")) return -1;
  name.remove_prefix(2);
  int n = -1;
  const auto r = std::from_chars(name.data(), name.data() + name.size(), n);
  if (r.ec != std::errc() || r.ptr == name.data() + name.size() || *r.ptr != '.') return -1;
  return n;
}

[[noreturn]] void fail(const SafetensorsFile& f, const std::string& what) {
  throw std::runtime_error("gpt2 checkpoint " + f.path().string() + ": " + what);
}

}  // namespace

void save_gpt2(const std::filesystem::path& path, Gpt2& model) {
  SafetensorsWriter w;
  w.set_metadata("format", "vlmhrl-gpt2");
  w.set_metadata("config", model.config().to_json());
  ParamStore& store = model.params();
  for (const std::string& name : model.param_names()) {
    const auto id = store.at(model.prefix() + name);
    const ParamInfo& pi = store.info(id);
    const TensorView v = store.value(id);
    w.add_f32(name, std::vector<int64_t>(pi.shape.begin(), pi.shape.begin() + pi.ndim),
              std::span<const float>(v.data, static_cast<size_t>(pi.numel)));
  }
  w.write(path);
}

Gpt2Config gpt2_config_from_checkpoint(const SafetensorsFile& file,
                                       const std::filesystem::path& hf_config_json) {
  if (hf_config_json.empty()) {
    const auto it = file.metadata().find("config");
    if (it != file.metadata().end()) return Gpt2Config::from_json(it->second);
    fail(file,
         "no config in __metadata__ and no config.json given (the head count cannot be "
         "inferred from tensor shapes)");
  }
  Gpt2Config c = Gpt2Config::from_json_file(hf_config_json);
  // Sizes from the tensors win over the JSON, which then only has to supply n_head.
  const auto find = [&](const std::string& name) -> const TensorEntry* {
    if (const TensorEntry* e = file.find(name)) return e;
    return file.find(std::string(kHfPrefix) + name);
  };
  const TensorEntry* wte = find("wte.weight");
  const TensorEntry* wpe = find("wpe.weight");
  const TensorEntry* fc = find("h.0.mlp.c_fc.weight");
  if (!wte || wte->shape.size() != 2) fail(file, "tensor \"wte.weight\" missing or not 2-D");
  if (!wpe || wpe->shape.size() != 2) fail(file, "tensor \"wpe.weight\" missing or not 2-D");
  if (!fc || fc->shape.size() != 2) fail(file, "tensor \"h.0.mlp.c_fc.weight\" missing or not 2-D");
  int layers = 0;
  for (const auto& e : file.tensors())
    layers = std::max(layers, block_index(strip_prefix(e.name)) + 1);
  c.vocab_size = static_cast<int>(wte->shape[0]);
  c.n_embd = static_cast<int>(wte->shape[1]);
  c.n_positions = static_cast<int>(wpe->shape[0]);
  c.n_inner = fc->shape[1] == 4 * wte->shape[1] ? 0 : static_cast<int>(fc->shape[1]);
  c.n_layer = layers;
  c.validate();
  return c;
}

Gpt2ImportReport load_gpt2_weights(const SafetensorsFile& file, Gpt2& model) {
  Gpt2ImportReport report;
  ParamStore& store = model.params();
  const auto names = model.param_names();
  const std::set<std::string, std::less<>> wanted(names.begin(), names.end());
  // Map every file tensor to a model name; reject duplicates (with and without prefix).
  std::map<std::string, const TensorEntry*, std::less<>> by_name;
  for (const auto& e : file.tensors()) {
    const std::string_view n = strip_prefix(e.name);
    if (is_ignored(n)) {
      report.ignored.push_back(e.name);
      continue;
    }
    if (!wanted.contains(n))
      fail(file, "unexpected tensor \"" + e.name + "\" (not a parameter of this " +
                     std::to_string(model.config().n_layer) + "-block GPT-2)");
    if (!by_name.emplace(std::string(n), &e).second)
      fail(file, "tensor \"" + std::string(n) + "\" appears twice (with and without \"" +
                     std::string(kHfPrefix) + "\")");
  }
  for (const std::string& name : names) {
    const auto it = by_name.find(name);
    if (it == by_name.end()) fail(file, "missing tensor \"" + name + "\"");
    const TensorEntry& e = *it->second;
    const auto id = store.at(model.prefix() + name);
    const ParamInfo& pi = store.info(id);
    const std::vector<int64_t> want(pi.shape.begin(), pi.shape.begin() + pi.ndim);
    if (e.shape != want) {
      TensorEntry expected;
      expected.shape = want;
      fail(file, "tensor \"" + e.name + "\" has shape " + e.shape_str() + ", the model expects " +
                     expected.shape_str());
    }
    if (!dtype_is_float(e.dtype))
      fail(file, "tensor \"" + e.name + "\" has dtype " + std::string(dtype_name(e.dtype)) +
                     ", expected F32, F16 or BF16");
    const TensorView v = store.value(id);
    file.read_f32(e, std::span<float>(v.data, static_cast<size_t>(pi.numel)));
    ++report.loaded;
  }
  return report;
}

}  // namespace vlmhrl::model
