// The RunSkill seam over the skill library (skills/): server::SkillRunner backed by
// skills::SkillLibrary, one skills::SkillRunner slot per RunSkill stream (its own LSTM
// memory), argmax actions from an eval-mode forward. Built only when skills/ is.
#pragma once

#ifdef VLMHRL_HAVE_SKILLS

#include <memory>
#include <string>

#include "vlmhrl/server/skill_runner.h"
#include "vlmhrl/skills/library.h"

namespace vlmhrl::server_app {

class SkillLibraryRunner final : public server::SkillRunner {
 public:
  explicit SkillLibraryRunner(std::shared_ptr<const skills::SkillLibrary> library);

  std::vector<server::SkillDescription> skills() const override;
  // The loaded skill that serves a vocabulary or runtime subgoal text, or "".
  std::string skill_for(const std::string& subgoal_text) const override;
  std::unique_ptr<server::SkillSession> open(const std::string& skill) const override;

 private:
  std::shared_ptr<const skills::SkillLibrary> library_;
};

// The vocabulary subgoal a text names: exact vocabulary texts (seven skills), and the
// DropNextTo runtime form "drop the <c> <t> next to the <c'> <t'>"; nullopt otherwise.
std::optional<env::Subgoal> subgoal_for_text(const std::string& text);

}  // namespace vlmhrl::server_app

#endif
