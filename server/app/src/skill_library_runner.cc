#include "vlmhrl/server_app/skill_library_runner.h"

#ifdef VLMHRL_HAVE_SKILLS

#include <cstdio>
#include <stdexcept>

#include "vlmhrl/agent/env_api.h"
#include "vlmhrl/agent/skills_api.h"
#include "vlmhrl/base/atomic_file.h"
#include "vlmhrl/server/convert.h"

namespace vlmhrl::server_app {

namespace {

class Session final : public server::SkillSession {
 public:
  Session(std::shared_ptr<const agent::SkillLibrary> library, agent::Skill skill)
      : runner_(std::move(library), 1), skill_(skill) {
    runner_.begin_episode(0);
  }

  server::SkillStep step(const std::string& subgoal_text,
                         const server::Observation& observation) override {
    if (observation.kind != server::Observation::Kind::kSymbolic) {
      server::throw_invalid("observation: skills read BabyAI symbolic views, not images");
    }
    if (!started_ || subgoal_text != text_) {
      const auto sg = agent::subgoal_of_text(subgoal_text);
      if (!sg) server::throw_invalid("subgoal_text: \"" + subgoal_text + "\" is no subgoal");
      if (sg->skill != skill_) {
        server::throw_invalid("subgoal_text: \"" + subgoal_text + "\" is not a " +
                              std::string(agent::skill_name(skill_)) + " subgoal");
      }
      runner_.begin_subgoal(0, *sg, subgoal_text);
      text_ = subgoal_text;
      started_ = true;
    }
    const int slot = 0;
    int32_t action = 0;
    server::SkillStep out;
    runner_.act(std::span<const int>(&slot, 1), observation.grid.data(), &action,
                out.action_probs.data(), &out.value);
    out.action = static_cast<std::uint32_t>(action);
    return out;
  }

  void reset() override {
    runner_.begin_episode(0);  // the next subgoal starts with zero memory
    started_ = false;
  }

 private:
  agent::SkillRunner runner_;
  agent::Skill skill_;
  std::string text_;
  bool started_ = false;
};

}  // namespace

SkillLibraryRunner::SkillLibraryRunner(std::shared_ptr<const agent::SkillLibrary> library,
                                       SkillInstallOptions install)
    : install_(std::move(install)), library_(std::move(library)) {
  if (!library_) throw std::invalid_argument("skill runner: no library");
  if (install_.install_dir.empty() || !std::filesystem::exists(install_.install_dir)) return;
  // Skills installed before a restart.
  for (int k = 0; k < agent::kNumSkills; ++k) {
    const auto skill = static_cast<agent::Skill>(k);
    const auto path =
        install_.install_dir / (std::string(agent::skill_name(skill)) + ".safetensors");
    if (!std::filesystem::exists(path)) continue;
    auto candidate = library_->with_file(skill, path);
    if (refusal(*library_, *candidate, skill).empty()) library_ = std::move(candidate);
  }
}

std::shared_ptr<const agent::SkillLibrary> SkillLibraryRunner::library() const {
  std::lock_guard lock(mu_);
  return library_;
}

std::string SkillLibraryRunner::refusal(const agent::SkillLibrary& current,
                                        const agent::SkillLibrary& candidate,
                                        agent::Skill skill) const {
  const double got = candidate.info(skill).eval_success;
  char buf[160];
  if (!current.has(skill)) {
    if (got >= install_.min_success) return "";
    std::snprintf(buf, sizeof buf, "its recorded success %.3f is below the %.3f needed", got,
                  install_.min_success);
    return buf;
  }
  const double have = current.info(skill).eval_success;
  if (got > have) return "";
  std::snprintf(buf, sizeof buf, "its recorded success %.3f does not beat the loaded %.3f", got,
                have);
  return buf;
}

std::string SkillLibraryRunner::install(const std::string& skill_name,
                                        const std::string& checkpoint) {
  const auto skill = agent::parse_skill(skill_name);
  if (!skill) throw std::invalid_argument("install: unknown skill \"" + skill_name + "\"");
  // One install at a time; the file loads happen outside mu_, so RunSkill never waits on them.
  std::lock_guard installing(install_mu_);
  const auto current = library();
  auto candidate = current->with_file(*skill, checkpoint);
  const std::string why = refusal(*current, *candidate, *skill);
  if (!why.empty()) return "not installed: " + why;
  if (!install_.install_dir.empty()) {
    namespace fs = std::filesystem;
    fs::create_directories(install_.install_dir);
    const fs::path dst = install_.install_dir / (skill_name + ".safetensors");
    base::copy_file_atomically(checkpoint, dst);
    candidate = current->with_file(*skill, dst);
  }
  {
    std::lock_guard lock(mu_);
    library_ = candidate;
  }
  char buf[200];
  const agent::SkillInfo& info = candidate->info(*skill);
  std::snprintf(buf, sizeof buf, "installed %s (recorded success %.3f over %d episodes)",
                skill_name.c_str(), info.eval_success, info.eval_episodes);
  return buf;
}

std::vector<server::SkillDescription> SkillLibraryRunner::skills() const {
  const auto lib = library();
  std::vector<server::SkillDescription> out;
  for (agent::Skill s : lib->skills()) {
    const agent::SkillInfo& info = lib->info(s);
    out.push_back({std::string(agent::skill_name(s)), info.level,
                   info.eval_success < 0 ? 0.0 : info.eval_success, info.path.string()});
  }
  return out;
}

std::string SkillLibraryRunner::skill_for(const std::string& subgoal_text) const {
  const auto sg = agent::subgoal_of_text(subgoal_text);
  if (!sg || !library()->has(sg->skill)) return "";
  return std::string(agent::skill_name(sg->skill));
}

std::unique_ptr<server::SkillSession> SkillLibraryRunner::open(const std::string& skill) const {
  const auto s = agent::parse_skill(skill);
  auto lib = library();
  if (!s || !lib->has(*s)) {
    throw std::invalid_argument("skill: \"" + skill + "\" is not loaded on this server");
  }
  return std::make_unique<Session>(std::move(lib), *s);
}

}  // namespace vlmhrl::server_app

#endif
