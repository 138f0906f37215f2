#include "vlmhrl/server_app/skill_library_runner.h"

#ifdef VLMHRL_HAVE_SKILLS

#include <stdexcept>

#include "vlmhrl/server/convert.h"

namespace vlmhrl::server_app {

std::optional<env::Subgoal> subgoal_for_text(const std::string& text) {
  for (const env::Subgoal& sg : env::seven_skill_vocabulary()) {
    if (sg.text == text) return sg;
  }
  // "drop the red ball next to the blue box" -> "drop next to the blue box".
  const std::string prefix = "drop the ", middle = " next to ";
  const auto at = text.find(middle);
  if (text.rfind(prefix, 0) == 0 && at != std::string::npos) {
    const std::string vocab_text = "drop next to " + text.substr(at + middle.size());
    for (const env::Subgoal& sg : env::six_skill_vocabulary()) {
      if (sg.text == vocab_text) return sg;
    }
  }
  return std::nullopt;
}

namespace {

class Session final : public server::SkillSession {
 public:
  Session(std::shared_ptr<const skills::SkillLibrary> library, env::Skill skill)
      : runner_(std::move(library), 1), skill_(skill) {
    runner_.begin_episode(0);
  }

  server::SkillStep step(const std::string& subgoal_text,
                         const server::Observation& observation) override {
    if (observation.kind != server::Observation::Kind::kSymbolic) {
      server::throw_invalid("observation: skills read BabyAI symbolic views, not images");
    }
    if (!started_ || subgoal_text != text_) {
      const auto sg = subgoal_for_text(subgoal_text);
      if (!sg) server::throw_invalid("subgoal_text: \"" + subgoal_text + "\" is no subgoal");
      if (sg->skill != skill_) {
        server::throw_invalid("subgoal_text: \"" + subgoal_text + "\" is not a " +
                              std::string(env::skill_name(skill_)) + " subgoal");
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
  skills::SkillRunner runner_;
  env::Skill skill_;
  std::string text_;
  bool started_ = false;
};

}  // namespace

SkillLibraryRunner::SkillLibraryRunner(std::shared_ptr<const skills::SkillLibrary> library)
    : library_(std::move(library)) {
  if (!library_) throw std::invalid_argument("skill runner: no library");
}

std::vector<server::SkillDescription> SkillLibraryRunner::skills() const {
  std::vector<server::SkillDescription> out;
  for (env::Skill s : library_->skills()) {
    const skills::SkillInfo& info = library_->info(s);
    out.push_back({std::string(env::skill_name(s)), info.level,
                   info.eval_success < 0 ? 0.0 : info.eval_success, info.path.string()});
  }
  return out;
}

std::string SkillLibraryRunner::skill_for(const std::string& subgoal_text) const {
  const auto sg = subgoal_for_text(subgoal_text);
  if (!sg || !library_->has(sg->skill)) return "";
  return std::string(env::skill_name(sg->skill));
}

std::unique_ptr<server::SkillSession> SkillLibraryRunner::open(const std::string& skill) const {
  const auto s = env::parse_skill(skill);
  if (!s || !library_->has(*s)) {
    throw std::invalid_argument("skill: \"" + skill + "\" is not loaded on this server");
  }
  return std::make_unique<Session>(library_, *s);
}

}  // namespace vlmhrl::server_app

#endif
