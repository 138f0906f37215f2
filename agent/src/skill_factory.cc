#include <stdexcept>
#include <string>

#include "vlmhrl/agent/skill_executor.h"

namespace vlmhrl::agent {

std::unique_ptr<SkillExecutor> make_skill_executor(std::string_view kind,
                                                   const std::string& skills_dir) {
  if (kind == "oracle") return std::make_unique<OracleSkillExecutor>();
  if (kind == "pretrained")
    throw std::runtime_error(
        "skills: pretrained skill networks are not wired into the HRL loop yet (skills dir \"" +
        skills_dir + "\"); use --skills oracle");
  throw std::invalid_argument("skills: unknown kind \"" + std::string(kind) +
                              "\" (expected oracle or pretrained)");
}

}  // namespace vlmhrl::agent
