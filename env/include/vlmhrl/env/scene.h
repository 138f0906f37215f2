// Explicit scenes (babyai-scene/1) and replay traces (babyai-trace/1),
// docs/design/environment.md §9.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "vlmhrl/env/env.h"
#include "vlmhrl/env/instr.h"

namespace vlmhrl::env {

// A leaf instruction verified every step in parallel with the mission, reset when the step
// count equals reset_at.
struct Probe {
  int reset_at = 0;
  Instr instr;
  bool active = false;
};

struct Scene {
  Env env;  // loaded state; mission (if any) reset
  std::vector<Probe> probes;
  std::vector<Action> actions;
};

// Parses and validates a scene (every rule of docs/design/environment.md §9.1 and §9.3.8). Throws
// std::invalid_argument with a message naming the field and the value.
Scene load_scene(std::string_view json_text);
Scene load_scene_file(const std::string& path);

// Serialises env's current state (and its mission tree) as a babyai-scene/1 document.
std::string save_scene(const Env& env, const std::vector<Action>& actions = {});

// Replays scene.actions (stopping at the first terminated or truncated step) and returns the
// babyai-trace/1 document. Mutates scene.env and the probes.
std::string replay_trace(Scene& scene, bool with_grid = false);

// "%.17g" of a reward.
std::string format_reward(double r);

}  // namespace vlmhrl::env
