// The RunSkill seam over the skill library (skills/): server::SkillRunner backed by
// agent::SkillLibrary, one agent::SkillRunner slot per RunSkill stream (its own LSTM
// memory), argmax actions from an eval-mode forward. Built only when skills/ is.
#pragma once

#ifdef VLMHRL_HAVE_SKILLS

#include <filesystem>
#include <memory>
#include <mutex>
#include <string>

#include "vlmhrl/agent/env_api.h"
#include "vlmhrl/agent/skills_api.h"
#include "vlmhrl/server/skill_runner.h"

namespace vlmhrl::server_app {

// Installing trained skills: a checkpoint is taken when no such skill is loaded and its
// recorded evaluation reaches min_success, or when it evaluated strictly better than the
// loaded one. It is copied (atomically) into install_dir as <Skill>.safetensors, so that it
// survives a restart: the constructor lays install_dir's files over the library by the
// same rule. An empty install_dir keeps installs in memory only.
struct SkillInstallOptions {
  std::filesystem::path install_dir;
  double min_success = 0.95;
};

class SkillLibraryRunner final : public server::SkillRunner {
 public:
  explicit SkillLibraryRunner(std::shared_ptr<const agent::SkillLibrary> library,
                              SkillInstallOptions install = {});

  std::vector<server::SkillDescription> skills() const override;
  // The loaded skill that serves a vocabulary or runtime subgoal text, or "".
  std::string skill_for(const std::string& subgoal_text) const override;
  std::unique_ptr<server::SkillSession> open(const std::string& skill) const override;
  std::string install(const std::string& skill, const std::string& checkpoint) override;

 private:
  std::shared_ptr<const agent::SkillLibrary> library() const;
  // The install rule; returns why not when the candidate is refused.
  std::string refusal(const agent::SkillLibrary& current, const agent::SkillLibrary& candidate,
                      agent::Skill skill) const;

  SkillInstallOptions install_;
  std::mutex install_mu_;  // serialises install()
  mutable std::mutex mu_;  // guards library_ (readers take a snapshot)
  std::shared_ptr<const agent::SkillLibrary> library_;
};

}  // namespace vlmhrl::server_app

#endif
