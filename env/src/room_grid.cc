#include "vlmhrl/env/room_grid.h"

#include <algorithm>

namespace vlmhrl::env {

void RoomGrid::build() {
  env_.clear(layout_);
  const int rs = layout_.room_size;
  rooms_.assign(size_t(layout_.num_rows) * layout_.num_cols, Room{});
  for (int j = 0; j < layout_.num_rows; ++j)
    for (int i = 0; i < layout_.num_cols; ++i) {
      Room& r = room(i, j);
      r.top = {i * (rs - 1), j * (rs - 1)};
      r.size = {rs, rs};
      // Shared wall lines are drawn by both rooms; only one wall object per cell.
      for (int x = r.top.x; x < r.top.x + rs; ++x)
        for (int y : {r.top.y, r.top.y + rs - 1})
          if (env_.cell(x, y) == kNoObj) env_.put_new(Type::Wall, Color::Grey, {x, y});
      for (int y = r.top.y + 1; y < r.top.y + rs - 1; ++y)
        for (int x : {r.top.x, r.top.x + rs - 1})
          if (env_.cell(x, y) == kNoObj) env_.put_new(Type::Wall, Color::Grey, {x, y});
    }
  for (int j = 0; j < layout_.num_rows; ++j)
    for (int i = 0; i < layout_.num_cols; ++i) {
      Room& r = room(i, j);
      const int xl = r.top.x + 1, yl = r.top.y + 1;
      const int xm = r.top.x + r.size.x - 1, ym = r.top.y + r.size.y - 1;
      if (i < layout_.num_cols - 1) {
        r.has_neighbor[0] = true;
        r.neighbor[0] = {i + 1, j};
        r.door_pos[0] = Vec2{xm, rng().range(yl, ym)};
      }
      if (j < layout_.num_rows - 1) {
        r.has_neighbor[1] = true;
        r.neighbor[1] = {i, j + 1};
        r.door_pos[1] = Vec2{rng().range(xl, xm), ym};
      }
      if (i > 0) {
        r.has_neighbor[2] = true;
        r.neighbor[2] = {i - 1, j};
        r.door_pos[2] = room(i - 1, j).door_pos[0];
      }
      if (j > 0) {
        r.has_neighbor[3] = true;
        r.neighbor[3] = {i, j - 1};
        r.door_pos[3] = room(i, j - 1).door_pos[1];
      }
    }
  env_.set_agent(
      {(layout_.num_cols / 2) * (rs - 1) + rs / 2, (layout_.num_rows / 2) * (rs - 1) + rs / 2}, 0);
}

Vec2 RoomGrid::place_obj(ObjId id, Vec2 top, Vec2 size, const std::function<bool(Vec2)>& reject,
                         int max_tries) {
  top = {std::max(top.x, 0), std::max(top.y, 0)};
  const int xe = std::min(top.x + size.x, env_.width());
  const int ye = std::min(top.y + size.y, env_.height());
  for (int tries = 0;; ++tries) {
    if (tries > max_tries) throw GenReject("rejection sampling failed in place_obj");
    Vec2 p;
    p.x = rng().range(top.x, xe);
    p.y = rng().range(top.y, ye);
    if (env_.cell(p) != kNoObj) continue;
    if (p == env_.agent_pos()) continue;
    if (reject && reject(p)) continue;
    if (id != kNoObj) env_.place_at(id, p);
    return p;
  }
}

ObjId RoomGrid::add_door(int i, int j, std::optional<int> door_idx, std::optional<Color> color,
                         std::optional<bool> locked, bool is_open) {
  Room& r = room(i, j);
  int idx;
  if (door_idx) {
    idx = *door_idx;
  } else {
    bool any = false;
    for (int k = 0; k < 4; ++k) any = any || (r.has_neighbor[k] && r.doors[k] == kNoObj);
    if (!any) throw GenReject("add_door: no free wall side");
    for (;;) {
      idx = static_cast<int>(rng().below(4));
      if (r.has_neighbor[idx] && r.doors[idx] == kNoObj) break;
    }
  }
  const Color c = color ? *color : rand_color();
  const bool lk = locked ? *locked : rand_bool();
  if (!r.has_neighbor[idx] || r.doors[idx] != kNoObj)
    throw GenReject("add_door: side has no neighbour or already a door");
  r.locked = lk && !is_open;
  Object d;
  d.type = Type::Door;
  d.color = c;
  d.is_open = is_open;
  d.is_locked = lk;
  const ObjId id = env_.add_object(d);
  const Vec2 pos = *r.door_pos[idx];
  env_.mutable_grid().set(pos, id);
  env_.mutable_object(id).cur_pos = pos;  // doors get no init_pos
  r.doors[idx] = id;
  Vec2 n = r.neighbor[idx];
  room(n.x, n.y).doors[(idx + 2) % 4] = id;
  return id;
}

ObjId RoomGrid::add_object(int i, int j, std::optional<Type> kind, std::optional<Color> color) {
  static constexpr Type kKinds[3] = {Type::Key, Type::Ball, Type::Box};
  const Type t = kind ? *kind : kKinds[rng().below(3)];
  const Color c = color ? *color : rand_color();
  const ObjId id = env_.add_object(t, c);
  Room& r = room(i, j);
  const Vec2 a = env_.agent_pos();
  place_obj(
      id, r.top, r.size, [a](Vec2 p) { return std::abs(p.x - a.x) + std::abs(p.y - a.y) < 2; },
      1000);
  r.objs.push_back(id);
  return id;
}

std::vector<ObjId> RoomGrid::add_distractors(std::optional<int> i, std::optional<int> j, int n,
                                             bool all_unique,
                                             const std::vector<std::pair<Type, Color>>& exclude) {
  static constexpr Type kKinds[3] = {Type::Key, Type::Ball, Type::Box};
  std::vector<std::pair<Type, Color>> seen;
  for (const Room& r : rooms_)
    for (ObjId id : r.objs) seen.emplace_back(env_.object(id).type, env_.object(id).color);
  std::vector<ObjId> out;
  while (static_cast<int>(out.size()) < n) {
    const Color c = rand_color();
    const Type t = kKinds[rng().below(3)];
    const std::pair<Type, Color> key{t, c};
    if (all_unique && std::find(seen.begin(), seen.end(), key) != seen.end()) continue;
    if (std::find(exclude.begin(), exclude.end(), key) != exclude.end()) continue;
    const int ri = i ? *i : rng().range(0, layout_.num_cols);
    const int rj = j ? *j : rng().range(0, layout_.num_rows);
    out.push_back(add_object(ri, rj, t, c));
    seen.push_back(key);
  }
  return out;
}

Vec2 RoomGrid::place_agent(std::optional<int> i, std::optional<int> j, bool rand_dir) {
  const int ri = i ? *i : rng().range(0, layout_.num_cols);
  const int rj = j ? *j : rng().range(0, layout_.num_rows);
  Room& r = room(ri, rj);
  for (int tries = 0;; ++tries) {
    if (tries > 10000) throw GenReject("place_agent: no start cell facing an empty cell or wall");
    // The agent's previous position is not excluded while it is being placed.
    env_.set_agent({-1, -1}, env_.agent_dir());
    const Vec2 p = place_obj(kNoObj, r.top, r.size, nullptr, 1000);
    const Dir d = rand_dir ? static_cast<Dir>(rng().below(4)) : env_.agent_dir();
    env_.set_agent(p, d);
    const ObjId fc = env_.cell(env_.front_pos());
    if (fc == kNoObj || env_.object(fc).type == Type::Wall) return p;
  }
}

void RoomGrid::remove_wall(int i, int j, int wall_idx) {
  Room& r = room(i, j);
  if (wall_idx < 0 || wall_idx > 3 || !r.has_neighbor[wall_idx] || r.doors[wall_idx] != kNoObj)
    throw std::invalid_argument("remove_wall: invalid wall");
  const Vec2 t = r.top;
  const int w = r.size.x, h = r.size.y;
  Grid& g = env_.mutable_grid();
  if (wall_idx == 0)
    for (int k = 1; k < h - 1; ++k) g.set(t.x + w - 1, t.y + k, kNoObj);
  if (wall_idx == 1)
    for (int k = 1; k < w - 1; ++k) g.set(t.x + k, t.y + h - 1, kNoObj);
  if (wall_idx == 2)
    for (int k = 1; k < h - 1; ++k) g.set(t.x, t.y + k, kNoObj);
  if (wall_idx == 3)
    for (int k = 1; k < w - 1; ++k) g.set(t.x + k, t.y, kNoObj);
  r.open_wall[wall_idx] = true;
  Vec2 n = r.neighbor[wall_idx];
  room(n.x, n.y).open_wall[(wall_idx + 2) % 4] = true;
}

bool RoomGrid::objs_reachable() const {
  const Grid& g = env_.grid();
  std::vector<uint8_t> reach(size_t(g.width()) * g.height(), 0);
  std::vector<Vec2> stack{env_.agent_pos()};
  while (!stack.empty()) {
    Vec2 p = stack.back();
    stack.pop_back();
    if (!g.in_bounds(p)) continue;
    uint8_t& m = reach[size_t(p.y) * g.width() + p.x];
    if (m) continue;
    m = 1;
    const ObjId c = g.get(p);
    if (c != kNoObj && env_.object(c).type != Type::Door) continue;
    for (Vec2 d : kDirVec) stack.push_back(p + d);
  }
  for (int x = 0; x < g.width(); ++x)
    for (int y = 0; y < g.height(); ++y) {
      const ObjId c = g.get(x, y);
      if (c == kNoObj || env_.object(c).type == Type::Wall) continue;
      if (!reach[size_t(y) * g.width() + x]) return false;
    }
  return true;
}

}  // namespace vlmhrl::env
