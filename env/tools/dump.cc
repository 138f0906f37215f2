// vlmhrl-env dump --level NAME --seed S [--out F]: a generated episode's start as a scene.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <stdexcept>
#include <string>

#include "commands.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/scene.h"

namespace vlmhrl::env::tools {

namespace {
// Temp file in the same folder, then rename.
void write_atomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) throw std::runtime_error("cannot write '" + tmp + "'");
    f << text;
    if (!f.flush()) throw std::runtime_error("cannot write '" + tmp + "'");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0)
    throw std::runtime_error("cannot rename '" + tmp + "' to '" + path + "'");
}
}  // namespace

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
      write_atomically(opts->out, text);
  });
}

}  // namespace vlmhrl::env::tools
