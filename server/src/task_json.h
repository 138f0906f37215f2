// Tasks as JSON: the "tasks" object of a config or task file, both ways (server-internal).
//
// A task's value is either its subgoal list, [{"text", "skill"}, ...] (a task the server's
// skills and environment know), or a declaration, which gives the task a policy of its own:
//   {"subgoals": [{"text", "skill"}, ...], "goals": ["...", ...], "history_mode":
//    "abstract" | "full", "observations": "symbolic" | "rgb", "image_size": 56,
//    "model_preset": "small", "model_seed": 1}
// ("goals", "image_size", "model_preset" and "model_seed" are optional). docs/robots.md.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "vlmhrl/server/types.h"

namespace vlmhrl::server {

// Throws std::invalid_argument naming `where`.<task>.<key> on a malformed entry or an
// unknown key.
std::vector<TaskSpec> tasks_from_json(const nlohmann::json& tasks, const std::string& where);

// What tasks_from_json reads back.
nlohmann::json tasks_to_json(const std::vector<TaskSpec>& tasks);

}  // namespace vlmhrl::server
