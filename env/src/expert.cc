// The expert's decision rules: pick the pending leaf of the instruction, then choose the
// next action for that leaf from the true state. Every call starts from scratch; the only
// memory is the verifier state the instruction itself carries, plus (kSeenCells) the cells
// the agent has seen this episode.
#include "vlmhrl/env/expert.h"

#include <cstdint>
#include <span>

#include "expert_path.h"

namespace vlmhrl::env {

using expert_detail::CellSet;
using expert_detail::PathPlanner;
using expert_detail::PathStep;

struct Expert::Impl {
  const Env* env = nullptr;
  bool solvable = true;
  PathPlanner planner;
  CellSet targets;
  CellSet fallback;
  std::vector<std::uint8_t> goal_states;
  // Drop-spot search: what must stay reachable, candidate sets, flood-fill buffers.
  CellSet keep, drop_best, drop_ok, drop_loose, drop_any;
  std::vector<std::uint8_t> reach;
  std::vector<Vec2> queue;

  // ---- what the expert knows (ExpertKnowledge::kSeenCells) ----------------------------
  bool seen_only = false;
  CellSet seen;
  const Env* seen_env = nullptr;
  std::uint64_t seen_serial = 0;
  bool hidden = false;  // a target exists but sits in a cell not seen yet

  // Adds the cells of the agent's current view to `seen`, starting afresh on a new episode.
  void look() {
    if (env != seen_env || env->episode_serial() != seen_serial) {
      clear(seen);
      seen_env = env;
      seen_serial = env->episode_serial();
    }
    const VisMask m = env->visibility();
    for (int vx = 0; vx < kViewSize; ++vx)
      for (int vy = 0; vy < kViewSize; ++vy)
        if (m[static_cast<std::size_t>(vx * kViewSize + vy)]) seen.add(env->view_to_world(vx, vy));
  }
  bool known(Vec2 p) const { return !seen_only || seen.has(p); }
  // Adds p to s when the expert may know it, else notes that a target is out of sight.
  void add_known(CellSet& s, Vec2 p) {
    if (known(p))
      s.add(p);
    else
      hidden = true;
  }
  // No known target, but one is out of sight: face the cheapest unseen cell (the cell in
  // front is always in view, so every call uncovers at least one).
  Action explore() {
    clear(fallback);
    const Grid& g = env->grid();
    for (int y = 0; y < g.height(); ++y)
      for (int x = 0; x < g.width(); ++x)
        if (!seen.has({x, y})) fallback.add({x, y});
    if (fallback.empty()) return give_up();
    const PathStep s = approach(fallback);
    if (s.kind == PathStep::kMove) return take(s);
    return give_up();
  }
  // The end of a target search: explore when the only targets are out of sight.
  Action none_known() { return hidden ? explore() : give_up(); }

  Action give_up() {
    solvable = false;
    return Action::Done;
  }

  Vec2 front() const { return env->front_pos(); }
  ObjId front_obj() const { return env->cell(front()); }
  ObjId carrying() const { return env->carrying(); }
  void clear(CellSet& s) const { s.reset(env->width(), env->height()); }

  // The on-grid position of object id, or of the on-grid box holding it (one level per
  // call; the box's own box is found on a later call once opened). *in_box says which.
  bool locate(ObjId id, Vec2* pos, bool* in_box) const {
    const Object& o = env->object(id);
    if (o.cur_pos && o.cur_pos->x >= 0) {
      *pos = *o.cur_pos;
      *in_box = false;
      return true;
    }
    const Grid& g = env->grid();
    for (int y = 0; y < g.height(); ++y)
      for (int x = 0; x < g.width(); ++x) {
        const ObjId b = g.get(x, y);
        if (b != kNoObj && env->object(b).type == Type::Box && env->object(b).contains == id) {
          *pos = {x, y};
          *in_box = true;
          return true;
        }
      }
    return false;
  }
  // The box the agent carries holds id (directly).
  bool carried_box_holds(ObjId id) const {
    const ObjId c = carrying();
    return c != kNoObj && env->object(c).type == Type::Box && env->object(c).contains == id;
  }

  // Moves toward facing a cell of `targets`: the first action of a cheapest path (clearing a
  // blocker when no clear path exists). kAtGoal when already facing one.
  PathStep approach(const CellSet& goal) {
    PathStep s = planner.to_facing(*env, goal, false);
    if (s.kind != PathStep::kNone) return s;
    return planner.to_facing(*env, goal, true);
  }
  // Follows a step, first freeing the hands when its path must clear a blocker.
  Action take(const PathStep& s) {
    if (s.uses_blocker && carrying() != kNoObj) return drop_somewhere(true);
    return s.action;
  }

  // Whether, with cell c blocked, the agent could still walk (opening doors) to a cell next
  // to one of `keep` (always true when keep is empty).
  // With `through_objects`, keys/balls/boxes count as passable (they can be cleared later).
  bool keeps_reachable(Vec2 c, bool through_objects) {
    if (keep.empty()) return true;
    const Vec2 a = env->agent_pos();
    if (!(c == a)) return reachable_from(a, c, through_objects);
    // Dropping on the agent's own cell means standing on a neighbour first.
    for (Dir d = 0; d < 4; ++d) {
      const Vec2 n = a + dir_vec(d);
      if (expert_detail::cell_walkable(*env, n) && reachable_from(n, c, through_objects))
        return true;
    }
    return false;
  }
  bool reachable_from(Vec2 a, Vec2 c, bool through_objects) {
    const int w = env->width(), h = env->height();
    reach.assign(static_cast<std::size_t>(w) * h, 0);
    queue.clear();
    auto passable = [&](Vec2 p) {
      if (p == c || !env->grid().in_bounds(p)) return false;
      if (expert_detail::cell_walkable(*env, p)) return true;
      if (through_objects && expert_detail::cell_pickable(*env, p)) return true;
      const ObjId id = env->cell(p);
      if (env->object(id).type != Type::Door) return false;
      return !env->object(id).is_locked || holds_key_for(env->object(id));
    };
    reach[static_cast<std::size_t>(a.y) * w + a.x] = 1;
    queue.push_back(a);
    for (std::size_t i = 0; i < queue.size(); ++i) {
      const Vec2 p = queue[i];
      for (Dir d = 0; d < 4; ++d) {
        const Vec2 q = p + dir_vec(d);
        if (keep.has(q)) return true;
        if (!passable(q) || reach[static_cast<std::size_t>(q.y) * w + q.x]) continue;
        reach[static_cast<std::size_t>(q.y) * w + q.x] = 1;
        queue.push_back(q);
      }
    }
    return false;
  }

  // Drops the carried object on the nearest free cell, preferring (when `safe`) cells that
  // keep `keep` reachable and the surroundings connected, then cells that keep `keep`
  // reachable, then cells that keep it reachable once other objects are cleared, then any.
  Action drop_somewhere(bool safe) {
    clear(drop_best);
    clear(drop_ok);
    clear(drop_loose);
    clear(drop_any);
    const Grid& g = env->grid();
    for (int y = 0; y < g.height(); ++y)
      for (int x = 0; x < g.width(); ++x) {
        const Vec2 p{x, y};
        if (!expert_detail::cell_free(*env, p) || !known(p)) continue;
        drop_any.add(p);
        if (!safe) continue;
        if (keeps_reachable(p, false)) {
          drop_ok.add(p);
          if (expert_detail::safe_drop_cell(*env, p)) drop_best.add(p);
        } else if (keeps_reachable(p, true)) {
          drop_loose.add(p);
        }
      }
    for (const CellSet* set : {&drop_best, &drop_ok, &drop_loose, &drop_any}) {
      if (set->empty()) continue;
      const PathStep s = planner.to_facing(*env, *set, false);
      if (s.kind == PathStep::kAtGoal) return Action::Drop;
      if (s.kind == PathStep::kMove) return s.action;
    }
    return give_up();
  }
  // Sets what later drops must keep reachable.
  void keep_reachable(const CellSet& goal) { keep.merge(goal); }

  // Gets hold of one object among `ids` (picking it up, opening the box that hides it, or
  // freeing the hands first). Returns Done via give_up() when none can be reached.
  Action fetch(std::span<const ObjId> ids) {
    const ObjId c = carrying();
    clear(targets);
    for (ObjId id : ids) {
      Vec2 p;
      bool in_box;
      if (carried_box_holds(id)) {  // put the box down, then open it
        return cell_free_front() ? Action::Drop : drop_somewhere(false);
      }
      if (locate(id, &p, &in_box)) add_known(targets, p);
    }
    if (targets.empty()) return none_known();
    keep_reachable(targets);
    // Free the hands first: deciding it only once in front of the object would make the
    // walk to a drop spot and the walk back undo each other.
    if (c != kNoObj) return drop_somewhere(true);
    if (targets.empty()) return give_up();
    const PathStep s = approach(targets);
    if (s.kind == PathStep::kNone) return give_up();
    if (s.kind == PathStep::kMove) return take(s);
    // Facing a target cell: a box hiding the object opens in place (the hands may be full);
    // the object itself needs empty hands.
    const ObjId f = front_obj();
    bool wanted = false;
    for (ObjId id : ids) wanted = wanted || id == f;
    return wanted ? Action::Pickup : Action::Toggle;
  }
  bool cell_free_front() const { return expert_detail::cell_free(*env, front()); }

  // ---- leaves -----------------------------------------------------------------------

  Action go_to(const InstrNode& n) {
    clear(targets);
    for (Vec2 p : n.desc.obj_poss) add_known(targets, p);
    if (targets.empty() && hidden) return explore();
    if (targets.empty()) {
      // Nothing on the grid the verifier tracks: open the box hiding a match (the mission's
      // positions are refreshed when the grid changes; a subgoal's are not, so a subgoal
      // whose target was hidden at selection cannot succeed and ends here).
      for (ObjId id : n.desc.obj_set) {
        Vec2 p;
        bool in_box;
        if (carried_box_holds(id)) return cell_free_front() ? Action::Drop : drop_somewhere(false);
        if (locate(id, &p, &in_box) && in_box) {
          if (!known(p)) return explore();
          clear(fallback);
          fallback.add(p);
          const PathStep s = approach(fallback);
          if (s.kind == PathStep::kAtGoal) return Action::Toggle;
          if (s.kind == PathStep::kMove) return take(s);
        }
      }
      return give_up();
    }
    keep_reachable(targets);
    const PathStep s = approach(targets);
    if (s.kind == PathStep::kMove) return take(s);
    if (s.kind == PathStep::kNone) return give_up();
    // Already facing: the verifier checks after left/right/forward. A blocked forward
    // changes nothing and counts; in front of a walkable target (open door) turn away so
    // that turning back succeeds.
    return expert_detail::cell_walkable(*env, front()) ? Action::Left : Action::Forward;
  }

  Action pickup(const InstrNode& n) {
    const ObjId c = carrying();
    if (c != kNoObj) {
      bool is_target = false;
      for (ObjId id : n.desc.obj_set) is_target = is_target || id == c;
      // Holding a target already: put it down in front and pick it up again.
      if (is_target) return cell_free_front() ? Action::Drop : drop_somewhere(false);
    }
    return fetch(n.desc.obj_set);
  }

  Action open_door(const InstrNode& n) {
    clear(targets);
    ObjId locked = kNoObj;
    for (ObjId id : n.desc.obj_set) {
      const Object& o = env->object(id);
      if (o.type != Type::Door || !o.cur_pos || o.cur_pos->x < 0) continue;
      if (!known(*o.cur_pos)) {
        hidden = true;
        continue;
      }
      targets.add(*o.cur_pos);
      if (o.is_locked && !o.is_open) locked = id;
    }
    if (targets.empty()) return none_known();
    keep_reachable(targets);
    const PathStep s = planner.to_facing(*env, targets, false);
    if (s.kind == PathStep::kAtGoal) {
      const Object& door = env->object(front_obj());
      if (door.is_locked && !door.is_open && !holds_key_for(door)) return fetch_key(door);
      return Action::Toggle;  // opens it (or closes an open one, to open it next)
    }
    if (locked != kNoObj && !holds_key_for(env->object(locked)))
      return fetch_key(env->object(locked));
    if (s.kind == PathStep::kMove) return s.action;
    const PathStep b = planner.to_facing(*env, targets, true);
    if (b.kind == PathStep::kNone) return give_up();
    return b.kind == PathStep::kAtGoal ? Action::Toggle : take(b);
  }
  bool holds_key_for(const Object& door) const {
    const ObjId c = carrying();
    return c != kNoObj && env->object(c).type == Type::Key && env->object(c).color == door.color;
  }
  Action fetch_key(const Object& door) {
    std::vector<ObjId> keys;
    for (ObjId id = 0; id < env->num_objects(); ++id) {
      const Object& o = env->object(id);
      if (o.type == Type::Key && o.color == door.color) keys.push_back(id);
    }
    return fetch(keys);
  }

  Action open_box(const InstrNode& n) {
    const ObjId c = carrying();
    for (ObjId id : n.desc.obj_set)
      if (id == c) return cell_free_front() ? Action::Drop : drop_somewhere(false);
    clear(targets);
    for (ObjId id : n.desc.obj_set) {
      Vec2 p;
      bool in_box;
      if (carried_box_holds(id)) return cell_free_front() ? Action::Drop : drop_somewhere(false);
      if (locate(id, &p, &in_box)) add_known(targets, p);
    }
    if (targets.empty()) return none_known();
    keep_reachable(targets);
    const PathStep s = approach(targets);
    if (s.kind == PathStep::kNone) return give_up();
    if (s.kind == PathStep::kMove) return take(s);
    return Action::Toggle;  // the target box, or the box hiding it
  }

  Action pass(const InstrNode& n) {
    if (n.inside) {
      const PathStep s = planner.pass_exit(*env, env->agent_pos(), env->agent_dir(), n.rot);
      if (s.kind == PathStep::kMove) return s.action;
      // No clear way out: take an object out of the way, else walk back to start over.
      const int r = ((n.rot % 4) + 4) % 4;
      if (r == 0 && carrying() == kNoObj && expert_detail::cell_pickable(*env, front()))
        return Action::Pickup;
      if (r == 2) return Action::Forward;
      return r == 1 ? Action::Right : Action::Left;
    }
    if (n.approached != kNoObj) return Action::Forward;  // onto the door: now "inside"
    // Face a door of the description (an action that leaves an open one in front arms the
    // verifier), preferring a side from which the way out on the far side is clear.
    clear(fallback);
    ObjId locked = kNoObj;
    const int w = env->width();
    goal_states.assign(static_cast<std::size_t>(w) * env->height() * 4, 0);
    bool any_good = false;
    for (ObjId id : n.desc.obj_set) {
      const Object& o = env->object(id);
      if (o.type != Type::Door || !o.cur_pos || o.cur_pos->x < 0) continue;
      const Vec2 d = *o.cur_pos;
      if (!known(d)) {
        hidden = true;
        continue;
      }
      fallback.add(d);
      if (o.is_locked && !o.is_open) locked = id;
      for (Dir k = 0; k < 4; ++k) {
        // A side is good when, once on the door cell facing away from it, the verifier's
        // exit (rot 0, empty cell ahead) is within reach.
        const Vec2 a = d - dir_vec(k);
        if (!expert_detail::cell_walkable(*env, a) ||
            planner.pass_exit(*env, d, k, 0).kind == PathStep::kNone)
          continue;
        goal_states[static_cast<std::size_t>((a.y * w + a.x) * 4 + k)] = 1;
        any_good = true;
      }
    }
    if (fallback.empty()) return none_known();
    keep_reachable(fallback);
    if (locked != kNoObj && !holds_key_for(env->object(locked)))
      return fetch_key(env->object(locked));
    PathStep s;
    if (any_good) {
      s = planner.to_states(*env, goal_states, false);
      if (s.kind == PathStep::kNone) s = planner.to_states(*env, goal_states, true);
    }
    if (s.kind == PathStep::kNone) s = approach(fallback);
    if (s.kind == PathStep::kNone) return give_up();
    if (s.kind == PathStep::kMove) return take(s);
    // Facing the door: a closed one opens (and arms); an open one that did not arm (the
    // verifier was reset elsewhere) arms when we turn away and back.
    return env->object(front_obj()).is_open ? Action::Left : Action::Toggle;
  }

  // Drops the designated object `obj` (carried or not) on a free cell `ok(p)` accepts.
  template <class Accept>
  Action deliver(ObjId obj, ObjId pre, Accept ok) {
    const ObjId c = carrying();
    clear(targets);
    const Grid& g = env->grid();
    for (int y = 0; y < g.height(); ++y)
      for (int x = 0; x < g.width(); ++x) {
        const Vec2 p{x, y};
        if (expert_detail::cell_free(*env, p) && ok(p)) add_known(targets, p);
      }
    if (targets.empty()) return none_known();
    keep_reachable(targets);
    if (c != obj) {
      if (c != kNoObj) return drop_somewhere(true);
      // Empty hands: if the way to the drop cells is blocked, clear it before fetching the
      // object, so that the object is not put down again to free the hands.
      Vec2 p;
      bool in_box;
      const bool located = locate(obj, &p, &in_box);
      if (planner.to_facing(*env, targets, false).kind == PathStep::kNone) {
        // The object itself is not the blocker to clear.
        clear(fallback);
        if (located) fallback.add(p);
        const PathStep b = planner.to_facing(*env, targets, true, &fallback);
        if (b.kind == PathStep::kMove) return b.action;
      }
      if (located) keep.add(p);
      const ObjId one[1] = {obj};
      return fetch(one);
    }
    const PathStep s = approach(targets);
    if (s.kind == PathStep::kNone) return give_up();
    if (s.kind == PathStep::kMove) return take(s);
    // The verifier compares with the object it saw carried on the previous step.
    if (pre != obj) return Action::Left;
    return Action::Drop;
  }
  static bool next_to(Vec2 p, const std::vector<Vec2>& poss) {
    for (Vec2 q : poss)
      if (manhattan_adjacent(p, q)) return true;
    return false;
  }
  // The fixed objects' cells the expert may know (all of them with full knowledge).
  const std::vector<Vec2>& known_fixed(const std::vector<Vec2>& poss) {
    fixed_known.clear();
    for (Vec2 q : poss) {
      if (known(q))
        fixed_known.push_back(q);
      else
        hidden = true;
    }
    return fixed_known;
  }
  std::vector<Vec2> fixed_known;

  Action put_next(const InstrNode& n) {
    if (n.fixed.obj_poss.empty()) return give_up();
    ObjId obj = kNoObj;
    const ObjId c = carrying();
    for (ObjId id : n.desc.obj_set)
      if (id == c) obj = id;
    if (obj == kNoObj) {
      // Not holding one yet: deliver the first one that is still somewhere in the world.
      for (ObjId id : n.desc.obj_set) {
        Vec2 p;
        bool in_box;
        if (obj == kNoObj && (locate(id, &p, &in_box) || carried_box_holds(id))) obj = id;
      }
      if (obj == kNoObj) return give_up();
    }
    const std::vector<Vec2>& fixed = known_fixed(n.fixed.obj_poss);
    if (fixed.empty()) return none_known();
    return deliver(obj, n.pre, [&](Vec2 p) { return next_to(p, fixed); });
  }

  Action drop_leaf(const InstrNode& n) {
    const ObjId obj = n.carried_obj;
    if (obj == kNoObj) return give_up();
    const Object& o = env->object(obj);
    if (!o.cur_pos && carrying() != obj) return give_up();  // it was put inside nothing
    switch (n.kind) {
      case InstrKind::DropNext: {
        if (n.fixed.obj_poss.empty()) return give_up();
        const std::vector<Vec2>& fixed = known_fixed(n.fixed.obj_poss);
        if (fixed.empty()) return none_known();
        return deliver(obj, n.pre, [&](Vec2 p) { return next_to(p, fixed); });
      }
      case InstrKind::DropNotNext:
        return deliver(obj, n.pre, [&](Vec2 p) { return !next_to(p, n.fixed.obj_poss); });
      default:  // DropNothing: no non-wall object on the four sides
        return deliver(obj, n.pre, [&](Vec2 p) {
          for (Dir d = 0; d < 4; ++d) {
            const ObjId id = env->cell(p + dir_vec(d));
            if (id != kNoObj && env->object(id).type != Type::Wall) return false;
          }
          return true;
        });
    }
  }

  Action leaf(const InstrNode& n) {
    switch (n.kind) {
      case InstrKind::GoTo:
        return go_to(n);
      case InstrKind::Pickup:
        return pickup(n);
      case InstrKind::Open:
        return open_door(n);
      case InstrKind::OpenBox:
        return open_box(n);
      case InstrKind::Pass:
        return pass(n);
      case InstrKind::PutNext:
        return put_next(n);
      case InstrKind::DropNext:
      case InstrKind::DropNotNext:
      case InstrKind::DropNothing:
        return drop_leaf(n);
      default:
        return give_up();
    }
  }

  // The leaf still to be achieved: Before a then b, After b then a, And the first child
  // that has not succeeded.
  static int pending_leaf(const Instr& instr, int i) {
    const InstrNode& n = instr.node(i);
    switch (n.kind) {
      case InstrKind::Before:
        return pending_leaf(instr, n.a_st == Status::Success ? n.b : n.a);
      case InstrKind::After:
        return pending_leaf(instr, n.b_st == Status::Success ? n.a : n.b);
      case InstrKind::And:
        return pending_leaf(instr, n.a_st == Status::Success ? n.b : n.a);
      default:
        return i;
    }
  }
};

Expert::Expert() : impl_(new Impl) {}
Expert::Expert(ExpertKnowledge knowledge) : impl_(new Impl) {
  impl_->seen_only = knowledge == ExpertKnowledge::kSeenCells;
}
Expert::~Expert() = default;
Expert::Expert(Expert&&) noexcept = default;
Expert& Expert::operator=(Expert&&) noexcept = default;

Action Expert::act(const Env& env, const Instr& instr) {
  impl_->env = &env;
  impl_->solvable = true;
  impl_->hidden = false;
  impl_->keep.reset(env.width(), env.height());
  if (impl_->seen_only) impl_->look();
  Action a = Action::Done;
  if (instr.empty())
    impl_->solvable = false;
  else
    a = impl_->leaf(instr.node(Impl::pending_leaf(instr, instr.root_index())));
  solvable_ = impl_->solvable;
  return a;
}

ExpertRun run_expert_episode(Env& env, Expert& expert) {
  ExpertRun run;
  for (;;) {
    const Action a = expert.act(env);
    const StepResult r = env.step(a);
    run.actions.push_back(a);
    ++run.steps;
    run.episode_return += r.reward;
    if (r.terminated && r.has_status && r.status == Status::Success) run.success = true;
    if (r.done()) break;
  }
  return run;
}

ExpertRun run_expert_subgoal(Env& env, Instr& subgoal, Expert& expert, int budget) {
  ExpertRun run;
  for (int t = 0; t < budget; ++t) {
    const Action a = expert.act(env, subgoal);
    const StepResult r = env.step(a);
    run.actions.push_back(a);
    ++run.steps;
    run.episode_return += r.reward;
    if (subgoal.verify(env, a) == Status::Success) {
      run.success = true;
      break;
    }
    if (r.done()) break;
  }
  return run;
}

}  // namespace vlmhrl::env
