// The parts of skills/ that agent's users reach: the pretrained skill library and its
// runner, and the skill and baseline training loop. The server's adapter names them through
// agent. Present when the build has skills/ (VLMHRL_HAVE_SKILLS).
#pragma once

#ifdef VLMHRL_HAVE_SKILLS

#include "vlmhrl/skills/library.h"
#include "vlmhrl/skills/skill_levels.h"
#include "vlmhrl/skills/train_loop.h"

namespace vlmhrl::agent {

using skills::basic_level;
using skills::parse_skill_or_throw;
using skills::run_training;
using skills::SkillInfo;
using skills::SkillLibrary;
using skills::SkillRunner;
using skills::TrainConfig;
using skills::TrainJob;
using skills::TrainProgress;

}  // namespace vlmhrl::agent

#endif  // VLMHRL_HAVE_SKILLS
