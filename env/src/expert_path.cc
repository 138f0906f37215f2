#include "expert_path.h"

#include <algorithm>
#include <limits>

namespace vlmhrl::env::expert_detail {
namespace {

constexpr int kInf = std::numeric_limits<int>::max();
// Extra cost of taking a key/ball/box out of the way (pickup, and a drop later on).
constexpr int kBlockerCost = 20;
static_assert(2 + kBlockerCost < 32, "edge costs must stay below the bucket count");

enum class Enter : std::uint8_t { kNo, kWalk, kDoor, kBlocker };

// How the agent can enter cell p (facing it from a neighbour).
Enter enter_kind(const Env& env, Vec2 p, bool with_blockers) {
  if (!env.grid().in_bounds(p)) return Enter::kNo;
  const ObjId id = env.cell(p);
  if (id == kNoObj) return Enter::kWalk;
  const Object& o = env.object(id);
  switch (o.type) {
    case Type::Floor:
    case Type::Goal:
      return Enter::kWalk;
    case Type::Door: {
      if (o.is_open) return Enter::kWalk;
      if (!o.is_locked) return Enter::kDoor;
      const ObjId c = env.carrying();
      if (c != kNoObj && env.object(c).type == Type::Key && env.object(c).color == o.color)
        return Enter::kDoor;
      return Enter::kNo;
    }
    case Type::Key:
    case Type::Ball:
    case Type::Box:
      return with_blockers ? Enter::kBlocker : Enter::kNo;
    default:  // walls, lava (never walked into)
      return Enter::kNo;
  }
}

}  // namespace

bool cell_free(const Env& env, Vec2 p) {
  return env.grid().in_bounds(p) && env.cell(p) == kNoObj;
}

bool cell_walkable(const Env& env, Vec2 p) {
  if (!env.grid().in_bounds(p)) return false;
  const ObjId id = env.cell(p);
  if (id == kNoObj) return true;
  const Object& o = env.object(id);
  return o.can_overlap() && o.type != Type::Lava;
}

bool cell_pickable(const Env& env, Vec2 p) {
  const ObjId id = env.cell(p);
  return id != kNoObj && env.object(id).can_pickup();
}

bool safe_drop_cell(const Env& env, Vec2 p) {
  if (!cell_free(env, p)) return false;
  for (Dir d = 0; d < 4; ++d) {
    const ObjId id = env.cell(p + dir_vec(d));
    if (id != kNoObj && env.object(id).type == Type::Door) return false;
  }
  // The 8 neighbours in ring order; count changes between walkable and not.
  static constexpr Vec2 kRing[8] = {{-1, -1}, {0, -1}, {1, -1}, {1, 0},
                                    {1, 1},   {0, 1},  {-1, 1}, {-1, 0}};
  int changes = 0;
  for (int i = 0; i < 8; ++i)
    changes += cell_walkable(env, p + kRing[i]) != cell_walkable(env, p + kRing[(i + 1) % 8]);
  if (changes > 2) return false;
  // Objects next to p must keep a free side.
  for (Dir d = 0; d < 4; ++d) {
    const Vec2 q = p + dir_vec(d);
    if (!cell_pickable(env, q)) continue;
    bool open_side = false;
    for (Dir e = 0; e < 4 && !open_side; ++e) {
      const Vec2 r = q + dir_vec(e);
      open_side = !(r == p) && cell_walkable(env, r);
    }
    if (!open_side) return false;
  }
  return true;
}

void PathPlanner::prepare(std::size_t states) {
  if (dist_.size() < states) {
    dist_.resize(states);
    first_.resize(states);
    uses_.resize(states);
  }
  std::fill_n(dist_.begin(), states, kInf);
  heap_.clear();
}

PathStep PathPlanner::to_facing(const Env& env, const CellSet& targets, bool with_blockers,
                                const CellSet* avoid) {
  if (targets.empty()) return {};
  return search(
      env, [&](Vec2 p, Dir d) { return targets.has(p + dir_vec(d)); }, with_blockers, avoid);
}

PathStep PathPlanner::to_states(const Env& env, const std::vector<std::uint8_t>& goal,
                                bool with_blockers) {
  const int w = env.width();
  return search(
      env,
      [&](Vec2 p, Dir d) { return goal[static_cast<std::size_t>((p.y * w + p.x) * 4 + d)] != 0; },
      with_blockers, nullptr);
}

template <class Goal>
PathStep PathPlanner::search(const Env& env, Goal is_goal, bool with_blockers,
                             const CellSet* avoid) {
  PathStep out;
  const int w = env.width();
  const Vec2 start = env.agent_pos();
  const Dir start_dir = env.agent_dir();
  if (is_goal(start, start_dir)) {
    out.kind = PathStep::kAtGoal;
    return out;
  }
  const std::size_t n = static_cast<std::size_t>(w) * env.height() * 4;
  prepare(n);
  auto index = [w](Vec2 p, Dir d) { return (p.y * w + p.x) * 4 + d; };
  const int s0 = index(start, start_dir);
  dist_[s0] = 0;
  heap_.push(0, s0);
  while (!heap_.empty()) {
    const std::uint64_t top = heap_.pop();
    const int cost = static_cast<int>(top >> 32);
    const int s = static_cast<int>(top & 0xffffffffu);
    if (cost != dist_[s]) continue;
    const Dir d = s & 3;
    const int cell = s >> 2;
    const Vec2 p{cell % w, cell / w};
    if (s != s0 && is_goal(p, d)) {
      out.kind = PathStep::kMove;
      out.action = static_cast<Action>(first_[s]);
      out.cost = cost;
      out.uses_blocker = uses_[s] != 0;
      return out;
    }
    auto relax = [&](int t, int c, Action a, bool blocker) {
      if (c >= dist_[t]) return;
      dist_[t] = c;
      first_[t] = s == s0 ? static_cast<std::uint8_t>(a) : first_[s];
      uses_[t] = (s == s0 ? 0 : uses_[s]) | (blocker ? 1 : 0);
      heap_.push(c, t);
    };
    relax(index(p, (d + 3) & 3), cost + 1, Action::Left, false);
    relax(index(p, (d + 1) & 3), cost + 1, Action::Right, false);
    const Vec2 f = p + dir_vec(d);
    switch (avoid && avoid->has(f) ? Enter::kNo : enter_kind(env, f, with_blockers)) {
      case Enter::kNo:
        break;
      case Enter::kWalk:
        relax(index(f, d), cost + 1, Action::Forward, false);
        break;
      case Enter::kDoor:
        relax(index(f, d), cost + 2, Action::Toggle, false);
        break;
      case Enter::kBlocker:
        relax(index(f, d), cost + 1 + kBlockerCost, Action::Pickup, true);
        break;
    }
  }
  return out;
}

PathStep PathPlanner::pass_exit(const Env& env, Vec2 pos, Dir dir, int rot) {
  PathStep out;
  const int w = env.width();
  const std::size_t cells = static_cast<std::size_t>(w) * env.height();
  // States (cell, dir, rot, hands used): 32 per cell; one extra slot stands for "passed".
  const int goal = static_cast<int>(cells * 32);
  prepare(cells * 32 + 1);
  auto index = [w](Vec2 p, Dir d, int r, int h) {
    return (((p.y * w + p.x) * 4 + d) * 4 + r) * 2 + h;
  };
  const int s0 = index(pos, dir, ((rot % 4) + 4) % 4, env.carrying() == kNoObj ? 0 : 1);
  dist_[s0] = 0;
  heap_.push(0, s0);
  while (!heap_.empty()) {
    const std::uint64_t top = heap_.pop();
    const int cost = static_cast<int>(top >> 32);
    const int s = static_cast<int>(top & 0xffffffffu);
    if (cost != dist_[s]) continue;
    if (s == goal) {
      out.kind = PathStep::kMove;
      out.action = static_cast<Action>(first_[s]);
      out.cost = cost;
      return out;
    }
    const int h = s & 1;
    const int r = (s >> 1) & 3;
    const Dir d = (s >> 3) & 3;
    const int cell = s >> 5;
    const Vec2 p{cell % w, cell / w};
    auto relax = [&](int t, int c, Action a) {
      if (c >= dist_[t]) return;
      dist_[t] = c;
      first_[t] = s == s0 ? static_cast<std::uint8_t>(a) : first_[s];
      heap_.push(c, t);
    };
    relax(index(p, (d + 3) & 3, (r + 3) & 3, h), cost + 1, Action::Left);
    relax(index(p, (d + 1) & 3, (r + 1) & 3, h), cost + 1, Action::Right);
    if (r == 2) continue;  // a forward now would reset the verifier
    const Vec2 f = p + dir_vec(d);
    Enter e = enter_kind(env, f, h == 0);
    if (e == Enter::kNo) continue;
    int c = cost + 1;
    Action a = Action::Forward;
    int nh = h;
    if (e == Enter::kDoor) {
      c = cost + 2, a = Action::Toggle;
    } else if (e == Enter::kBlocker) {
      c = cost + 2 + kBlockerCost, a = Action::Pickup, nh = 1;
    }
    if (r == 0 && cell_free(env, f + dir_vec(d)))
      relax(goal, c, a);
    else
      relax(index(f, d, r, nh), c, a);
  }
  return out;
}

}  // namespace vlmhrl::env::expert_detail
