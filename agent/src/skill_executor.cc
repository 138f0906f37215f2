#include "vlmhrl/agent/skill_executor.h"

#include <stdexcept>

namespace vlmhrl::agent {

env::Action OracleSkillExecutor::act(const env::Env& env, std::span<const uint8_t>,
                                     const env::SubgoalOracle& oracle) {
  return expert_.act(env, oracle.instr());
}

SubgoalRun run_subgoal(env::Env& env, const env::Subgoal& subgoal, int previous_subgoal_id,
                       SkillExecutor& executor, int budget) {
  if (budget < 1)
    throw std::invalid_argument("run_subgoal: budget must be >= 1, got " + std::to_string(budget));
  env::SubgoalOracle oracle;
  oracle.select(subgoal, env);
  SubgoalRun run;
  run.text = oracle.text();
  executor.begin_subgoal(subgoal, run.text, subgoal.id != previous_subgoal_id);
  uint8_t obs[kObservationBytes];
  env.observe(obs);
  while (true) {
    const env::Action a = executor.act(env, obs, oracle);
    const env::StepResult r = env.step(a);
    ++run.steps;
    env.observe(obs);
    run.observations.insert(run.observations.end(), obs, obs + kObservationBytes);
    run.last_reward = r.reward;
    if (oracle.status(env, a) == env::Status::Success) {
      run.outcome = SubgoalOutcome::kSuccess;
    } else if (run.steps >= budget) {
      run.outcome = SubgoalOutcome::kFailure;
    }
    if (r.done()) run.episode_done = true;
    if (run.outcome != SubgoalOutcome::kInProgress || run.episode_done) break;
  }
  return run;
}

}  // namespace vlmhrl::agent
