#include "vlmhrl/env/levels.h"

#include <stdexcept>

namespace vlmhrl::env {

void Level::reset(Env& env, uint64_t seed) const {
  env.rng().seed_with(seed);
  const RoomLayout lay = layout();
  Instr instr;
  for (int attempt = 0;; ++attempt) {
    if (attempt > 100000)
      throw std::runtime_error("level " + std::string(name()) + ": generation keeps failing");
    RoomGrid rg(env, lay);
    try {
      rg.build();
      instr = gen_mission(rg);
      // Validation resolves the objects first (docs/design/environment.md §6.10).
      instr.reset(env);
      if (!instr.valid_for_generation(env)) continue;
    } catch (const GenReject&) {
      continue;
    }
    break;
  }
  env.set_step_count(0);
  std::string text = instr.surface(env);
  env.set_mission_raw(instr, std::move(text));
  env.mutable_mission_instr().reset(env);
  const int rs = lay.room_size;
  env.set_max_steps(
      fixed_max_steps().value_or(instr.num_navs() * rs * rs * lay.num_rows * lay.num_cols));
}

namespace {

const std::vector<Subgoal>& vocab84() {
  return six_skill_vocabulary();
}

std::vector<Subgoal> numbered(std::vector<Subgoal> v) {
  for (size_t i = 0; i < v.size(); ++i) v[i].id = static_cast<int>(i);
  return v;
}

Subgoal make_sg(Skill sk, Type t, Color c) {
  for (const Subgoal& s : seven_skill_vocabulary())
    if (s.skill == sk && s.type == t && s.color == c) return s;
  throw std::logic_error("subgoal missing from the vocabulary");
}

// Basic levels: 5 distinct distractors in room 0, one closed unlocked door of random colour.
class BasicLevel : public Level {
 public:
  const std::vector<Subgoal>& subgoals() const override { return vocab84(); }
};

class GoToLocalR2 : public BasicLevel {
 public:
  std::string_view name() const override { return "GoToLocalR2"; }

 protected:
  Instr gen_mission(RoomGrid& rg) const override {
    std::vector<ObjId> objs = rg.add_distractors(0, 0, 5);
    objs.push_back(rg.add_door(0, 0, std::nullopt, std::nullopt, false));
    rg.place_agent(0, 0);
    rg.check_objs_reachable();
    const Object& o = rg.env().object(rg.rand_elem(objs));
    return Instr::go_to(ObjDesc(o.type, o.color));
  }
};

class PickupLocalR2 : public BasicLevel {
 public:
  std::string_view name() const override { return "PickupLocalR2"; }

 protected:
  Instr gen_mission(RoomGrid& rg) const override {
    std::vector<ObjId> objs = rg.add_distractors(0, 0, 5);
    rg.add_door(0, 0, std::nullopt, std::nullopt, false);
    rg.place_agent(0, 0);
    rg.check_objs_reachable();
    const Object& o = rg.env().object(rg.rand_elem(objs));
    return Instr::pickup(ObjDesc(o.type, o.color));
  }
};

class DropNextToLocalR2 : public BasicLevel {
 public:
  std::string_view name() const override { return "DropNextToLocalR2"; }

 protected:
  Instr gen_mission(RoomGrid& rg) const override {
    static constexpr Type kKinds[3] = {Type::Key, Type::Ball, Type::Box};
    std::vector<ObjId> objs = rg.add_distractors(0, 0, 5);
    objs.push_back(rg.add_door(0, 0, std::nullopt, std::nullopt, false));
    rg.place_agent(0, 0);
    rg.check_objs_reachable();
    const ObjId next_to = rg.rand_elem(objs);
    const Color cc = rg.rand_color();
    const Type ct = kKinds[rg.rng().below(3)];
    Env& env = rg.env();
    env.set_carrying(env.add_object(ct, cc));
    const Object& f = env.object(next_to);
    return Instr::drop_next(ObjDesc(ct, cc), ObjDesc(f.type, f.color));
  }
};

class OpenBoxLocalR2 : public BasicLevel {
 public:
  std::string_view name() const override { return "OpenBoxLocalR2"; }

 protected:
  Instr gen_mission(RoomGrid& rg) const override {
    const Color bc = rg.rand_color();
    const ObjId box = rg.add_object(0, 0, Type::Box, bc);
    rg.add_distractors(0, 0, 4);
    rg.add_door(0, 0, std::nullopt, std::nullopt, false);
    rg.place_agent(0, 0);
    rg.check_objs_reachable();
    const Object& b = rg.env().object(box);
    return Instr::open_box(ObjDesc(b.type, b.color));
  }
};

class OpenDoorLocalR2 : public BasicLevel {
 public:
  std::string_view name() const override { return "OpenDoorLocalR2"; }

 protected:
  Instr gen_mission(RoomGrid& rg) const override {
    rg.add_distractors(0, 0, 5);
    const ObjId door = rg.add_door(0, 0, std::nullopt, std::nullopt, false);
    rg.place_agent(0, 0);
    rg.check_objs_reachable();
    return Instr::open(ObjDesc(Type::Door, rg.env().object(door).color));
  }
};

class PassDoorLocalR2 : public BasicLevel {
 public:
  std::string_view name() const override { return "PassDoorLocalR2"; }

 protected:
  Instr gen_mission(RoomGrid& rg) const override {
    rg.add_distractors(0, 0, 5);
    const ObjId door = rg.add_door(0, 0, std::nullopt, std::nullopt, false, true);
    rg.place_agent(0, 0);
    rg.check_objs_reachable();
    return Instr::pass(ObjDesc(Type::Door, rg.env().object(door).color));
  }
};

// Testing level 1: a red or green ball hidden in the blue box.
class DiscoverHiddenBallBlueBoxR2 : public Level {
 public:
  std::string_view name() const override { return "DiscoverHiddenBallBlueBoxR2"; }
  const std::vector<Subgoal>& subgoals() const override {
    static const std::vector<Subgoal> v = numbered({
        make_sg(Skill::OpenBox, Type::Box, Color::Blue),
        make_sg(Skill::Pickup, Type::Ball, Color::Green),
        make_sg(Skill::Pickup, Type::Ball, Color::Red),
    });
    return v;
  }

 protected:
  Instr gen_mission(RoomGrid& rg) const override {
    Env& env = rg.env();
    const ObjId box = rg.add_object(0, 0, Type::Box, Color::Blue);
    rg.add_door(0, 0, std::nullopt, std::nullopt, false, false);
    std::vector<ObjId> balls;
    for (Color c : {Color::Red, Color::Green}) balls.push_back(rg.add_object(0, 0, Type::Ball, c));
    const ObjId hidden = rg.rand_elem(balls);
    Object& h = env.mutable_object(hidden);
    env.mutable_grid().set(*h.cur_pos, kNoObj);
    h.cur_pos.reset();
    h.init_pos.reset();
    env.mutable_object(box).contains = hidden;
    rg.place_agent(0, 0);
    rg.check_objs_reachable();
    const Object& t = env.object(hidden);
    return Instr::pickup(ObjDesc(t.type, t.color));
  }
};

// Testing level 2: go to a ball in the neighbouring room through an open door.
class GoToBallNeighborOpenRoomR2 : public Level {
 public:
  std::string_view name() const override { return "GoToBallNeighborOpenRoomR2"; }
  const std::vector<Subgoal>& subgoals() const override {
    static const std::vector<Subgoal> v = numbered({
        make_sg(Skill::PassDoor, Type::Door, Color::Red),
        make_sg(Skill::PassDoor, Type::Door, Color::Green),
        make_sg(Skill::GoTo, Type::Ball, Color::Red),
        make_sg(Skill::GoTo, Type::Ball, Color::Green),
        make_sg(Skill::GoTo, Type::Ball, Color::Blue),
        make_sg(Skill::GoTo, Type::Ball, Color::Purple),
    });
    return v;
  }

 protected:
  Instr gen_mission(RoomGrid& rg) const override {
    const std::vector<Color> ball_colors = {Color::Red, Color::Green, Color::Blue, Color::Purple};
    // Two distinct colours (in draw order) for the neighbour room.
    std::vector<Color> pool = ball_colors, neighbor;
    for (int k = 0; k < 2; ++k) {
      const size_t i = rg.rng().below(pool.size());
      neighbor.push_back(pool[i]);
      pool.erase(pool.begin() + static_cast<long>(i));
    }
    // The start room gets the rest, in the list's order.
    for (Color c : pool) rg.add_object(0, 0, Type::Ball, c);
    std::vector<ObjId> far;
    for (Color c : neighbor) far.push_back(rg.add_object(1, 0, Type::Ball, c));
    const ObjId target = rg.rand_elem(far);
    const Color door_color = rg.rand_elem(std::vector<Color>{Color::Red, Color::Green});
    rg.add_door(0, 0, std::nullopt, door_color, false, true);
    rg.place_agent(0, 0);
    rg.check_objs_reachable();
    const Object& t = rg.env().object(target);
    return Instr::go_to(ObjDesc(t.type, t.color));
  }
};

// Testing level 3: put the red or green ball next to the blue box behind the yellow door.
class MoveToNeighborClosedRoomR2 : public Level {
 public:
  std::string_view name() const override { return "MoveToNeighborClosedRoomR2"; }
  const std::vector<Subgoal>& subgoals() const override {
    static const std::vector<Subgoal> v = numbered({
        make_sg(Skill::OpenDoor, Type::Door, Color::Yellow),
        make_sg(Skill::PassDoor, Type::Door, Color::Yellow),
        make_sg(Skill::Pickup, Type::Ball, Color::Green),
        make_sg(Skill::Pickup, Type::Ball, Color::Red),
        make_sg(Skill::DropNextTo, Type::Box, Color::Blue),
    });
    return v;
  }

 protected:
  Instr gen_mission(RoomGrid& rg) const override {
    const std::vector<Color> four = {Color::Purple, Color::Yellow, Color::Blue, Color::Grey};
    rg.add_door(0, 0, std::nullopt, Color::Yellow, false, false);
    const ObjId box = rg.add_object(1, 0, Type::Box, Color::Blue);
    rg.add_object(1, 0, Type::Key, rg.rand_elem(four));
    rg.add_object(1, 0, Type::Ball, rg.rand_elem(four));
    std::vector<ObjId> balls;
    for (Color c : {Color::Red, Color::Green}) balls.push_back(rg.add_object(0, 0, Type::Ball, c));
    rg.place_agent(0, 0);
    rg.check_objs_reachable();
    const Object& b = rg.env().object(rg.rand_elem(balls));
    const Object& x = rg.env().object(box);
    return Instr::put_next(ObjDesc(b.type, b.color), ObjDesc(x.type, x.color));
  }
};

template <typename L>
std::unique_ptr<Level> make() {
  return std::make_unique<L>();
}

}  // namespace

const std::vector<LevelEntry>& level_registry() {
  static const std::vector<LevelEntry> r = {
      {"GoToLocalR2", &make<GoToLocalR2>, false},
      {"PickupLocalR2", &make<PickupLocalR2>, false},
      {"DropNextToLocalR2", &make<DropNextToLocalR2>, false},
      {"OpenBoxLocalR2", &make<OpenBoxLocalR2>, false},
      {"OpenDoorLocalR2", &make<OpenDoorLocalR2>, false},
      {"PassDoorLocalR2", &make<PassDoorLocalR2>, false},
      {"DiscoverHiddenBallBlueBoxR2", &make<DiscoverHiddenBallBlueBoxR2>, true},
      {"GoToBallNeighborOpenRoomR2", &make<GoToBallNeighborOpenRoomR2>, true},
      {"MoveToNeighborClosedRoomR2", &make<MoveToNeighborClosedRoomR2>, true},
  };
  return r;
}

std::vector<std::string> level_names() {
  std::vector<std::string> v;
  for (const LevelEntry& e : level_registry()) v.emplace_back(e.name);
  return v;
}

std::unique_ptr<Level> make_level(std::string_view name) {
  for (const LevelEntry& e : level_registry())
    if (e.name == name) return e.make();
  std::string known;
  for (const LevelEntry& e : level_registry()) {
    if (!known.empty()) known += ", ";
    known += e.name;
  }
  throw std::invalid_argument("unknown level '" + std::string(name) + "' (levels: " + known + ")");
}

}  // namespace vlmhrl::env
