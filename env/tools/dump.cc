// vlmhrl-env dump --level NAME --seed S [--out F]: a generated episode's start as a scene.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <stdexcept>
#include <string>

#include "commands.h"
#include "vlmhrl/base/atomic_file.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/scene.h"

namespace vlmhrl::env::tools {

void register_dump_command(CLI::App& app) {
  struct Opts {
    std::string level;
    uint64_t seed = 0;
    std::string out;
  };
  auto opts = std::make_shared<Opts>();
  CLI::App* cmd = app.add_subcommand("dump", "Write a generated episode's start as a scene");
  cmd->add_option("--level", opts->level, "level name")->required();
  cmd->add_option("--seed", opts->seed, "seed")->required();
  cmd->add_option("--out", opts->out, "output file (default: stdout)");
  cmd->callback([opts] {
    auto level = make_level(opts->level);
    Env env;
    level->reset(env, opts->seed);
    const std::string text = save_scene(env);
    if (opts->out.empty())
      std::cout << text;
    else
      base::write_file_atomically(opts->out, text);
  });
}

}  // namespace vlmhrl::env::tools
