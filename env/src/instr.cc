#include "vlmhrl/env/instr.h"

#include <algorithm>
#include <array>
#include <stdexcept>

#include "vlmhrl/env/env.h"

namespace vlmhrl::env {

namespace {
constexpr std::array<std::string_view, 3> kStatusNames = {"continue", "success", "failure"};
constexpr std::array<std::string_view, 5> kLocNames = {"", "left", "right", "front", "behind"};
constexpr std::array<std::string_view, 12> kKindNames = {
    "goto",      "pickup",        "open",         "open_box", "pass",  "put_next",
    "drop_next", "drop_not_next", "drop_nothing", "before",   "after", "and"};

bool contains_id(const std::vector<ObjId>& v, ObjId id) {
  return std::find(v.begin(), v.end(), id) != v.end();
}

bool next_to_any(Vec2 p, const std::vector<Vec2>& poss) {
  for (Vec2 q : poss)
    if (manhattan_adjacent(p, q)) return true;
  return false;
}

int pos_mod4(int r) {
  return ((r % 4) + 4) % 4;
}
}  // namespace

std::string_view status_name(Status s) {
  return kStatusNames[static_cast<size_t>(s)];
}
std::string_view loc_name(Loc l) {
  return kLocNames[static_cast<size_t>(l)];
}
std::optional<Loc> parse_loc(std::string_view s) {
  for (size_t i = 1; i < kLocNames.size(); ++i)
    if (kLocNames[i] == s) return static_cast<Loc>(i);
  return std::nullopt;
}
std::string_view instr_kind_name(InstrKind k) {
  return kKindNames[static_cast<size_t>(k)];
}
std::optional<InstrKind> parse_instr_kind(std::string_view s) {
  for (size_t i = 0; i < kKindNames.size(); ++i)
    if (kKindNames[i] == s) return static_cast<InstrKind>(i);
  return std::nullopt;
}

// ---- ObjDesc ----------------------------------------------------------------------------

void ObjDesc::find_matching(const Env& env, bool use_location) {
  if (use_location) obj_set.clear();
  obj_poss.clear();
  // A description without type or colour matches nothing.
  if (!type || !color) return;
  const Vec2 apos = env.agent_pos();
  const Vec2 agent_room = env.room_from_pos(apos);
  const Vec2 d1 = dir_vec(env.agent_dir());
  const Vec2 d2{-d1.y, d1.x};
  const Grid& g = env.grid();
  for (int x = 0; x < g.width(); ++x) {
    for (int y = 0; y < g.height(); ++y) {
      const ObjId id = g.get(x, y);
      if (id == kNoObj) continue;
      if (!use_location && !contains_id(obj_set, id)) continue;
      const Object& o = env.object(id);
      ObjId match = kNoObj;
      bool hidden = false;
      if (o.type == Type::Box && o.contains != kNoObj) {
        const Object& in = env.object(o.contains);
        if (in.type == *type && in.color == *color) {
          match = o.contains;
          hidden = true;
        }
      }
      if (match == kNoObj && o.type == *type && o.color == *color) match = id;
      if (match == kNoObj) continue;
      if (use_location && loc != Loc::None) {
        if (!env.layout().pos_inside(agent_room, {x, y})) continue;
        const Vec2 v{x - apos.x, y - apos.y};
        const int dot1 = v.x * d1.x + v.y * d1.y;
        const int dot2 = v.x * d2.x + v.y * d2.y;
        bool ok = false;
        switch (loc) {
          case Loc::Left:
            ok = dot2 < 0;
            break;
          case Loc::Right:
            ok = dot2 > 0;
            break;
          case Loc::Front:
            ok = dot1 > 0;
            break;
          case Loc::Behind:
            ok = dot1 < 0;
            break;
          case Loc::None:
            ok = true;
            break;
        }
        if (!ok) continue;
      }
      if (use_location) obj_set.push_back(match);
      if (!hidden) obj_poss.push_back({x, y});
    }
  }
}

std::string ObjDesc::noun_phrase() const {
  std::string s = type ? std::string(type_name(*type)) : std::string("object");
  if (color) s = std::string(color_name(*color)) + " " + s;
  switch (loc) {
    case Loc::Front:
      s += " in front of you";
      break;
    case Loc::Behind:
      s += " behind you";
      break;
    case Loc::Left:
      s += " on your left";
      break;
    case Loc::Right:
      s += " on your right";
      break;
    case Loc::None:
      break;
  }
  return s;
}

std::string ObjDesc::surface(const Env& env, bool is_carried) const {
  const std::string np = noun_phrase();
  std::string s;
  if (is_carried) return s.append("the ").append(np);
  ObjDesc probe(type, color, loc);
  probe.find_matching(env, true);
  if (probe.obj_set.empty())
    throw std::invalid_argument("no object matches the description '" + np + "'");
  return s.append(probe.obj_set.size() > 1 ? "a " : "the ").append(np);
}

// ---- Construction -----------------------------------------------------------------------

namespace {
Instr leaf(InstrKind k, ObjDesc d, bool strict) {
  Instr in;
  InstrNode n;
  n.kind = k;
  n.strict = strict;
  n.desc = std::move(d);
  in.mutable_nodes().push_back(std::move(n));
  return in;
}
}  // namespace

Instr Instr::go_to(ObjDesc d) {
  Instr i = leaf(InstrKind::GoTo, std::move(d), false);
  i.root_ = 0;
  return i;
}
Instr Instr::pickup(ObjDesc d, bool strict) {
  if (d.type == Type::Door) throw std::invalid_argument("pickup: the object cannot be a door");
  Instr i = leaf(InstrKind::Pickup, std::move(d), strict);
  i.root_ = 0;
  return i;
}
Instr Instr::open(ObjDesc d, bool strict) {
  if (d.type != Type::Door) throw std::invalid_argument("open: the object must be a door");
  Instr i = leaf(InstrKind::Open, std::move(d), strict);
  i.root_ = 0;
  return i;
}
Instr Instr::open_box(ObjDesc d, bool strict) {
  if (d.type != Type::Box) throw std::invalid_argument("open_box: the object must be a box");
  Instr i = leaf(InstrKind::OpenBox, std::move(d), strict);
  i.root_ = 0;
  return i;
}
Instr Instr::pass(ObjDesc d, bool strict) {
  if (d.type != Type::Door) throw std::invalid_argument("pass: the object must be a door");
  Instr i = leaf(InstrKind::Pass, std::move(d), strict);
  i.root_ = 0;
  return i;
}
Instr Instr::put_next(ObjDesc move, ObjDesc fixed, bool strict) {
  if (move.type == Type::Door)
    throw std::invalid_argument("put_next: the moved object cannot be a door");
  Instr i = leaf(InstrKind::PutNext, std::move(move), strict);
  i.nodes_[0].fixed = std::move(fixed);
  i.root_ = 0;
  return i;
}
Instr Instr::drop_next(std::optional<ObjDesc> carried, ObjDesc fixed, bool strict) {
  if (carried && carried->type == Type::Door)
    throw std::invalid_argument("drop_next: the carried object cannot be a door");
  Instr i = leaf(InstrKind::DropNext, carried ? *carried : ObjDesc(), strict);
  i.nodes_[0].has_desc = carried.has_value();
  i.nodes_[0].fixed = std::move(fixed);
  i.root_ = 0;
  return i;
}
Instr Instr::drop_not_next(std::optional<ObjDesc> carried, ObjDesc fixed, bool strict) {
  if (carried && carried->type == Type::Door)
    throw std::invalid_argument("drop_not_next: the carried object cannot be a door");
  Instr i = leaf(InstrKind::DropNotNext, carried ? *carried : ObjDesc(), strict);
  i.nodes_[0].has_desc = carried.has_value();
  i.nodes_[0].fixed = std::move(fixed);
  i.root_ = 0;
  return i;
}
Instr Instr::drop_nothing(ObjDesc d, bool strict) {
  if (d.type == Type::Door)
    throw std::invalid_argument("drop_nothing: the object cannot be a door");
  Instr i = leaf(InstrKind::DropNothing, std::move(d), strict);
  i.root_ = 0;
  return i;
}

int Instr::append(const Instr& sub) {
  if (sub.empty()) throw std::invalid_argument("composition of an empty instruction");
  const int offset = static_cast<int>(nodes_.size());
  for (InstrNode n : sub.nodes_) {
    if (n.a >= 0) n.a += offset;
    if (n.b >= 0) n.b += offset;
    nodes_.push_back(std::move(n));
  }
  return sub.root_ + offset;
}

namespace {
Instr compose(InstrKind k, const Instr& a, const Instr& b, Instr& out, int ia, int ib) {
  (void)a, (void)b;
  InstrNode n;
  n.kind = k;
  n.has_desc = false;
  n.a = ia;
  n.b = ib;
  out.mutable_nodes().push_back(std::move(n));
  return out;
}
}  // namespace

Instr Instr::before(const Instr& a, const Instr& b) {
  Instr out;
  int ia = out.append(a), ib = out.append(b);
  compose(InstrKind::Before, a, b, out, ia, ib);
  out.root_ = static_cast<int>(out.nodes_.size()) - 1;
  return out;
}
Instr Instr::after(const Instr& a, const Instr& b) {
  Instr out;
  int ia = out.append(a), ib = out.append(b);
  compose(InstrKind::After, a, b, out, ia, ib);
  out.root_ = static_cast<int>(out.nodes_.size()) - 1;
  return out;
}
Instr Instr::and_(const Instr& a, const Instr& b) {
  if (a.empty() || b.empty()) throw std::invalid_argument("and: empty instruction");
  if (!is_leaf(a.root().kind) || !is_leaf(b.root().kind))
    throw std::invalid_argument("and: both parts must be action instructions");
  Instr out;
  int ia = out.append(a), ib = out.append(b);
  compose(InstrKind::And, a, b, out, ia, ib);
  out.root_ = static_cast<int>(out.nodes_.size()) - 1;
  return out;
}

// ---- Surface ----------------------------------------------------------------------------

std::string Instr::surface(const Env& env) const {
  if (empty()) return "";
  return surface_node(env, root_);
}

std::string Instr::surface_node(const Env& env, int i) const {
  const InstrNode& n = nodes_[i];
  std::string s;
  switch (n.kind) {
    case InstrKind::GoTo:
      s.append("go to ").append(n.desc.surface(env));
      break;
    case InstrKind::Pickup:
      s.append("pick up ").append(n.desc.surface(env));
      break;
    case InstrKind::Open:
    case InstrKind::OpenBox:
      s.append("open ").append(n.desc.surface(env));
      break;
    case InstrKind::Pass:
      s.append("pass ").append(n.desc.surface(env));
      break;
    case InstrKind::PutNext:
      s.append("put ").append(n.desc.surface(env));
      s.append(" next to ").append(n.fixed.surface(env));
      break;
    case InstrKind::DropNext:
    case InstrKind::DropNotNext:
      s.append("drop");
      if (n.has_desc) s.append(" ").append(n.desc.surface(env, true));
      s.append(n.kind == InstrKind::DropNext ? " next to " : " not next to ");
      s.append(n.fixed.surface(env));
      break;
    case InstrKind::DropNothing:
      s.append("drop ").append(n.desc.surface(env, true));
      break;
    case InstrKind::Before:
      s.append(surface_node(env, n.a)).append(", then ").append(surface_node(env, n.b));
      break;
    case InstrKind::After:
      s.append(surface_node(env, n.a)).append(" after you ").append(surface_node(env, n.b));
      break;
    case InstrKind::And:
      s.append(surface_node(env, n.a)).append(" and ").append(surface_node(env, n.b));
      break;
  }
  return s;
}

// ---- Reset and refresh ------------------------------------------------------------------

void Instr::reset(const Env& env) {
  if (!empty()) reset_node(env, root_);
}

void Instr::reset_node(const Env& env, int i) {
  InstrNode& n = nodes_[i];
  n.a_st = n.b_st = Status::Continue;
  n.a_done = n.b_done = false;
  n.pre = kNoObj;
  n.carried_obj = kNoObj;
  n.approached = kNoObj;
  n.inside = false;
  n.rot = 0;
  n.last_match = false;
  switch (n.kind) {
    case InstrKind::Before:
    case InstrKind::After:
    case InstrKind::And:
      reset_node(env, n.a);
      reset_node(env, n.b);
      return;
    case InstrKind::GoTo:
    case InstrKind::Open:
    case InstrKind::OpenBox:
      n.desc.find_matching(env, true);
      return;
    case InstrKind::Pickup:
      n.pre = env.carrying();
      n.desc.find_matching(env, true);
      return;
    case InstrKind::Pass:
      n.desc.find_matching(env, true);
      for (Vec2 p : n.desc.obj_poss)
        if (p == env.front_pos()) n.approached = env.cell(p);
      return;
    case InstrKind::PutNext:
      n.desc.find_matching(env, true);
      n.fixed.find_matching(env, true);
      return;
    case InstrKind::DropNext:
    case InstrKind::DropNotNext:
      n.carried_obj = env.carrying();
      n.pre = n.carried_obj;
      if (n.has_desc) n.desc.find_matching(env, true);
      n.fixed.find_matching(env, true);
      return;
    case InstrKind::DropNothing:
      n.carried_obj = env.carrying();
      n.pre = n.carried_obj;
      n.desc.find_matching(env, true);
      return;
  }
}

void Instr::update_objs_poss(const Env& env) {
  for (InstrNode& n : nodes_) {
    if (!is_leaf(n.kind)) continue;
    if (n.has_desc) n.desc.find_matching(env, false);
    if (n.kind == InstrKind::PutNext || n.kind == InstrKind::DropNext ||
        n.kind == InstrKind::DropNotNext)
      n.fixed.find_matching(env, false);
  }
}

// ---- Verify -----------------------------------------------------------------------------

Status Instr::verify(const Env& env, Action action) {
  if (empty()) return Status::Continue;
  return verify_node(env, root_, action);
}

Status Instr::verify_node(const Env& env, int i, Action action) {
  if (!done_actions_ || !is_leaf(nodes_[i].kind)) return verify_rules(env, i, action);
  InstrNode& n = nodes_[i];
  if (action == Action::Done) return n.last_match ? Status::Success : Status::Failure;
  n.last_match = verify_rules(env, i, action) == Status::Success;
  return Status::Continue;
}

Status Instr::verify_rules(const Env& env, int i, Action action) {
  InstrNode& n = nodes_[i];
  const Vec2 fpos = env.front_pos();
  switch (n.kind) {
    case InstrKind::GoTo: {
      if (action != Action::Left && action != Action::Right && action != Action::Forward)
        return Status::Continue;
      for (Vec2 p : n.desc.obj_poss)
        if (p == fpos) return Status::Success;
      return Status::Continue;
    }
    case InstrKind::Pickup: {
      const ObjId old = n.pre;
      n.pre = env.carrying();
      if (action != Action::Pickup) return Status::Continue;
      if (old == kNoObj && env.carrying() != kNoObj && contains_id(n.desc.obj_set, env.carrying()))
        return Status::Success;
      if (n.strict && env.carrying() != kNoObj) return Status::Failure;
      return Status::Continue;
    }
    case InstrKind::Open: {
      if (action != Action::Toggle) return Status::Continue;
      const ObjId fc = env.cell(fpos);
      if (fc != kNoObj && contains_id(n.desc.obj_set, fc) && env.object(fc).is_open)
        return Status::Success;
      if (n.strict && fc != kNoObj && env.object(fc).type == Type::Door) return Status::Failure;
      return Status::Continue;
    }
    case InstrKind::OpenBox: {
      if (action != Action::Toggle) return Status::Continue;
      const ObjId b = env.box_opened();
      if (b != kNoObj && contains_id(n.desc.obj_set, b)) return Status::Success;
      if (n.strict && b != kNoObj) return Status::Failure;
      return Status::Continue;
    }
    case InstrKind::Pass: {
      const ObjId fc = env.cell(fpos);
      if (n.inside) {
        if (action == Action::Forward) {
          const int r = pos_mod4(n.rot);
          if (r == 0) {
            if (fc == kNoObj) {
              const bool correct =
                  n.approached != kNoObj && contains_id(n.desc.obj_set, n.approached);
              n.approached = kNoObj;
              n.inside = false;
              n.rot = 0;
              if (correct) return Status::Success;
              if (n.strict) return Status::Failure;
            }
          } else if (r == 2) {
            n.approached = kNoObj;
            n.inside = false;
            n.rot = 0;
          }
        } else if (action == Action::Left) {
          n.rot -= 1;
        } else if (action == Action::Right) {
          n.rot += 1;
        }
      } else if (n.approached == kNoObj) {
        if (fc != kNoObj) {
          const Object& o = env.object(fc);
          if (o.type == Type::Door && n.desc.color && o.color == *n.desc.color && o.is_open)
            n.approached = fc;
        }
      } else {
        if (action == Action::Forward) {
          n.inside = true;
        } else if (action == Action::Left || action == Action::Right || action == Action::Toggle) {
          n.approached = kNoObj;
        }
      }
      return Status::Continue;
    }
    case InstrKind::PutNext: {
      const ObjId old = n.pre;
      n.pre = env.carrying();
      if (n.strict && action == Action::Pickup && env.carrying() != kNoObj) return Status::Failure;
      if (action != Action::Drop) return Status::Continue;
      for (ObjId a : n.desc.obj_set) {
        if (old != a) continue;
        const Object& o = env.object(a);
        if (o.cur_pos && next_to_any(*o.cur_pos, n.fixed.obj_poss)) return Status::Success;
      }
      return Status::Continue;
    }
    case InstrKind::DropNext:
    case InstrKind::DropNotNext:
    case InstrKind::DropNothing: {
      const ObjId old = n.pre;
      n.pre = env.carrying();
      if (action != Action::Drop || old == kNoObj || env.carrying() != kNoObj)
        return Status::Continue;
      if (old != n.carried_obj) return Status::Continue;
      const Object& o = env.object(old);
      if (!o.cur_pos) return Status::Continue;
      const Vec2 p = *o.cur_pos;
      bool ok;
      if (n.kind == InstrKind::DropNext) {
        ok = next_to_any(p, n.fixed.obj_poss);
      } else if (n.kind == InstrKind::DropNotNext) {
        ok = !next_to_any(p, n.fixed.obj_poss);
      } else {
        ok = true;
        for (Vec2 d : kDirVec) {
          const ObjId c = env.cell(p + d);
          if (c != kNoObj && env.object(c).type != Type::Wall) ok = false;
        }
      }
      if (ok) return Status::Success;
      return n.strict ? Status::Failure : Status::Continue;
    }
    case InstrKind::Before:
    case InstrKind::After: {
      // Before: a then b. After: b then a.
      const bool before = n.kind == InstrKind::Before;
      const int first = before ? n.a : n.b, second = before ? n.b : n.a;
      Status& first_st = before ? n.a_st : n.b_st;
      Status& second_st = before ? n.b_st : n.a_st;
      if (first_st != Status::Success) {
        first_st = verify_node(env, first, action);
        if (first_st == Status::Failure) return Status::Failure;
        if (first_st != Status::Success) {
          if (n.strict && verify_node(env, second, action) == Status::Success)
            return Status::Failure;
          return Status::Continue;
        }
      }
      second_st = verify_node(env, second, action);
      if (second_st == Status::Failure) return Status::Failure;
      if (second_st == Status::Success) return Status::Success;
      return Status::Continue;
    }
    case InstrKind::And: {
      if (n.a_st != Status::Success) n.a_st = verify_node(env, n.a, action);
      if (n.b_st != Status::Success) n.b_st = verify_node(env, n.b, action);
      if (done_actions_ && action == Action::Done && n.a_st == Status::Failure &&
          n.b_st == Status::Failure)
        return Status::Failure;
      if (n.a_st == Status::Success && n.b_st == Status::Success) return Status::Success;
      return Status::Continue;
    }
  }
  return Status::Continue;
}

// ---- Analysis ---------------------------------------------------------------------------

int Instr::num_navs() const {
  if (empty()) return 0;
  int total = 0;
  for (const InstrNode& n : nodes_) {
    if (!is_leaf(n.kind)) continue;
    total += n.kind == InstrKind::PutNext ? 2 : 1;
  }
  return total;
}

bool Instr::valid_for_generation(const Env& env) const {
  for (const InstrNode& n : nodes_) {
    if (n.kind != InstrKind::PutNext) continue;
    for (ObjId a : n.desc.obj_set)
      if (contains_id(n.fixed.obj_set, a)) return false;
    // Hidden move objects have no position and cannot be next to anything yet.
    for (ObjId a : n.desc.obj_set) {
      const Object& o = env.object(a);
      if (o.cur_pos && next_to_any(*o.cur_pos, n.fixed.obj_poss)) return false;
    }
    if (n.desc.obj_set.size() == 1 && n.fixed.obj_set.size() == 1 &&
        n.desc.obj_set[0] == n.fixed.obj_set[0])
      return false;
  }
  return true;
}

}  // namespace vlmhrl::env
