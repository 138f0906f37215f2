// The stability measure of the matrix report: falls of a greedy evaluation curve below half of
// its best so far, counted once per run of fallen evaluations, armed only once the best is
// worth falling from.
#include "vlmhrl/agent/run_stability.h"

#include <gtest/gtest.h>

namespace vlmhrl::agent {
namespace {

Polyline curve(std::vector<double> y) {
  Polyline p;
  for (size_t i = 0; i < y.size(); ++i) p.x.push_back(25'000.0 * static_cast<double>(i));
  p.y = std::move(y);
  return p;
}

TEST(RunStability, CountsEachFallOnceAndItsEvaluations) {
  // Best 0.9 at the third point; 0.3 and 0.0 are one fall, 0.8 recovers, 0.44 falls again.
  const RunStability s = run_stability(curve({0.0, 0.5, 0.9, 0.3, 0.0, 0.8, 0.44, 0.9}));
  EXPECT_EQ(s.evaluations, 8);
  EXPECT_EQ(s.falls, 2);
  EXPECT_EQ(s.fallen_evaluations, 3);
  EXPECT_TRUE(s.reached_floor);
  EXPECT_EQ(s.evaluations_after_floor, 6);
  EXPECT_DOUBLE_EQ(s.worst_after_floor, 0.0);
}

TEST(RunStability, HalfOfTheBestIsNotAFall) {
  const RunStability s = run_stability(curve({0.1, 0.8, 0.4, 0.6}));
  EXPECT_EQ(s.falls, 0);
  EXPECT_EQ(s.fallen_evaluations, 0);
  EXPECT_DOUBLE_EQ(s.worst_after_floor, 0.4);
}

TEST(RunStability, TheEvaluationThatReachesTheFloorIsNotItsLowest) {
  // An untrained policy already at 0.585 reaches the floor at frame 0; the lowest after it is
  // the trained policy's 0.87, not the starting point.
  const RunStability s = run_stability(curve({0.585, 0.87, 0.9, 0.91}));
  EXPECT_EQ(s.evaluations_after_floor, 3);
  EXPECT_DOUBLE_EQ(s.worst_after_floor, 0.87);
  // Reached at the last evaluation: nothing after it to report.
  EXPECT_EQ(run_stability(curve({0.0, 0.1, 0.3})).evaluations_after_floor, 0);
}

TEST(RunStability, ARunThatNeverReachesTheFloorHasNothingToFallFrom) {
  // The baseline's greedy curve: 0.15 then 0.0 is below half its best, but its best is noise.
  const RunStability s = run_stability(curve({0.0, 0.15, 0.0, 0.05}));
  EXPECT_EQ(s.falls, 0);
  EXPECT_FALSE(s.reached_floor);
}

}  // namespace
}  // namespace vlmhrl::agent
