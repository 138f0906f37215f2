// The privileged expert: a planner that reads the true state (the full grid, box
// contents, and the instruction's verifier state) and returns the next primitive action
// toward an instruction. It re-plans from scratch on every call, so it can be asked at any
// state, including states reached by a different acting agent (DAgger-style advice).
//
// Privileged means: it plans over the whole grid (by default it also knows where every
// object is; ExpertKnowledge::kSeenCells limits that to the cells seen so far); it
// knows what every box holds (a hidden target is reached by opening its box); and it reads
// the verifier state the instruction carries (the pass-door state machine, the object a
// drop instruction designated, what the verifier saw carried on the previous step).
//
// Planning: shortest action sequences over (cell, direction) states, where a closed door
// on the way costs a toggle and a key/ball/box on the way can be picked up and put where it
// keeps the goal reachable when no clear path exists. Passing a door ends with a search
// over (cell, direction, turn count) that reproduces the verifier's rule: a forward with no
// net turn after which the cell ahead is empty (sidestepping objects behind the door).
#pragma once

#include <memory>
#include <vector>

#include "vlmhrl/env/env.h"
#include "vlmhrl/env/instr.h"
#include "vlmhrl/env/subgoals.h"
#include "vlmhrl/env/types.h"

namespace vlmhrl::env {

// What the expert may know about object positions.
enum class ExpertKnowledge {
  // The whole grid (the default; the reference traces and the oracle skills use it).
  kFullGrid,
  // Only cells the agent's view has covered during this episode, OR-accumulated on every
  // act() call (so ask it at every step, as the BabyAI bot updates its vis_mask): a target
  // not seen yet is searched for by facing the cheapest unseen cell first. Paths are still
  // planned over the true grid. Its actions depend only on what an agent with memory could
  // know, which makes its labels learnable for imitation.
  kSeenCells,
};

class Expert {
 public:
  Expert();
  explicit Expert(ExpertKnowledge knowledge);
  ~Expert();
  Expert(Expert&&) noexcept;
  Expert& operator=(Expert&&) noexcept;

  // Next action toward `instr`, an instruction reset against this episode (reset() then
  // verify() after every step); its verifier state is read, never changed. Works for every
  // leaf kind (go to, pick up, open door, open box, pass door, put next, drop next / not
  // next, drop nothing) and for before/after/and compositions (the pending leaf first).
  // Returns Action::Done when it finds no way to make progress (see solvable()).
  Action act(const Env& env, const Instr& instr);
  // Next action toward the env's own mission.
  Action act(const Env& env) { return act(env, env.mission_instr()); }
  // Next action toward the subgoal an oracle tracks (select() it, then status() each step).
  Action act(const Env& env, const SubgoalOracle& oracle) { return act(env, oracle.instr()); }

  // False when the last act() found the goal impossible from that state (e.g. "drop next to
  // X" with nothing designated, or an unreachable target); it then returned Action::Done.
  bool solvable() const { return solvable_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  bool solvable_ = true;
};

// Outcome of an expert rollout.
struct ExpertRun {
  bool success = false;
  double episode_return = 0.0;
  int steps = 0;
  std::vector<Action> actions;
};

// Plays the env's mission with the expert until it terminates or truncates.
ExpertRun run_expert_episode(Env& env, Expert& expert);

// Plays `subgoal` (already reset against env) with the expert, verifying it after every
// step, for at most `budget` steps or until the env's episode ends. The env's own mission
// still steps along. success = the subgoal verified success.
ExpertRun run_expert_subgoal(Env& env, Instr& subgoal, Expert& expert, int budget);

}  // namespace vlmhrl::env
