// vlmhrl-model inspect F.safetensors: prints the file's metadata and tensors as JSON
// ({"metadata": {...}, "tensors": [{"name", "dtype", "shape", "offsets"}...]}).
#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "commands.h"
#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::model::tools {

void add_inspect_command(CLI::App& app) {
  auto path = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand(
      "inspect", "Validate a safetensors file and print its metadata and tensor list as JSON");
  cmd->add_option("file", *path, ".safetensors file")->required();
  cmd->callback([path]() {
    const auto file = SafetensorsFile::open(*path);
    nlohmann::ordered_json j;
    j["metadata"] = file.metadata();
    j["tensors"] = nlohmann::ordered_json::array();
    int64_t total = 0;
    for (const auto& e : file.tensors()) {
      j["tensors"].push_back({{"name", e.name},
                              {"dtype", std::string(dtype_name(e.dtype))},
                              {"shape", e.shape},
                              {"offsets", {e.begin, e.end}}});
      total += e.numel();
    }
    j["num_elements"] = total;
    std::cout << j.dump(1) << "\n";
  });
}

}  // namespace vlmhrl::model::tools
