// The wire form of what a simulated robot sees and does: its symbolic observations and the
// record of each subgoal it ran (agent::run_subgoal), as ProposeSubgoal and
// ReportSubgoalResult carry them.
#pragma once

#include <cstdint>

#include "vlmhrl/agent/env_api.h"
#include "vlmhrl/agent/skill_executor.h"
#include "vlmhrl/v1/subgoal.pb.h"

namespace vlmhrl::robot {

// A 147-byte symbolic view and the agent's heading.
v1::Observation symbolic_observation(const uint8_t* bytes, int direction);

v1::SubgoalStatus subgoal_status(agent::SubgoalOutcome outcome);

// The record of subgoal `seq` (`subgoal`, run from env step `start_step` to `end_step`): its
// text as run, the skill, every post-action observation (with the heading `direction`), the
// status and the last reward. The proposal's fields (version, log-probability, value) are
// the caller's.
v1::SubgoalRecord subgoal_record(std::uint32_t seq, const agent::Subgoal& subgoal,
                                 const agent::SubgoalRun& run, int start_step, int end_step,
                                 int direction);

}  // namespace vlmhrl::robot
