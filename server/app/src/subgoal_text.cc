#include "vlmhrl/server_app/subgoal_text.h"

#include "vlmhrl/agent/env_api.h"

namespace vlmhrl::server_app {

std::string subgoal_text_in_episode(const server::SubgoalSpec& subgoal,
                                    const server::EpisodeHistory& history) {
  const server::Observation* last = &history.initial_observation;
  for (auto it = history.subgoals.rbegin(); it != history.subgoals.rend(); ++it) {
    if (!it->observations.empty()) {
      last = &it->observations.back();
      break;
    }
  }
  const auto sg = agent::subgoal_of_text(subgoal.text);
  if (!sg || last->kind != server::Observation::Kind::kSymbolic) return subgoal.text;
  return agent::subgoal_text_in_view(*sg, last->grid.data());
}

}  // namespace vlmhrl::server_app
