// Every registered level: determinism per seed, structure, observations, dump/load round trip.
#include <gtest/gtest.h>

#include <cstring>
#include <set>
#include <string>

#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/scene.h"

using namespace vlmhrl::env;

namespace {

constexpr int kSeeds = 150;

std::vector<uint8_t> obs_of(const Env& e) {
  std::vector<uint8_t> o(kObsSize);
  e.observe(o.data());
  return o;
}

std::vector<uint8_t> grid_of(const Env& e) {
  std::vector<uint8_t> g(size_t(e.width()) * e.height() * 3);
  e.encode_grid(g.data());
  return g;
}

// Non-wall grid objects, in scan order.
std::vector<ObjId> grid_objects(const Env& e) {
  std::vector<ObjId> v;
  for (int x = 0; x < e.width(); ++x)
    for (int y = 0; y < e.height(); ++y) {
      ObjId id = e.cell(x, y);
      if (id != kNoObj && e.object(id).type != Type::Wall) v.push_back(id);
    }
  return v;
}

ObjId the_door(const Env& e) {
  for (ObjId id : grid_objects(e))
    if (e.object(id).type == Type::Door) return id;
  return kNoObj;
}

class LevelSweep : public ::testing::TestWithParam<std::string> {};

}  // namespace

TEST(Registry, NamesAndUnknown) {
  const std::vector<std::string> want = {"GoToLocalR2",
                                         "PickupLocalR2",
                                         "DropNextToLocalR2",
                                         "OpenBoxLocalR2",
                                         "OpenDoorLocalR2",
                                         "PassDoorLocalR2",
                                         "DiscoverHiddenBallBlueBoxR2",
                                         "GoToBallNeighborOpenRoomR2",
                                         "MoveToNeighborClosedRoomR2"};
  EXPECT_EQ(level_names(), want);
  EXPECT_THROW(make_level("NoSuchLevel"), std::invalid_argument);
  for (const std::string& n : want) EXPECT_EQ(make_level(n)->name(), n);
}

TEST(Registry, SubgoalSets) {
  EXPECT_EQ(make_level("GoToLocalR2")->subgoals().size(), 84u);
  auto texts = [](const std::string& lvl) {
    std::vector<std::string> v;
    for (const Subgoal& s : make_level(lvl)->subgoals()) v.push_back(s.text);
    return v;
  };
  EXPECT_EQ(texts("DiscoverHiddenBallBlueBoxR2"),
            (std::vector<std::string>{"open the blue box", "pick up the green ball",
                                      "pick up the red ball"}));
  EXPECT_EQ(texts("GoToBallNeighborOpenRoomR2"),
            (std::vector<std::string>{"pass the red door", "pass the green door",
                                      "go to the red ball", "go to the green ball",
                                      "go to the blue ball", "go to the purple ball"}));
  EXPECT_EQ(texts("MoveToNeighborClosedRoomR2"),
            (std::vector<std::string>{"open the yellow door", "pass the yellow door",
                                      "pick up the green ball", "pick up the red ball",
                                      "drop next to the blue box"}));
  const auto& sgs = make_level("MoveToNeighborClosedRoomR2")->subgoals();
  for (size_t i = 0; i < sgs.size(); ++i) EXPECT_EQ(sgs[i].id, int(i));
  EXPECT_EQ(sgs[4].skill, Skill::DropNextTo);
}

TEST_P(LevelSweep, DeterministicPerSeed) {
  auto level = make_level(GetParam());
  std::set<std::string> distinct;
  for (int seed = 0; seed < kSeeds; ++seed) {
    Env a, b;
    level->reset(a, seed);
    level->reset(b, seed);
    const std::string sa = save_scene(a), sb = save_scene(b);
    ASSERT_EQ(sa, sb) << "seed " << seed;
    ASSERT_EQ(obs_of(a), obs_of(b));
    // Resetting an env that already ran gives the same episode as a fresh one.
    for (int k = 0; k < 5; ++k) b.step(Action::Forward);
    level->reset(b, seed);
    ASSERT_EQ(save_scene(b), sa);
    distinct.insert(sa);
  }
  EXPECT_GT(distinct.size(), size_t(kSeeds) / 2);
}

TEST_P(LevelSweep, StructureAndObservations) {
  const std::string name = GetParam();
  auto level = make_level(name);
  for (int seed = 0; seed < kSeeds; ++seed) {
    Env e;
    level->reset(e, seed);
    SCOPED_TRACE(name + " seed " + std::to_string(seed));
    ASSERT_EQ(e.width(), 15);
    ASSERT_EQ(e.height(), 8);
    EXPECT_EQ(e.max_steps(), 128);
    EXPECT_EQ(e.step_count(), 0);
    ASSERT_TRUE(e.has_mission());
    EXPECT_EQ(e.mission(), e.mission_instr().surface(e));
    // Agent in room 0 on an empty cell, facing an empty cell or a wall.
    const Vec2 a = e.agent_pos();
    EXPECT_TRUE(a.x >= 1 && a.x <= 6 && a.y >= 1 && a.y <= 6);
    EXPECT_EQ(e.cell(a), kNoObj);
    const ObjId fc = e.cell(e.front_pos());
    EXPECT_TRUE(fc == kNoObj || e.object(fc).type == Type::Wall);
    // One door on the shared wall.
    const ObjId door = the_door(e);
    ASSERT_NE(door, kNoObj);
    const Vec2 dp = *e.object(door).cur_pos;
    EXPECT_EQ(dp.x, 7);
    EXPECT_TRUE(dp.y >= 1 && dp.y <= 6);
    EXPECT_FALSE(e.object(door).is_locked);
    // Observation in range; the agent cell shows the carried object.
    const auto o = obs_of(e);
    for (int i = 0; i < kObsSize; i += 3) {
      EXPECT_LE(o[i], 9);
      EXPECT_LE(o[i + 1], 5);
      EXPECT_LE(o[i + 2], 2);
      if (o[i] == 0) {
        EXPECT_EQ(o[i + 1] + o[i + 2], 0);
      }
    }
    const uint8_t* ac = &o[obs_index(3, 6, 0)];
    if (e.carrying() == kNoObj) {
      EXPECT_EQ(ac[0], 1);
    } else {
      EXPECT_EQ(ac[0], uint8_t(e.object(e.carrying()).type));
    }
    // Level specifics.
    std::vector<ObjId> objs = grid_objects(e);
    std::set<std::pair<int, int>> kinds;
    int room0 = 0, room1 = 0;
    for (ObjId id : objs) {
      const Object& ob = e.object(id);
      if (ob.type == Type::Door) continue;
      kinds.insert({int(ob.type), int(ob.color)});
      (ob.cur_pos->x < 7 ? room0 : room1)++;
      // Objects placed before the agent avoid (11,4) and its neighbours.
      const Vec2 p = *ob.cur_pos;
      EXPECT_GE(std::abs(p.x - 11) + std::abs(p.y - 4), 2);
    }
    const bool basic = name.find("Local") != std::string::npos;
    if (basic) {
      EXPECT_EQ(room0, 5);
      EXPECT_EQ(room1, 0);
      EXPECT_EQ(kinds.size(), 5u);  // distinct (type, colour)
      EXPECT_EQ(e.object(door).is_open, name == "PassDoorLocalR2");
      EXPECT_EQ(e.carrying() != kNoObj, name == "DropNextToLocalR2");
    }
    const InstrKind k = e.mission_instr().root().kind;
    if (name == "GoToLocalR2") {
      EXPECT_EQ(k, InstrKind::GoTo);
    }
    if (name == "PickupLocalR2") {
      EXPECT_EQ(k, InstrKind::Pickup);
    }
    if (name == "DropNextToLocalR2") {
      EXPECT_EQ(k, InstrKind::DropNext);
      EXPECT_EQ(e.mission_instr().root().carried_obj, e.carrying());
      EXPECT_EQ(e.mission().rfind("drop the ", 0), 0u);
    }
    if (name == "OpenBoxLocalR2") {
      EXPECT_EQ(k, InstrKind::OpenBox);
      for (ObjId id : objs) EXPECT_EQ(e.object(id).contains, kNoObj);
    }
    if (name == "OpenDoorLocalR2") {
      EXPECT_EQ(k, InstrKind::Open);
    }
    if (name == "PassDoorLocalR2") {
      EXPECT_EQ(k, InstrKind::Pass);
    }
    if (name == "DiscoverHiddenBallBlueBoxR2") {
      EXPECT_EQ(k, InstrKind::Pickup);
      EXPECT_EQ(room0, 2);  // blue box and one ball
      const auto& set = e.mission_instr().root().desc.obj_set;
      ASSERT_EQ(set.size(), 1u);
      EXPECT_FALSE(e.object(set[0]).cur_pos.has_value());  // hidden in the box
      EXPECT_TRUE(e.mission() == "pick up the red ball" || e.mission() == "pick up the green ball");
    }
    if (name == "GoToBallNeighborOpenRoomR2") {
      EXPECT_EQ(k, InstrKind::GoTo);
      EXPECT_EQ(room0, 2);
      EXPECT_EQ(room1, 2);
      EXPECT_TRUE(e.object(door).is_open);
      EXPECT_TRUE(e.object(door).color == Color::Red || e.object(door).color == Color::Green);
      const auto& poss = e.mission_instr().root().desc.obj_poss;
      ASSERT_EQ(poss.size(), 1u);
      EXPECT_GT(poss[0].x, 7);  // target in the neighbour room
    }
    if (name == "MoveToNeighborClosedRoomR2") {
      EXPECT_EQ(k, InstrKind::PutNext);
      EXPECT_EQ(room0, 2);
      EXPECT_EQ(room1, 3);
      EXPECT_EQ(e.object(door).color, Color::Yellow);
      EXPECT_FALSE(e.object(door).is_open);
      EXPECT_TRUE(e.mission() == "put the red ball next to the blue box" ||
                  e.mission() == "put the green ball next to the blue box");
    }
  }
}

TEST_P(LevelSweep, DumpLoadRoundTripAndReplayMatchesDirectStepping) {
  auto level = make_level(GetParam());
  for (int seed = 0; seed < 40; ++seed) {
    SCOPED_TRACE(GetParam() + " seed " + std::to_string(seed));
    Env e;
    level->reset(e, seed);
    Scene sc = load_scene(save_scene(e));
    EXPECT_EQ(sc.env.mission(), e.mission());
    EXPECT_EQ(obs_of(sc.env), obs_of(e));
    EXPECT_EQ(grid_of(sc.env), grid_of(e));
    EXPECT_EQ(sc.env.agent_pos(), e.agent_pos());
    EXPECT_EQ(sc.env.agent_dir(), e.agent_dir());
    EXPECT_EQ(sc.env.max_steps(), e.max_steps());
    EXPECT_EQ(sc.env.carrying() == kNoObj, e.carrying() == kNoObj);
    // Saving the loaded scene again gives the same document.
    EXPECT_EQ(save_scene(sc.env), save_scene(e));
    // 200 random steps on both: identical observations, rewards and statuses.
    Rng r(seed * 7919 + 1);
    for (int t = 0; t < 200; ++t) {
      const Action a = static_cast<Action>(r.below(kNumActions));
      const StepResult ra = e.step(a), rb = sc.env.step(a);
      ASSERT_EQ(obs_of(e), obs_of(sc.env)) << "step " << t;
      ASSERT_EQ(format_reward(ra.reward), format_reward(rb.reward));
      ASSERT_EQ(ra.status, rb.status);
      ASSERT_EQ(ra.terminated, rb.terminated);
      ASSERT_EQ(ra.truncated, rb.truncated);
      if (ra.done()) break;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(AllLevels, LevelSweep, ::testing::ValuesIn(level_names()),
                         [](const ::testing::TestParamInfo<std::string>& i) { return i.param; });
