// The agent's 7x7x3 egocentric observation (docs/design/environment.md §4).
#pragma once

#include <array>
#include <cstdint>

#include "vlmhrl/env/types.h"

namespace vlmhrl::env {

// Visibility of each view cell, indexed vx * 7 + vy (same cell order as the observation).
using VisMask = std::array<bool, kViewSize * kViewSize>;

// Flat index of channel c of view cell (vx, vy): (vx * 7 + vy) * 3 + c.
inline constexpr int obs_index(int vx, int vy, int c) {
  return (vx * kViewSize + vy) * 3 + c;
}

// World cell seen at view cell (vx, vy) by an agent at pos facing dir:
// pos + F * (6 - vy) + R * (vx - 3). May lie outside the grid.
inline constexpr Vec2 view_to_world(Vec2 pos, Dir dir, int vx, int vy) {
  return pos + dir_vec(dir) * (kAgentViewY - vy) + right_vec(dir) * (vx - kAgentViewX);
}

// Visibility propagation of docs/design/environment.md §4.3 over an opacity pattern indexed
// vx * 7 + vy.
VisMask compute_visibility(const std::array<bool, kViewSize * kViewSize>& opaque);

}  // namespace vlmhrl::env
