// Checkpoints of a ParamStore by parameter name.
#include <algorithm>
#include <span>
#include <stdexcept>

#include "vlmhrl/model/params.h"
#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::model {

void save_params(const std::filesystem::path& path, ParamStore& params,
                 const std::map<std::string, std::string>& metadata) {
  SafetensorsWriter w;
  for (const auto& [k, v] : metadata) w.set_metadata(k, v);
  for (size_t id = 0; id < params.count(); ++id) {
    const ParamInfo& pi = params.info(static_cast<ParamStore::Id>(id));
    const TensorView v = params.value(static_cast<ParamStore::Id>(id));
    std::vector<int64_t> shape(pi.shape.begin(), pi.shape.begin() + pi.ndim);
    w.add_f32(pi.name, std::move(shape),
              std::span<const float>(v.data, static_cast<size_t>(pi.numel)));
  }
  w.write(path);
}

LoadParamsReport load_params(const SafetensorsFile& file, ParamStore& params,
                             const LoadParamsOptions& options) {
  LoadParamsReport report;
  for (size_t id = 0; id < params.count(); ++id) {
    const ParamInfo& pi = params.info(static_cast<ParamStore::Id>(id));
    const TensorEntry* e = file.find(pi.name);
    if (!e) {
      report.missing.push_back(pi.name);
      continue;
    }
    const std::vector<int64_t> want(pi.shape.begin(), pi.shape.begin() + pi.ndim);
    if (e->shape != want) {
      TensorEntry expected;
      expected.shape = want;
      throw std::runtime_error("safetensors " + file.path().string() + ": tensor \"" + pi.name +
                               "\" has shape " + e->shape_str() + ", the model expects " +
                               expected.shape_str());
    }
    if (!dtype_is_float(e->dtype))
      throw std::runtime_error("safetensors " + file.path().string() + ": tensor \"" + pi.name +
                               "\" has dtype " + std::string(dtype_name(e->dtype)) +
                               ", expected F32, F16, BF16 or F64");
    TensorView v = params.value(static_cast<ParamStore::Id>(id));
    file.read_f32(*e, std::span<float>(v.data, static_cast<size_t>(pi.numel)));
    report.loaded.push_back(pi.name);
  }
  for (const auto& e : file.tensors())
    if (!params.find(e.name)) report.unexpected.push_back(e.name);
  if (!report.missing.empty() && !options.allow_missing)
    throw std::runtime_error("safetensors " + file.path().string() + ": missing tensor \"" +
                             report.missing.front() + "\" (" +
                             std::to_string(report.missing.size()) + " missing)");
  if (!report.unexpected.empty() && !options.allow_unexpected)
    throw std::runtime_error("safetensors " + file.path().string() + ": unexpected tensor \"" +
                             report.unexpected.front() + "\" (" +
                             std::to_string(report.unexpected.size()) + " not in the model)");
  return report;
}

}  // namespace vlmhrl::model
