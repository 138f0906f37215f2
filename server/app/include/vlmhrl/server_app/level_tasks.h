// The server's default tasks: the three BabyAI testing levels, their subgoal sets read from
// env/'s levels (texts in id order, each with the skill that runs it).
#pragma once

#include <vector>

#include "vlmhrl/server/types.h"

namespace vlmhrl::server_app {

std::vector<server::TaskSpec> level_tasks();

}  // namespace vlmhrl::server_app
