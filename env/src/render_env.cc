// Rendering of Env states: the full grid with the agent's visible cells highlighted, and
// the agent's-eye view (the same picture as the symbolic observation).
#include <array>
#include <vector>

#include "vlmhrl/env/env.h"
#include "vlmhrl/env/render.h"

namespace vlmhrl::env {

Image render_full(const Env& env, TileRenderer& tiles, bool highlight) {
  const int w = env.width(), h = env.height();
  std::vector<std::uint8_t> cells(static_cast<std::size_t>(w) * h * 3);
  env.encode_grid(cells.data());
  std::vector<std::uint8_t> flags;
  if (highlight) {
    flags.assign(static_cast<std::size_t>(w) * h, 0);
    const VisMask mask = env.visibility();
    for (int vx = 0; vx < kViewSize; ++vx)
      for (int vy = 0; vy < kViewSize; ++vy) {
        if (!mask[vx * kViewSize + vy]) continue;
        const Vec2 p = env.view_to_world(vx, vy);
        if (env.grid().in_bounds(p)) flags[static_cast<std::size_t>(p.x) * h + p.y] = 1;
      }
  }
  return render_cells(w, h, cells, env.agent_pos().x, env.agent_pos().y, env.agent_dir(), flags,
                      tiles);
}

Image render_full(const Env& env, int tile_size, bool highlight) {
  return render_full(env, shared_tiles(tile_size), highlight);
}

Image render_agent_view(const Env& env, TileRenderer& tiles) {
  std::array<std::uint8_t, kObsSize> obs;
  env.observe(obs.data());
  return render_observation(obs, tiles);
}

Image render_agent_view(const Env& env, int tile_size) {
  return render_agent_view(env, shared_tiles(tile_size));
}

}  // namespace vlmhrl::env
