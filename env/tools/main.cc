// vlmhrl-env: command-line tools for the BabyAI gridworld.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "commands.h"

int main(int argc, char** argv) {
  CLI::App app{"vlmhrl-env: BabyAI gridworld tools"};
  app.require_subcommand(1);
  namespace t = vlmhrl::env::tools;
  t::register_replay_command(app);
  t::register_dump_command(app);
  t::register_bench_command(app);
  t::register_expert_eval_command(app);
  t::register_render_command(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vlmhrl-env: %s\n", e.what());
    return 1;
  }
  return 0;
}
