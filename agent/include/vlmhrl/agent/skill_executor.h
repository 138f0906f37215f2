// Low-level execution of a subgoal (docs/design/high-level-policy.md §6.2): a SkillExecutor turns
// the current state into primitive actions for the selected subgoal; run_subgoal() applies the
// rules every executor obeys: the oracle Psi decides Success after each step, the step budget (16
// by default) decides Failure, and the episode's end stops the subgoal (status may then stay
// InProgress). Skill memory is reset only when the new subgoal's id differs from the
// previous subgoal's.
//
// Implementations:
// - OracleSkillExecutor: the env's privileged expert planner acting on the subgoal's
//   instruction. It reads the true state, so it is an upper bound on what trained skills can
//   do and a testing aid: it is NOT the paper's setting, where pretrained skill networks act.
// - PretrainedSkillExecutor (pretrained_skills.h): the trained BabyAI skill networks.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "vlmhrl/agent/history.h"
#include "vlmhrl/env/env.h"
#include "vlmhrl/env/expert.h"
#include "vlmhrl/env/subgoals.h"

namespace vlmhrl::agent {

class SkillExecutor {
 public:
  virtual ~SkillExecutor() = default;
  virtual std::string_view name() const = 0;
  // A new subgoal starts. `mission` is its runtime text (DropNextTo names the carried object).
  // reset_memory: true on the first subgoal of an episode and whenever the subgoal id differs
  // from the previous subgoal's; otherwise the skill keeps its recurrent memory.
  virtual void begin_subgoal(const env::Subgoal& subgoal, const std::string& mission,
                             bool reset_memory) = 0;
  // Next primitive action from the current observation (147 bytes). env and oracle expose
  // the true state for privileged executors; learned skills read only the observation.
  virtual env::Action act(const env::Env& env, std::span<const uint8_t> observation,
                          const env::SubgoalOracle& oracle) = 0;
  // Throws std::invalid_argument naming a subgoal of the list this executor cannot run (a
  // level's subgoals, checked before training or evaluating on it).
  virtual void check_serves(std::span<const env::Subgoal> subgoals) const { (void)subgoals; }
};

// The privileged expert acting on the subgoal instruction ("oracle skills"). Upper bound and
// testing aid, not the paper's setting (see the file comment).
class OracleSkillExecutor final : public SkillExecutor {
 public:
  std::string_view name() const override { return "oracle"; }
  void begin_subgoal(const env::Subgoal&, const std::string&, bool) override {}
  env::Action act(const env::Env& env, std::span<const uint8_t> observation,
                  const env::SubgoalOracle& oracle) override;

 private:
  env::Expert expert_;
};

// Creates the executor named by `kind`: "oracle", or "pretrained" (skill networks loaded from
// `skills_dir`, empty = the shipped skills/pretrained). Throws std::invalid_argument for an
// unknown kind and std::runtime_error when pretrained skills are not available.
std::unique_ptr<SkillExecutor> make_skill_executor(std::string_view kind,
                                                   const std::string& skills_dir = {});

// One executed subgoal.
struct SubgoalRun {
  SubgoalOutcome outcome = SubgoalOutcome::kInProgress;
  int steps = 0;                      // primitive steps taken (>= 1)
  double last_reward = 0.0;           // env reward of the last primitive step (unscaled)
  bool episode_done = false;          // the env's episode ended during this subgoal
  std::string text;                   // runtime text (skill mission and history text)
  std::vector<uint8_t> observations;  // steps * 147 bytes: each post-action observation
};

// Runs `subgoal` from the env's current state (docs/design/high-level-policy.md §6.2) with `budget`
// primitive steps at most. previous_subgoal_id: the id of the previous subgoal of this episode, -1
// at its start.
SubgoalRun run_subgoal(env::Env& env, const env::Subgoal& subgoal, int previous_subgoal_id,
                       SkillExecutor& executor, int budget);

}  // namespace vlmhrl::agent
