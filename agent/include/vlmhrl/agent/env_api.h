// The parts of env/ that agent's users reach: levels and their subgoal sets, the skills'
// names, the environment a skill executor steps, and episode videos. The server's adapter and
// the simulated robot (client/robot, vlmhrl-agent) name them through agent, as agent's own
// interfaces (SkillExecutor, collect_episode) already do.
#pragma once

#include "vlmhrl/env/env.h"
#include "vlmhrl/env/expert.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/render.h"
#include "vlmhrl/env/subgoals.h"

namespace vlmhrl::agent {

using env::Action;
using env::add_caption;
using env::Env;
using env::EpisodeVideo;
using env::kNumSkills;
using env::Level;
using env::make_level;
using env::parse_skill;
using env::render_full;
using env::Skill;
using env::skill_name;
using env::Subgoal;
using env::subgoal_of_text;
using env::subgoal_text_in_view;
using env::SubgoalOracle;

}  // namespace vlmhrl::agent
