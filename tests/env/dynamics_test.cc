// Step dynamics (docs/design/environment.md §2-§3): movement, pickup/drop, toggles, reward and
// truncation.
#include <gtest/gtest.h>

#include <cstring>

#include "test_scenes.h"
#include "vlmhrl/env/env.h"

using namespace vlmhrl::env;
using vlmhrl::env::testing::load;

namespace {
const std::string kRedDoorClosed =
    R"({"x": 7, "y": 3, "type": "door", "color": "red", "state": "closed"})";
const std::string kRedDoorLocked =
    R"({"x": 7, "y": 3, "type": "door", "color": "red", "state": "locked"})";
}  // namespace

TEST(Dynamics, TurnsAndForward) {
  Scene sc = load("", 3, 3, 0);
  Env& e = sc.env;
  e.step(Action::Left);
  EXPECT_EQ(e.agent_dir(), 3);
  e.step(Action::Right);
  e.step(Action::Right);
  EXPECT_EQ(e.agent_dir(), 1);
  e.step(Action::Forward);
  EXPECT_EQ(e.agent_pos(), (Vec2{3, 4}));
  EXPECT_EQ(e.step_count(), 4);
}

TEST(Dynamics, ForwardBlockedByWallObjectsAndClosedDoors) {
  Scene sc =
      load(kRedDoorClosed + R"(, {"x": 2, "y": 2, "type": "ball", "color": "blue"})", 6, 3, 0);
  Env& e = sc.env;
  e.step(Action::Forward);  // closed door
  EXPECT_EQ(e.agent_pos(), (Vec2{6, 3}));
  e.set_agent({1, 2}, 0);
  e.step(Action::Forward);  // ball
  EXPECT_EQ(e.agent_pos(), (Vec2{1, 2}));
  e.set_agent({1, 1}, 3);
  e.step(Action::Forward);  // wall
  EXPECT_EQ(e.agent_pos(), (Vec2{1, 1}));
}

TEST(Dynamics, OpenDoorCanBeEnteredAndClosedAgain) {
  Scene sc = load(kRedDoorClosed, 6, 3, 0);
  Env& e = sc.env;
  const ObjId door = e.cell(7, 3);
  e.step(Action::Toggle);
  EXPECT_TRUE(e.object(door).is_open);
  EXPECT_FALSE(e.grid_changed());
  e.step(Action::Toggle);
  EXPECT_FALSE(e.object(door).is_open);
  e.step(Action::Toggle);
  e.step(Action::Forward);
  EXPECT_EQ(e.agent_pos(), (Vec2{7, 3}));
}

TEST(Dynamics, LockedDoorNeedsKeyOfSameColour) {
  // Wrong key: nothing happens.
  Scene wrong = load(kRedDoorLocked, 6, 3, 0, "null", R"({"type": "key", "color": "blue"})");
  wrong.env.step(Action::Toggle);
  const Object& d1 = wrong.env.object(wrong.env.cell(7, 3));
  EXPECT_TRUE(d1.is_locked);
  EXPECT_FALSE(d1.is_open);
  // Ball of the right colour: nothing.
  Scene ball = load(kRedDoorLocked, 6, 3, 0, "null", R"({"type": "ball", "color": "red"})");
  ball.env.step(Action::Toggle);
  EXPECT_TRUE(ball.env.object(ball.env.cell(7, 3)).is_locked);
  // Right key: unlocked and open, key still carried.
  Scene right = load(kRedDoorLocked, 6, 3, 0, "null", R"({"type": "key", "color": "red"})");
  const ObjId key = right.env.carrying();
  right.env.step(Action::Toggle);
  const Object& d3 = right.env.object(right.env.cell(7, 3));
  EXPECT_FALSE(d3.is_locked);
  EXPECT_TRUE(d3.is_open);
  EXPECT_EQ(right.env.carrying(), key);
  uint8_t obs[kObsSize];
  right.env.observe(obs);
  EXPECT_EQ(obs[obs_index(3, 5, 2)], 0);  // open
  // Toggling again closes it (no longer locked).
  right.env.step(Action::Toggle);
  EXPECT_EQ(right.env.object(right.env.cell(7, 3)).door_state(), DoorState::Closed);
}

TEST(Dynamics, PickupAndDropRules) {
  Scene sc = load(R"({"x": 3, "y": 2, "type": "ball", "color": "green"},
                     {"x": 3, "y": 4, "type": "key", "color": "red"})",
                  3, 3, 3);
  Env& e = sc.env;
  const ObjId ball = e.cell(3, 2);
  e.step(Action::Pickup);
  EXPECT_EQ(e.carrying(), ball);
  EXPECT_EQ(e.cell(3, 2), kNoObj);
  EXPECT_TRUE(e.grid_changed());
  EXPECT_EQ(*e.object(ball).cur_pos, kCarriedPos);
  // Pickup while carrying: no-op.
  e.step(Action::Right);
  e.step(Action::Right);  // facing the key
  e.step(Action::Pickup);
  EXPECT_EQ(e.carrying(), ball);
  EXPECT_FALSE(e.grid_changed());
  // Drop onto an occupied cell: blocked.
  e.step(Action::Drop);
  EXPECT_EQ(e.carrying(), ball);
  // Drop onto an empty cell.
  e.step(Action::Left);
  e.step(Action::Drop);
  EXPECT_EQ(e.carrying(), kNoObj);
  EXPECT_EQ(e.cell(4, 3), ball);
  EXPECT_EQ(*e.object(ball).cur_pos, (Vec2{4, 3}));
  EXPECT_TRUE(e.grid_changed());
  // Drop with empty hands: no-op.
  e.step(Action::Left);
  e.step(Action::Drop);
  EXPECT_FALSE(e.grid_changed());
}

TEST(Dynamics, DropOntoOpenDoorIsBlocked) {
  Scene sc = load(R"({"x": 7, "y": 3, "type": "door", "color": "red", "state": "open"})", 6, 3, 0,
                  "null", R"({"type": "ball", "color": "blue"})");
  sc.env.step(Action::Drop);
  EXPECT_NE(sc.env.carrying(), kNoObj);
  EXPECT_EQ(sc.env.object(sc.env.cell(7, 3)).type, Type::Door);
}

TEST(Dynamics, ToggleWithNothingAheadIsNoOp) {
  Scene sc = load("", 3, 3, 0);
  Env before = sc.env;
  StepResult r = sc.env.step(Action::Toggle);
  EXPECT_FALSE(sc.env.grid_changed());
  EXPECT_EQ(sc.env.box_opened(), kNoObj);
  EXPECT_EQ(r.reward, 0.0);
  uint8_t a[kObsSize], b[kObsSize];
  before.observe(a);
  sc.env.observe(b);
  EXPECT_EQ(0, std::memcmp(a, b, kObsSize));
}

TEST(Dynamics, BoxToggleRevealsContentsWithBookkeeping) {
  Scene sc = load(R"({"x": 4, "y": 3, "type": "box", "color": "blue",
                      "contains": {"type": "box", "color": "red",
                                   "contains": {"type": "ball", "color": "green"}}})",
                  3, 3, 0);
  Env& e = sc.env;
  const ObjId outer = e.cell(4, 3);
  const ObjId inner = e.object(outer).contains;
  EXPECT_FALSE(e.object(inner).cur_pos.has_value());
  EXPECT_FALSE(e.object(inner).init_pos.has_value());
  e.step(Action::Toggle);
  EXPECT_EQ(e.box_opened(), outer);
  EXPECT_TRUE(e.grid_changed());
  EXPECT_EQ(e.cell(4, 3), inner);
  EXPECT_EQ(*e.object(inner).cur_pos, (Vec2{4, 3}));
  EXPECT_EQ(*e.object(inner).init_pos, (Vec2{4, 3}));
  EXPECT_FALSE(e.object(outer).cur_pos.has_value());
  // The inner box is a box again: it can be picked up with its contents inside.
  e.step(Action::Pickup);
  EXPECT_EQ(e.carrying(), inner);
  EXPECT_NE(e.object(inner).contains, kNoObj);
  e.step(Action::Drop);
  e.step(Action::Toggle);
  EXPECT_EQ(e.object(e.cell(4, 3)).type, Type::Ball);
  // An empty box leaves an empty cell; toggling works while carrying.
  Scene sc2 = load(R"({"x": 4, "y": 3, "type": "box", "color": "blue", "contains": null})", 3, 3, 0,
                   "null", R"({"type": "key", "color": "red"})");
  sc2.env.step(Action::Toggle);
  EXPECT_EQ(sc2.env.cell(4, 3), kNoObj);
  EXPECT_NE(sc2.env.carrying(), kNoObj);
}

TEST(Dynamics, RewardFormulaStrings) {
  EXPECT_EQ(format_reward(success_reward(3, 128)), "0.97890624999999998");
  EXPECT_EQ(format_reward(success_reward(128, 128)), "0.099999999999999978");
  EXPECT_EQ(format_reward(0.0), "0");
  EXPECT_DOUBLE_EQ(success_reward(3, 128), 0.97890625);
}

TEST(Dynamics, TruncationAtMaxSteps) {
  Scene sc = load("", 3, 3, 0, "null", "null", 3);
  EXPECT_FALSE(sc.env.step(Action::Left).truncated);
  EXPECT_FALSE(sc.env.step(Action::Left).truncated);
  StepResult r = sc.env.step(Action::Left);
  EXPECT_TRUE(r.truncated);
  EXPECT_FALSE(r.terminated);
  EXPECT_FALSE(r.has_status);
}

TEST(Dynamics, GoalAndLavaTerminate) {
  Scene sc = load(R"({"x": 4, "y": 3, "type": "goal", "color": "green"},
                     {"x": 3, "y": 4, "type": "lava", "color": "red"})",
                  3, 3, 0);
  Env lava = sc.env;
  StepResult g = sc.env.step(Action::Forward);
  EXPECT_TRUE(g.terminated);
  EXPECT_EQ(format_reward(g.reward), format_reward(success_reward(1, 128)));
  lava.step(Action::Right);
  StepResult l = lava.step(Action::Forward);
  EXPECT_TRUE(l.terminated);
  EXPECT_EQ(l.reward, 0.0);
}

TEST(Dynamics, CopiesAreIndependent) {
  Scene sc = load(R"({"x": 4, "y": 3, "type": "ball", "color": "green"})", 3, 3, 0);
  Env copy = sc.env;
  copy.step(Action::Pickup);
  EXPECT_NE(copy.carrying(), kNoObj);
  EXPECT_EQ(sc.env.carrying(), kNoObj);
  EXPECT_NE(sc.env.cell(4, 3), kNoObj);
}

TEST(Dynamics, RewardIsRoundedStepByStepNotFused) {
  // Values where a fused multiply-add would differ in the last bits.
  EXPECT_EQ(format_reward(success_reward(122, 128)), "0.14218750000000002");
  EXPECT_EQ(format_reward(success_reward(89, 128)), "0.37421874999999993");
  EXPECT_EQ(format_reward(success_reward(72, 128)), "0.49375000000000002");
  EXPECT_EQ(format_reward(success_reward(109, 128)), "0.23359374999999993");
}
