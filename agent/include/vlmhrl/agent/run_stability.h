// How steady one run's greedy evaluation curve is: the falls the research matrix's stability
// item asks about (a nearly deterministic policy moved by one update), counted from the CSV.
#pragma once

#include "vlmhrl/agent/plot.h"

namespace vlmhrl::agent {

// An evaluation has fallen when its return is below kFallFraction of the best return before
// it, once that best is at least kFallFloor (a run still near 0 has nothing to fall from).
inline constexpr double kFallFraction = 0.5;
inline constexpr double kFallFloor = 0.2;

struct RunStability {
  int evaluations = 0;              // points of the curve
  int falls = 0;                    // separate falls: runs of consecutive fallen evaluations
  int fallen_evaluations = 0;       // evaluations below the mark
  bool reached_floor = false;       // the best return reached kFallFloor
  int evaluations_after_floor = 0;  // evaluations after the one where the best reached it
  double worst_after_floor = 0.0;   // the lowest of those (0 if there are none)
};

// `ret` is greedy return against frames, in frame order.
RunStability run_stability(const Polyline& ret);

}  // namespace vlmhrl::agent
