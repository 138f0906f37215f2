#include "vlmhrl/server_app/level_tasks.h"

#include <string>

#include "vlmhrl/agent/env_api.h"

namespace vlmhrl::server_app {

std::vector<server::TaskSpec> level_tasks() {
  std::vector<server::TaskSpec> tasks;
  for (const char* name : {"DiscoverHiddenBallBlueBoxR2", "GoToBallNeighborOpenRoomR2",
                           "MoveToNeighborClosedRoomR2"}) {
    server::TaskSpec t;
    t.name = name;
    for (const agent::Subgoal& sg : agent::make_level(name)->subgoals())
      t.subgoals.push_back({sg.text, std::string(agent::skill_name(sg.skill))});
    tasks.push_back(std::move(t));
  }
  return tasks;
}

}  // namespace vlmhrl::server_app
