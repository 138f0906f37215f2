#include "forward_command.h"

#include <cstdio>
#include <exception>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "vlmhrl/skills/checkpoint.h"
#include "vlmhrl/skills/inspect.h"

namespace vlmhrl::skills::tools {

CLI::App* add_forward_command(CLI::App& app, ForwardOptions& options) {
  CLI::App* cmd =
      app.add_subcommand("forward",
                         "one step of a skill network on JSON inputs (observations, instructions, "
                         "memory); prints logits, log-probabilities, value and new memory as JSON");
  cmd->add_option("--weights", options.weights, "skill checkpoint (.safetensors)")->required();
  cmd->add_option("--input", options.input, "input JSON file (- for stdin)")->required();
  return cmd;
}

int run_forward(const ForwardOptions& options) {
  try {
    ACModel net;
    Vocab vocab;
    load_checkpoint(options.weights, net, vocab);
    nlohmann::json input;
    if (options.input == "-") {
      input = nlohmann::json::parse(std::cin);
    } else {
      std::ifstream f(options.input);
      if (!f) throw std::runtime_error("cannot read " + options.input);
      input = nlohmann::json::parse(f);
    }
    std::cout << forward_json(net, vocab, input).dump() << "\n";
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vlmhrl-skills forward: %s\n", e.what());
    return 1;
  }
}

}  // namespace vlmhrl::skills::tools
