// vlmhrl-skills forward --weights F --input FILE.json: one step of a skill network on JSON
// inputs, JSON outputs on stdout (skills/include/vlmhrl/skills/inspect.h has the format).
#pragma once

#include <CLI/CLI.hpp>
#include <string>

namespace vlmhrl::skills::tools {

struct ForwardOptions {
  std::string weights, input;
};

CLI::App* add_forward_command(CLI::App& app, ForwardOptions& options);
// Prints the output JSON; errors go to stderr and give 1.
int run_forward(const ForwardOptions& options);

}  // namespace vlmhrl::skills::tools
