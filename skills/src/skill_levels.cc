#include "vlmhrl/skills/skill_levels.h"

#include <stdexcept>
#include <string>

namespace vlmhrl::skills {

std::string_view basic_level(env::Skill skill) {
  switch (skill) {
    case env::Skill::OpenDoor:
      return "OpenDoorLocalR2";
    case env::Skill::PassDoor:
      return "PassDoorLocalR2";
    case env::Skill::OpenBox:
      return "OpenBoxLocalR2";
    case env::Skill::Pickup:
      return "PickupLocalR2";
    case env::Skill::GoTo:
      return "GoToLocalR2";
    case env::Skill::DropNextTo:
      return "DropNextToLocalR2";
    default:
      break;
  }
  throw std::invalid_argument("basic_level: skill " + std::string(env::skill_name(skill)) +
                              " has no basic level");
}

env::Skill parse_skill_or_throw(std::string_view name) {
  auto s = env::parse_skill(name);
  if (!s) {
    throw std::invalid_argument("unknown skill '" + std::string(name) +
                                "' (OpenDoor, PassDoor, OpenBox, Pickup, GoTo, DropNextTo)");
  }
  return *s;
}

}  // namespace vlmhrl::skills
