// Which basic level trains which skill (docs/design/skill-network.md: the author notebook's
// levels).
#pragma once

#include <string_view>

#include "vlmhrl/env/subgoals.h"

namespace vlmhrl::skills {

// The six skills the library serves, in vocabulary order.
inline constexpr env::Skill kSixSkills[] = {env::Skill::OpenDoor, env::Skill::PassDoor,
                                            env::Skill::OpenBox,  env::Skill::Pickup,
                                            env::Skill::GoTo,     env::Skill::DropNextTo};

// "GoToLocalR2" for GoTo, ...; throws std::invalid_argument for DropNextNothing (no level).
std::string_view basic_level(env::Skill skill);
// Parses a skill name ("GoTo"); throws std::invalid_argument naming the value.
env::Skill parse_skill_or_throw(std::string_view name);

}  // namespace vlmhrl::skills
