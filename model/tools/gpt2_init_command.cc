// vlmhrl-model gpt2-init --preset small --seed 1 --out F.safetensors: writes a randomly
// initialised GPT-2 (Hugging Face init) in our checkpoint format (config in __metadata__).
#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <string>

#include "commands.h"
#include "vlmhrl/model/gpt2.h"

namespace vlmhrl::model::tools {

void add_gpt2_init_command(CLI::App& app) {
  struct Options {
    std::string preset = "small", config, out;
    uint64_t seed = 0;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("gpt2-init", "Write a randomly initialised GPT-2 checkpoint");
  cmd->add_option("--preset", opt->preset, "small or distilgpt2 (default small)");
  cmd->add_option("--config", opt->config, "config.json instead of a preset");
  cmd->add_option("--seed", opt->seed, "random seed (default 0)");
  cmd->add_option("--out", opt->out, "output .safetensors")->required();
  cmd->callback([opt]() {
    const Gpt2Config c = opt->config.empty() ? Gpt2Config::preset(opt->preset)
                                             : Gpt2Config::from_json_file(opt->config);
    Gpt2 model(c);
    Rng rng(opt->seed);
    model.init_random(rng);
    save_gpt2(opt->out, model);
    std::cerr << "wrote " << opt->out << ": " << model.params().num_parameters() << " parameters\n";
  });
}

}  // namespace vlmhrl::model::tools
