// The subgoal execution rules every SkillExecutor obeys (docs/design/high-level-policy.md §6.2):
// Psi decides Success, the step budget decides Failure, the episode's end stops a subgoal, and
// skill memory is reset only when the subgoal id changes. Also the oracle skills on a testing
// level.
#include <gtest/gtest.h>

#include <vector>

#include "vlmhrl/agent/skill_executor.h"
#include "vlmhrl/env/levels.h"

namespace vlmhrl::agent {
namespace {

// Always turns left (never achieves anything) and records the reset flags it receives.
class SpinningExecutor final : public SkillExecutor {
 public:
  std::string_view name() const override { return "spin"; }
  void begin_subgoal(const env::Subgoal&, const std::string& mission, bool reset) override {
    resets.push_back(reset);
    missions.push_back(mission);
  }
  env::Action act(const env::Env&, std::span<const uint8_t> obs,
                  const env::SubgoalOracle&) override {
    EXPECT_EQ(obs.size(), static_cast<size_t>(kObservationBytes));
    ++calls;
    return env::Action::Left;
  }
  std::vector<bool> resets;
  std::vector<std::string> missions;
  int calls = 0;
};

env::Env level_env(const env::Level& level, uint64_t seed) {
  env::Env e;
  level.reset(e, seed);
  return e;
}

TEST(RunSubgoal, BudgetExhaustedSubgoalFails) {
  const auto level = env::make_level("DiscoverHiddenBallBlueBoxR2");
  env::Env e = level_env(*level, 3);
  SpinningExecutor spin;
  const SubgoalRun r = run_subgoal(e, level->subgoals()[0], -1, spin, 16);
  EXPECT_EQ(r.outcome, SubgoalOutcome::kFailure);
  EXPECT_EQ(r.steps, 16);
  EXPECT_EQ(spin.calls, 16);
  EXPECT_EQ(r.observations.size(), 16u * kObservationBytes);
  EXPECT_FALSE(r.episode_done);
  EXPECT_EQ(e.step_count(), 16);
  EXPECT_EQ(r.text, "open the blue box");

  SpinningExecutor spin5;
  EXPECT_EQ(run_subgoal(e, level->subgoals()[0], -1, spin5, 5).steps, 5);
  EXPECT_THROW(run_subgoal(e, level->subgoals()[0], -1, spin5, 0), std::invalid_argument);
}

TEST(RunSubgoal, PostActionObservationsAreRecorded) {
  const auto level = env::make_level("DiscoverHiddenBallBlueBoxR2");
  env::Env e = level_env(*level, 4);
  env::Env copy = e;
  SpinningExecutor spin;
  const SubgoalRun r = run_subgoal(e, level->subgoals()[1], -1, spin, 3);
  for (int s = 0; s < 3; ++s) {
    copy.step(env::Action::Left);
    uint8_t obs[kObservationBytes];
    copy.observe(obs);
    EXPECT_TRUE(
        std::equal(obs, obs + kObservationBytes, r.observations.begin() + s * kObservationBytes))
        << "step " << s;
  }
}

TEST(RunSubgoal, MemoryIsResetOnlyWhenTheSubgoalIdChanges) {
  const auto level = env::make_level("DiscoverHiddenBallBlueBoxR2");
  env::Env e = level_env(*level, 5);
  SpinningExecutor spin;
  const auto& set = level->subgoals();
  int previous = -1;
  for (int id : {0, 0, 1, 1, 1, 2, 0}) {
    run_subgoal(e, set[static_cast<size_t>(id)], previous, spin, 2);
    previous = id;
  }
  EXPECT_EQ(spin.resets, (std::vector<bool>{true, false, true, false, false, true, true}));
}

TEST(RunSubgoal, EpisodeEndStopsTheSubgoalInProgress) {
  const auto level = env::make_level("DiscoverHiddenBallBlueBoxR2");
  env::Env e = level_env(*level, 6);
  e.set_step_count(e.max_steps() - 3);
  SpinningExecutor spin;
  const SubgoalRun r = run_subgoal(e, level->subgoals()[0], -1, spin, 16);
  EXPECT_TRUE(r.episode_done);
  EXPECT_EQ(r.steps, 3);
  EXPECT_EQ(r.outcome, SubgoalOutcome::kInProgress);
}

TEST(OracleSkills, SolveDiscoverHiddenBallWithinTheBudget) {
  const auto level = env::make_level("DiscoverHiddenBallBlueBoxR2");
  const auto& set = level->subgoals();
  int solved = 0;
  for (uint64_t seed = 0; seed < 10; ++seed) {
    env::Env e = level_env(*level, seed);
    OracleSkillExecutor oracle;
    const SubgoalRun open = run_subgoal(e, set[0], -1, oracle, 16);
    EXPECT_EQ(open.outcome, SubgoalOutcome::kSuccess) << "seed " << seed;
    // The mission names the hidden ball: "pick up the red ball" or "... green ball".
    const int pick = e.mission().find("red") != std::string::npos ? 2 : 1;
    const SubgoalRun up = run_subgoal(e, set[static_cast<size_t>(pick)], 0, oracle, 16);
    EXPECT_EQ(up.outcome, SubgoalOutcome::kSuccess) << "seed " << seed;
    if (up.episode_done && up.last_reward > 0.0) ++solved;
  }
  EXPECT_EQ(solved, 10);
}

TEST(SkillExecutorFactory, NamesTheKinds) {
  EXPECT_EQ(make_skill_executor("oracle")->name(), "oracle");
  EXPECT_THROW(make_skill_executor("telepathy"), std::invalid_argument);
}

}  // namespace
}  // namespace vlmhrl::agent
