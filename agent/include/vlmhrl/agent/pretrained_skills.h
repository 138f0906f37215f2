// The paper's low level: trained BabyAI skill networks (skills::SkillLibrary) acting on the
// observation alone, one episode at a time. Built only when the skills module is.
#pragma once

#ifdef VLMHRL_HAVE_SKILLS

#include <filesystem>
#include <memory>

#include "vlmhrl/agent/skill_executor.h"
#include "vlmhrl/skills/library.h"

namespace vlmhrl::agent {

class PretrainedSkillExecutor final : public SkillExecutor {
 public:
  explicit PretrainedSkillExecutor(std::shared_ptr<const skills::SkillLibrary> library);

  std::string_view name() const override { return "pretrained"; }
  // Throws std::invalid_argument when no loaded skill serves the subgoal.
  void begin_subgoal(const env::Subgoal& subgoal, const std::string& mission,
                     bool reset_memory) override;
  // Argmax of the serving skill's eval-mode policy; env and oracle are not read.
  env::Action act(const env::Env& env, std::span<const uint8_t> observation,
                  const env::SubgoalOracle& oracle) override;

  void check_serves(std::span<const env::Subgoal> subgoals) const override;

  const skills::SkillLibrary& library() const { return runner_.library(); }

 private:
  skills::SkillRunner runner_;  // one slot: this executor's episode
};

// Loads the skills in `dir` (empty: the shipped skills/pretrained). Throws std::runtime_error
// naming the folder when it holds no skill.
std::shared_ptr<const skills::SkillLibrary> load_skill_library(const std::filesystem::path& dir);
// An executor over load_skill_library(dir).
std::unique_ptr<PretrainedSkillExecutor> load_pretrained_skills(const std::filesystem::path& dir);

}  // namespace vlmhrl::agent

#endif  // VLMHRL_HAVE_SKILLS
