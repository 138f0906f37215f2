// vlmhrl-env replay SCENE.json [--actions 2,2,0] [--grid]: prints the babyai-trace/1 document.
#include <CLI/CLI.hpp>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <string>

#include "commands.h"
#include "vlmhrl/env/scene.h"

namespace vlmhrl::env::tools {

namespace {
std::vector<Action> parse_actions(const std::string& s) {
  std::vector<Action> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (item.empty()) continue;
    size_t used = 0;
    int v = -1;
    try {
      v = std::stoi(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != item.size() || v < 0 || v >= kNumActions)
      throw std::invalid_argument("--actions: '" + item + "' is not an action 0..6");
    out.push_back(static_cast<Action>(v));
  }
  return out;
}
}  // namespace

void register_replay_command(CLI::App& app) {
  struct Opts {
    std::string scene;
    std::string actions;
    bool grid = false;
  };
  auto opts = std::make_shared<Opts>();
  CLI::App* cmd = app.add_subcommand("replay", "Replay a babyai-scene/1 file, print its trace");
  cmd->add_option("scene", opts->scene, "scene JSON file")->required();
  auto* act = cmd->add_option("--actions", opts->actions,
                              "comma-separated actions replacing the file's actions");
  cmd->add_flag("--grid", opts->grid, "include the full-grid encoding in every step");
  cmd->callback([opts, act] {
    Scene sc = load_scene_file(opts->scene);
    if (act->count() > 0) sc.actions = parse_actions(opts->actions);
    std::cout << replay_trace(sc, opts->grid);
  });
}

}  // namespace vlmhrl::env::tools
