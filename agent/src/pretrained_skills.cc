#include "vlmhrl/agent/pretrained_skills.h"

#ifdef VLMHRL_HAVE_SKILLS

#include <stdexcept>
#include <string>

namespace vlmhrl::agent {

PretrainedSkillExecutor::PretrainedSkillExecutor(
    std::shared_ptr<const skills::SkillLibrary> library)
    : runner_(std::move(library), 1) {
  runner_.begin_episode(0);
}

void PretrainedSkillExecutor::begin_subgoal(const env::Subgoal& subgoal, const std::string& mission,
                                            bool reset_memory) {
  // run_subgoal() decides the reset (docs/design/high-level-policy.md §6.2); a new episode in the
  // slot forces it even when the previous episode ended on a subgoal with the same id.
  if (reset_memory) runner_.begin_episode(0);
  runner_.begin_subgoal(0, subgoal, mission);
}

env::Action PretrainedSkillExecutor::act(const env::Env&, std::span<const uint8_t> observation,
                                         const env::SubgoalOracle&) {
  if (observation.size() != static_cast<size_t>(kObservationBytes))
    throw std::invalid_argument("pretrained skills: observation of " +
                                std::to_string(observation.size()) + " bytes, expected 147");
  const int slot = 0;
  int32_t action = 0;
  runner_.act(std::span<const int>(&slot, 1), observation.data(), &action);
  return static_cast<env::Action>(action);
}

void PretrainedSkillExecutor::check_serves(std::span<const env::Subgoal> subgoals) const {
  for (const env::Subgoal& sg : subgoals) {
    if (!library().has(skills::skill_for(sg)))
      throw std::invalid_argument("pretrained skills: no " +
                                  std::string(env::skill_name(skills::skill_for(sg))) +
                                  " skill loaded for subgoal \"" + sg.text + "\"");
  }
}

std::shared_ptr<const skills::SkillLibrary> load_skill_library(const std::filesystem::path& dir) {
  const std::filesystem::path d = dir.empty() ? skills::SkillLibrary::default_dir() : dir;
  auto library = skills::SkillLibrary::load(d);
  if (library->skills().empty())
    throw std::runtime_error("skills: no <Skill>.safetensors in \"" + d.string() +
                             "\" (train them with vlmhrl-skills, or use --skills oracle)");
  return library;
}

std::unique_ptr<PretrainedSkillExecutor> load_pretrained_skills(const std::filesystem::path& dir) {
  return std::make_unique<PretrainedSkillExecutor>(load_skill_library(dir));
}

}  // namespace vlmhrl::agent

#endif  // VLMHRL_HAVE_SKILLS
