#include "vlmhrl/robot/records.h"
#include "vlmhrl/agent/env_api.h"

#include <string>

namespace vlmhrl::robot {

v1::Observation symbolic_observation(const uint8_t* bytes, int direction) {
  v1::Observation o;
  o.mutable_symbolic()->set_grid(reinterpret_cast<const char*>(bytes), agent::kObservationBytes);
  o.set_direction(static_cast<std::uint32_t>(direction));
  return o;
}

v1::SubgoalStatus subgoal_status(agent::SubgoalOutcome outcome) {
  switch (outcome) {
    case agent::SubgoalOutcome::kSuccess:
      return v1::SUBGOAL_STATUS_SUCCESS;
    case agent::SubgoalOutcome::kFailure:
      return v1::SUBGOAL_STATUS_FAILURE;
    case agent::SubgoalOutcome::kInProgress:
      break;
  }
  return v1::SUBGOAL_STATUS_IN_PROGRESS;
}

v1::SubgoalRecord subgoal_record(std::uint32_t seq, const agent::Subgoal& subgoal,
                                 const agent::SubgoalRun& run, int start_step, int end_step,
                                 int direction) {
  v1::SubgoalRecord r;
  r.set_subgoal_seq(seq);
  r.set_subgoal_id(static_cast<std::uint32_t>(subgoal.id));
  r.set_subgoal_text(run.text);
  r.set_skill(std::string(agent::skill_name(subgoal.skill)));
  r.set_start_step(static_cast<std::uint32_t>(start_step));
  r.set_end_step(static_cast<std::uint32_t>(end_step));
  for (int k = 0; k < run.steps; ++k) {
    *r.add_observations() = symbolic_observation(
        &run.observations[static_cast<std::size_t>(k) * agent::kObservationBytes], direction);
  }
  r.set_status(subgoal_status(run.outcome));
  r.set_reward(run.last_reward);
  return r;
}

}  // namespace vlmhrl::robot
