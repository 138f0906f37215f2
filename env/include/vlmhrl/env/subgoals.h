// Subgoal vocabularies (docs/design/environment.md §8.5) and the subgoal-status oracle Psi
// (docs/design/environment.md §8.6).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "vlmhrl/env/instr.h"
#include "vlmhrl/env/types.h"

namespace vlmhrl::env {

class Env;

// Skills in vocabulary order.
enum class Skill : uint8_t {
  OpenDoor = 0,
  PassDoor,
  OpenBox,
  Pickup,
  GoTo,
  DropNextTo,
  DropNextNothing,
};
inline constexpr int kNumSkills = 7;
std::string_view skill_name(Skill s);  // "OpenDoor", ...
std::optional<Skill> parse_skill(std::string_view s);

struct Subgoal {
  int id = 0;        // index within its set
  std::string text;  // "open the blue door", "drop next to the red ball", "drop the red key"
  Skill skill = Skill::GoTo;
  Type type = Type::Ball;  // the object the subgoal is about
  Color color = Color::Red;
};

// The 84 subgoals of the six skills (ids 0..83).
const std::vector<Subgoal>& six_skill_vocabulary();
// The 102 subgoals of the seven skills including DropNextNothing (ids 0..101).
const std::vector<Subgoal>& seven_skill_vocabulary();

// The subgoal's instruction (leaf; reset it before use).
Instr subgoal_instr(const Subgoal& sg);
// Text used as the skill mission and in the history: for DropNextTo,
// "drop the <c> <t> next to the <c'> <t'>" when carrying, else the vocabulary text.
std::string subgoal_runtime_text(const Subgoal& sg, const Env& env);

// The DropNextTo phrase is made and read back here only. With the carried object's type and
// colour: "drop the <c> <t> next to <target>" for a DropNextTo subgoal, else its text.
std::string subgoal_text_carrying(const Subgoal& sg, Type carried, Color color);
// The same from the agent's symbolic view (147 bytes; BabyAI shows the carried object in the
// agent's own cell, (kAgentViewX, kAgentViewY)): the vocabulary text when nothing carriable
// is there.
std::string subgoal_text_in_view(const Subgoal& sg, const uint8_t* view);
// The vocabulary subgoal a text names (the seven-skill vocabulary), a DropNextTo subgoal's
// runtime text included ("drop the red ball next to the blue box" names "drop next to the blue
// box"); nullopt when none does.
std::optional<Subgoal> subgoal_of_text(std::string_view text);

// Psi: tracks one selected subgoal. select() resets its instruction against the current state
// (drop subgoals designate what is carried now); after each env.step(a) call status(env, a).
// The env never fails a subgoal; the caller applies its step budget.
class SubgoalOracle {
 public:
  void select(const Subgoal& sg, const Env& env);
  Status status(const Env& env, Action a);
  bool active() const { return active_; }
  const Subgoal& subgoal() const { return sg_; }
  const std::string& text() const { return text_; }
  const Instr& instr() const { return instr_; }

 private:
  bool active_ = false;
  Subgoal sg_;
  std::string text_;
  Instr instr_;
};

}  // namespace vlmhrl::env
