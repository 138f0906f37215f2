#include "vlmhrl/env/observation.h"

#include <cstring>

#include "vlmhrl/env/env.h"

namespace vlmhrl::env {

namespace {
constexpr int N = kViewSize;

// Propagation of docs/design/environment.md §4.3, in place on m (index vx * 7 + vy).
inline void propagate(const bool* opaque, bool* m) {
  m[kAgentViewX * N + kAgentViewY] = true;
  for (int vy = N - 1; vy >= 0; --vy) {
    for (int vx = 0; vx < N - 1; ++vx) {
      if (!m[vx * N + vy] || opaque[vx * N + vy]) continue;
      m[(vx + 1) * N + vy] = true;
      if (vy > 0) {
        m[(vx + 1) * N + vy - 1] = true;
        m[vx * N + vy - 1] = true;
      }
    }
    for (int vx = N - 1; vx > 0; --vx) {
      if (!m[vx * N + vy] || opaque[vx * N + vy]) continue;
      m[(vx - 1) * N + vy] = true;
      if (vy > 0) {
        m[(vx - 1) * N + vy - 1] = true;
        m[vx * N + vy - 1] = true;
      }
    }
  }
}
}  // namespace

VisMask compute_visibility(const std::array<bool, kViewSize * kViewSize>& opaque) {
  VisMask m{};
  propagate(opaque.data(), m.data());
  return m;
}

void Env::observe(uint8_t* out, VisMask* mask) const {
  // View contents before the carried object is inserted: encodings and opacity.
  uint8_t code[N * N * 3];
  bool opaque[N * N];
  const Vec2 f = dir_vec(agent_dir_);
  const Vec2 r = right_vec(agent_dir_);
  const int w = grid_.width(), h = grid_.height();
  const ObjId* cells = grid_.cells().data();
  for (int vx = 0; vx < N; ++vx) {
    // World position of (vx, vy = 6); each step up the view adds f.
    Vec2 p = agent_pos_ + r * (vx - kAgentViewX);
    for (int vy = N - 1; vy >= 0; --vy) {
      const int i = vx * N + vy;
      uint8_t* c = code + i * 3;
      if (p.x < 0 || p.y < 0 || p.x >= w || p.y >= h) {
        c[0] = static_cast<uint8_t>(Type::Wall), c[1] = static_cast<uint8_t>(Color::Grey);
        c[2] = 0;
        opaque[i] = true;
      } else {
        const ObjId id = cells[p.y * w + p.x];
        if (id == kNoObj) {
          c[0] = static_cast<uint8_t>(Type::Empty), c[1] = 0, c[2] = 0;
          opaque[i] = false;
        } else {
          const Object& o = objects_[static_cast<size_t>(id)];
          encode_object(o, c);
          opaque[i] = o.opaque();
        }
      }
      p = p + f;
    }
  }
  bool m[N * N] = {};
  propagate(opaque, m);
  for (int i = 0; i < N * N; ++i) {
    if (m[i]) {
      out[i * 3] = code[i * 3], out[i * 3 + 1] = code[i * 3 + 1], out[i * 3 + 2] = code[i * 3 + 2];
    } else {
      out[i * 3] = 0, out[i * 3 + 1] = 0, out[i * 3 + 2] = 0;
    }
  }
  // The agent's own cell shows the carried object (or empty), always visible.
  uint8_t* a = out + (kAgentViewX * N + kAgentViewY) * 3;
  if (carrying_ != kNoObj) {
    encode_object(objects_[static_cast<size_t>(carrying_)], a);
  } else {
    a[0] = static_cast<uint8_t>(Type::Empty), a[1] = 0, a[2] = 0;
  }
  if (mask) std::memcpy(mask->data(), m, sizeof(m));
}

void Env::observe(uint8_t* out) const {
  observe(out, nullptr);
}

VisMask Env::visibility() const {
  uint8_t tmp[kObsSize];
  VisMask m{};
  observe(tmp, &m);
  return m;
}

void Env::encode_grid(uint8_t* out) const {
  const int w = grid_.width(), h = grid_.height();
  for (int x = 0; x < w; ++x)
    for (int y = 0; y < h; ++y) {
      uint8_t* c = out + (size_t(x) * h + y) * 3;
      ObjId id = grid_.get(x, y);
      if (id == kNoObj) {
        c[0] = static_cast<uint8_t>(Type::Empty), c[1] = 0, c[2] = 0;
      } else {
        encode_object(object(id), c);
      }
    }
}

}  // namespace vlmhrl::env
