// The skill seam: what RunSkill needs from the skill library (skills/ implements it).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vlmhrl/server/types.h"

namespace vlmhrl::server {

inline constexpr int kNumActions = 7;  // left, right, forward, pickup, drop, toggle, done

struct SkillStep {
  std::uint32_t action = 0;
  std::array<float, kNumActions> action_probs{};
  float value = 0.0F;
};

// A skill's recurrent memory for one RunSkill stream; used by one thread at a time.
class SkillSession {
 public:
  virtual ~SkillSession() = default;
  virtual SkillStep step(const std::string& subgoal_text, const Observation& observation) = 0;
  virtual void reset() = 0;  // clears the memory
};

struct SkillDescription {
  std::string name;   // e.g. "GoTo"
  std::string level;  // basic level it was trained on
  double success_rate = 0.0;
  std::string checkpoint;
};

// The loaded skill library. Thread-safe.
class SkillRunner {
 public:
  virtual ~SkillRunner() = default;
  virtual std::vector<SkillDescription> skills() const = 0;
  // The skill that serves a subgoal text, or "" when none does.
  virtual std::string skill_for(const std::string& subgoal_text) const = 0;
  // Opens a session of a skill; throws std::invalid_argument for an unknown skill.
  virtual std::unique_ptr<SkillSession> open(const std::string& skill) const = 0;
  // Offers a trained checkpoint of `skill` (a finished SKILL job's). The library decides
  // whether it serves from now on (open sessions keep the skill they opened) and returns
  // what it did, in words. Throws std::exception when the checkpoint cannot be read.
  virtual std::string install(const std::string& skill, const std::string& checkpoint) {
    (void)skill;
    (void)checkpoint;
    return "not installed: this skill library takes no new skills";
  }
};

}  // namespace vlmhrl::server
