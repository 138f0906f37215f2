#include "vlmhrl/env/subgoals.h"

#include <array>
#include <optional>
#include <stdexcept>

#include "vlmhrl/env/env.h"

namespace vlmhrl::env {

namespace {
constexpr std::array<std::string_view, kNumSkills> kSkillNames = {
    "OpenDoor", "PassDoor", "OpenBox", "Pickup", "GoTo", "DropNextTo", "DropNextNothing"};

std::string object_text(Type t, Color c) {
  std::string s("the ");
  s.append(color_name(c)).append(" ").append(type_name(t));
  return s;
}

std::vector<Subgoal> build_vocabulary(bool with_drop_nothing) {
  std::vector<Subgoal> v;
  auto add = [&](Skill sk, Type t, Color c, std::string_view verb) {
    Subgoal s;
    s.id = static_cast<int>(v.size());
    s.skill = sk;
    s.type = t;
    s.color = c;
    s.text = std::string(verb) + object_text(t, c);
    v.push_back(std::move(s));
  };
  for (Color c : kColorNames) add(Skill::OpenDoor, Type::Door, c, "open ");
  for (Color c : kColorNames) add(Skill::PassDoor, Type::Door, c, "pass ");
  for (Color c : kColorNames) add(Skill::OpenBox, Type::Box, c, "open ");
  for (Type t : {Type::Box, Type::Ball, Type::Key})
    for (Color c : kColorNames) add(Skill::Pickup, t, c, "pick up ");
  for (Type t : {Type::Box, Type::Ball, Type::Key, Type::Door})
    for (Color c : kColorNames) add(Skill::GoTo, t, c, "go to ");
  for (Type t : {Type::Box, Type::Ball, Type::Key, Type::Door})
    for (Color c : kColorNames) add(Skill::DropNextTo, t, c, "drop next to ");
  if (with_drop_nothing)
    for (Type t : {Type::Box, Type::Ball, Type::Key})
      for (Color c : kColorNames) add(Skill::DropNextNothing, t, c, "drop ");
  return v;
}
}  // namespace

std::string_view skill_name(Skill s) {
  return kSkillNames[static_cast<size_t>(s)];
}
std::optional<Skill> parse_skill(std::string_view s) {
  for (size_t i = 0; i < kSkillNames.size(); ++i)
    if (kSkillNames[i] == s) return static_cast<Skill>(i);
  return std::nullopt;
}

const std::vector<Subgoal>& six_skill_vocabulary() {
  static const std::vector<Subgoal> v = build_vocabulary(false);
  return v;
}
const std::vector<Subgoal>& seven_skill_vocabulary() {
  static const std::vector<Subgoal> v = build_vocabulary(true);
  return v;
}

Instr subgoal_instr(const Subgoal& sg) {
  ObjDesc d(sg.type, sg.color);
  switch (sg.skill) {
    case Skill::OpenDoor:
      return Instr::open(d);
    case Skill::PassDoor:
      return Instr::pass(d);
    case Skill::OpenBox:
      return Instr::open_box(d);
    case Skill::Pickup:
      return Instr::pickup(d);
    case Skill::GoTo:
      return Instr::go_to(d);
    case Skill::DropNextTo:
      return Instr::drop_next(std::nullopt, d);
    case Skill::DropNextNothing:
      return Instr::drop_nothing(d);
  }
  throw std::invalid_argument("subgoal_instr: unknown skill");
}

std::string subgoal_runtime_text(const Subgoal& sg, const Env& env) {
  if (env.carrying() == kNoObj) return sg.text;
  const Object& c = env.object(env.carrying());
  return subgoal_text_carrying(sg, c.type, c.color);
}

std::string subgoal_text_carrying(const Subgoal& sg, Type carried, Color color) {
  if (sg.skill != Skill::DropNextTo) return sg.text;
  std::string s("drop ");
  s.append(object_text(carried, color)).append(" next to ").append(object_text(sg.type, sg.color));
  return s;
}

std::string subgoal_text_in_view(const Subgoal& sg, const uint8_t* view) {
  const int cell = (kAgentViewX * kViewSize + kAgentViewY) * 3;
  const auto type = static_cast<Type>(view[cell]);
  const uint8_t color = view[cell + 1];
  const bool carriable = type == Type::Key || type == Type::Ball || type == Type::Box;
  if (!carriable || color >= kNumColors) return sg.text;
  return subgoal_text_carrying(sg, type, static_cast<Color>(color));
}

std::optional<Subgoal> subgoal_of_text(std::string_view text) {
  const auto& vocabulary = seven_skill_vocabulary();
  for (const Subgoal& sg : vocabulary)
    if (sg.text == text) return sg;
  // A runtime DropNextTo text: read back with the phrase's own maker, over every carriable.
  for (const Subgoal& sg : vocabulary) {
    if (sg.skill != Skill::DropNextTo) continue;
    for (Type t : {Type::Key, Type::Ball, Type::Box})
      for (int c = 0; c < kNumColors; ++c)
        if (subgoal_text_carrying(sg, t, static_cast<Color>(c)) == text) return sg;
  }
  return std::nullopt;
}

void SubgoalOracle::select(const Subgoal& sg, const Env& env) {
  sg_ = sg;
  instr_ = subgoal_instr(sg);
  instr_.reset(env);
  // Drop subgoals designate whatever is carried now, even for "drop the X" while carrying
  // something else (the authors' agent does the same; only the drop site is checked).
  text_ = subgoal_runtime_text(sg, env);
  active_ = true;
}

Status SubgoalOracle::status(const Env& env, Action a) {
  if (!active_) return Status::Continue;
  return instr_.verify(env, a);
}

}  // namespace vlmhrl::env
