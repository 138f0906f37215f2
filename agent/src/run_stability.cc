#include "vlmhrl/agent/run_stability.h"

#include <algorithm>

namespace vlmhrl::agent {

RunStability run_stability(const Polyline& ret) {
  RunStability s;
  s.evaluations = static_cast<int>(ret.y.size());
  double best = 0.0;
  bool fallen = false;
  for (double y : ret.y) {
    if (s.reached_floor) {
      s.worst_after_floor = s.evaluations_after_floor == 0 ? y : std::min(s.worst_after_floor, y);
      ++s.evaluations_after_floor;
      const bool below = y < kFallFraction * best;
      if (below) ++s.fallen_evaluations;
      if (below && !fallen) ++s.falls;
      fallen = below;
    }
    best = std::max(best, y);
    if (!s.reached_floor && best >= kFallFloor) s.reached_floor = true;
  }
  return s;
}

}  // namespace vlmhrl::agent
