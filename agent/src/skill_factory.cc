#include <stdexcept>
#include <string>

#include "vlmhrl/agent/pretrained_skills.h"
#include "vlmhrl/agent/skill_executor.h"

namespace vlmhrl::agent {

std::unique_ptr<SkillExecutor> make_skill_executor(std::string_view kind,
                                                   const std::string& skills_dir) {
  if (kind == "oracle") return std::make_unique<OracleSkillExecutor>();
  if (kind == "pretrained") {
#ifdef VLMHRL_HAVE_SKILLS
    return load_pretrained_skills(skills_dir);
#else
    throw std::runtime_error("skills: this build has no skills module (skills dir \"" + skills_dir +
                             "\"); use --skills oracle");
#endif
  }
  throw std::invalid_argument("skills: unknown kind \"" + std::string(kind) +
                              "\" (expected oracle or pretrained)");
}

}  // namespace vlmhrl::agent
