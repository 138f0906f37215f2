// The text a subgoal runs as in an episode, worked out by env/ (the one owner of the subgoal
// phrases): a DropNextTo subgoal names the object the latest symbolic observation shows
// carried ("drop next to the blue box" -> "drop the red ball next to the blue box"); every
// other subgoal keeps the subgoal set's text. The server's SubgoalTextResolver.
#pragma once

#include <string>

#include "vlmhrl/server/types.h"

namespace vlmhrl::server_app {

std::string subgoal_text_in_episode(const server::SubgoalSpec& subgoal,
                                    const server::EpisodeHistory& history);

}  // namespace vlmhrl::server_app
