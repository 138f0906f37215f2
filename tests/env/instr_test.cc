// Instruction surfaces and verifiers (docs/design/environment.md §6), through missions loaded from
// scenes.
#include <gtest/gtest.h>

#include <vector>

#include "test_scenes.h"
#include "vlmhrl/env/env.h"
#include "vlmhrl/env/instr.h"

using namespace vlmhrl::env;
using vlmhrl::env::testing::load;

namespace {

std::string mission(const std::string& text, const std::string& instr, bool strict = false) {
  return R"({"text": ")" + text + R"(", "instr": )" + instr + R"(, "strict": )" +
         (strict ? "true" : "false") + "}";
}
std::string obj(const std::string& type, const std::string& color) {
  return R"({"type": ")" + type + R"(", "color": ")" + color + R"("})";
}
std::string leaf(const std::string& kind, const std::string& o) {
  return R"({"kind": ")" + kind + R"(", "obj": )" + o + "}";
}

// Runs actions, returns the mission status of each step.
std::vector<Status> run(Env& e, const std::vector<Action>& acts) {
  std::vector<Status> out;
  for (Action a : acts) out.push_back(e.step(a).status);
  return out;
}

using A = Action;
constexpr Status C = Status::Continue, S = Status::Success, F = Status::Failure;

const std::string kBallsAndDoor =
    R"({"x": 3, "y": 2, "type": "ball", "color": "red"},
       {"x": 5, "y": 5, "type": "key", "color": "green"},
       {"x": 7, "y": 3, "type": "door", "color": "yellow", "state": "closed"})";

}  // namespace

TEST(Surface, LeafAndCompositionStrings) {
  Scene sc = load(kBallsAndDoor + R"(, {"x": 2, "y": 5, "type": "box", "color": "blue"})", 3, 3, 0);
  const Env& e = sc.env;
  ObjDesc red_ball(Type::Ball, Color::Red), green_key(Type::Key, Color::Green);
  ObjDesc door(Type::Door, Color::Yellow), box(Type::Box, Color::Blue);
  EXPECT_EQ(Instr::go_to(red_ball).surface(e), "go to the red ball");
  EXPECT_EQ(Instr::pickup(green_key).surface(e), "pick up the green key");
  EXPECT_EQ(Instr::open(door).surface(e), "open the yellow door");
  EXPECT_EQ(Instr::open_box(box).surface(e), "open the blue box");
  EXPECT_EQ(Instr::pass(door).surface(e), "pass the yellow door");
  EXPECT_EQ(Instr::put_next(red_ball, box).surface(e), "put the red ball next to the blue box");
  EXPECT_EQ(Instr::drop_next(ObjDesc(Type::Ball, Color::Purple), green_key).surface(e),
            "drop the purple ball next to the green key");
  EXPECT_EQ(Instr::drop_next(std::nullopt, green_key).surface(e), "drop next to the green key");
  EXPECT_EQ(Instr::drop_not_next(ObjDesc(Type::Ball, Color::Grey), door).surface(e),
            "drop the grey ball not next to the yellow door");
  EXPECT_EQ(Instr::drop_nothing(ObjDesc(Type::Key, Color::Red)).surface(e), "drop the red key");
  EXPECT_EQ(Instr::before(Instr::go_to(door), Instr::pickup(green_key)).surface(e),
            "go to the yellow door, then pick up the green key");
  EXPECT_EQ(Instr::after(Instr::go_to(door), Instr::pickup(green_key)).surface(e),
            "go to the yellow door after you pick up the green key");
  EXPECT_EQ(Instr::and_(Instr::go_to(door), Instr::pickup(green_key)).surface(e),
            "go to the yellow door and pick up the green key");
  // Location suffixes (agent at (3,3) facing east: the ball at (3,2) is on the left).
  EXPECT_EQ(Instr::go_to(ObjDesc(Type::Ball, Color::Red, Loc::Left)).surface(e),
            "go to the red ball on your left");
  EXPECT_EQ(Instr::go_to(ObjDesc(Type::Key, Color::Green, Loc::Front)).surface(e),
            "go to the green key in front of you");
  EXPECT_THROW(Instr::go_to(ObjDesc(Type::Ball, Color::Red, Loc::Right)).surface(e),
               std::invalid_argument);
  // No match at all is an error.
  EXPECT_THROW(Instr::go_to(ObjDesc(Type::Ball, Color::Grey)).surface(e), std::invalid_argument);
}

TEST(Surface, ArticleCountsHiddenObjects) {
  Scene sc = load(R"({"x": 3, "y": 2, "type": "ball", "color": "red"},
                     {"x": 2, "y": 5, "type": "box", "color": "blue",
                      "contains": {"type": "ball", "color": "red"}})",
                  3, 3, 0);
  EXPECT_EQ(Instr::pickup(ObjDesc(Type::Ball, Color::Red)).surface(sc.env), "pick up a red ball");
}

TEST(ObjDescTest, WildcardsMatchNothingAndHiddenHaveNoPosition) {
  Scene sc = load(R"({"x": 2, "y": 5, "type": "box", "color": "blue",
                      "contains": {"type": "ball", "color": "red"}})",
                  3, 3, 0);
  ObjDesc any(Type::Ball, std::nullopt);
  any.find_matching(sc.env);
  EXPECT_TRUE(any.obj_set.empty());
  ObjDesc hidden(Type::Ball, Color::Red);
  hidden.find_matching(sc.env);
  ASSERT_EQ(hidden.obj_set.size(), 1u);
  EXPECT_TRUE(hidden.obj_poss.empty());
  ObjDesc box(Type::Box, Color::Blue);
  box.find_matching(sc.env);
  ASSERT_EQ(box.obj_poss.size(), 1u);
  EXPECT_EQ(box.obj_poss[0], (Vec2{2, 5}));
}

TEST(Verify, GoToOnlyAfterMovesAndTurns) {
  Scene sc =
      load(kBallsAndDoor, 3, 3, 0, mission("go to the red ball", leaf("goto", obj("ball", "red"))));
  Env e = sc.env;
  EXPECT_EQ(run(e, {A::Toggle, A::Left}), (std::vector<Status>{C, S}));
  // Already facing it: pickup/toggle/done do not count, a turn away and back does.
  Env f = sc.env;
  f.set_agent({3, 3}, 3);
  EXPECT_EQ(run(f, {A::Toggle, A::Done, A::Drop, A::Right, A::Left}),
            (std::vector<Status>{C, C, C, C, S}));
}

TEST(Verify, GoToDoorFacesTheDoorCell) {
  Scene sc = load(kBallsAndDoor, 6, 4, 3,
                  mission("go to the yellow door", leaf("goto", obj("door", "yellow"))));
  EXPECT_EQ(run(sc.env, {A::Forward, A::Right}), (std::vector<Status>{C, S}));
}

TEST(Verify, PickupSuccessAndMissionReward) {
  Scene sc = load(kBallsAndDoor, 3, 3, 3,
                  mission("pick up the red ball", leaf("pickup", obj("ball", "red"))));
  StepResult r1 = sc.env.step(A::Left);
  EXPECT_EQ(r1.status, C);
  sc.env.step(A::Right);
  StepResult r = sc.env.step(A::Pickup);
  EXPECT_EQ(r.status, S);
  EXPECT_TRUE(r.terminated);
  EXPECT_EQ(format_reward(r.reward), format_reward(success_reward(3, 128)));
  EXPECT_EQ(format_reward(r.reward), "0.97890624999999998");
}

TEST(Verify, PickupWrongObjectStrictFails) {
  Scene sc = load(kBallsAndDoor, 5, 4, 1,
                  mission("pick up the red ball",
                          R"({"kind": "pickup", "obj": {"type": "ball", "color": "red"},
                              "strict": true})"));
  EXPECT_EQ(run(sc.env, {A::Pickup}), (std::vector<Status>{F}));
  Scene lax = load(kBallsAndDoor, 5, 4, 1,
                   mission("pick up the red ball", leaf("pickup", obj("ball", "red"))));
  EXPECT_EQ(run(lax.env, {A::Pickup}), (std::vector<Status>{C}));
}

TEST(Verify, PickupHiddenObjectAfterOpeningItsBox) {
  Scene sc = load(R"({"x": 4, "y": 3, "type": "box", "color": "blue",
                      "contains": {"type": "ball", "color": "red"}})",
                  3, 3, 0, mission("pick up the red ball", leaf("pickup", obj("ball", "red"))));
  EXPECT_EQ(run(sc.env, {A::Pickup}), (std::vector<Status>{C}));  // picks the box up
  sc.env.step(A::Drop);
  EXPECT_EQ(run(sc.env, {A::Toggle, A::Pickup}), (std::vector<Status>{C, S}));
}

TEST(Verify, OpenDoorClosedLockedAndAlreadyOpen) {
  Scene sc = load(kBallsAndDoor, 6, 3, 0,
                  mission("open the yellow door", leaf("open", obj("door", "yellow"))));
  EXPECT_EQ(run(sc.env, {A::Toggle}), (std::vector<Status>{S}));
  Scene open = load(R"({"x": 7, "y": 3, "type": "door", "color": "yellow", "state": "open"})", 6, 3,
                    0, mission("open the yellow door", leaf("open", obj("door", "yellow"))));
  EXPECT_EQ(run(open.env, {A::Toggle, A::Toggle}), (std::vector<Status>{C, S}));
  Scene locked = load(R"({"x": 7, "y": 3, "type": "door", "color": "yellow", "state": "locked"})",
                      6, 3, 0, mission("open the yellow door", leaf("open", obj("door", "yellow"))),
                      R"({"type": "key", "color": "yellow"})");
  EXPECT_EQ(run(locked.env, {A::Toggle}), (std::vector<Status>{S}));
}

TEST(Verify, OpenBox) {
  Scene sc = load(R"({"x": 4, "y": 3, "type": "box", "color": "green"},
                     {"x": 3, "y": 2, "type": "box", "color": "blue"})",
                  3, 3, 0, mission("open the green box", leaf("open_box", obj("box", "green"))));
  Env strict_env = sc.env;
  Env e = sc.env;
  e.step(A::Left);
  EXPECT_EQ(run(e, {A::Toggle, A::Right, A::Toggle}), (std::vector<Status>{C, C, S}));
  EXPECT_EQ(e.cell(4, 3), kNoObj);
}

TEST(Verify, PassDoorThreeForwards) {
  const std::string door = R"({"x": 7, "y": 3, "type": "door", "color": "red", "state": "open"})";
  Scene sc = load(door, 5, 3, 0, mission("pass the red door", leaf("pass", obj("door", "red"))));
  EXPECT_EQ(run(sc.env, {A::Forward, A::Forward, A::Forward}), (std::vector<Status>{C, C, S}));
  EXPECT_EQ(sc.env.agent_pos(), (Vec2{8, 3}));
}

TEST(Verify, PassDoorBlockedBeyondThenSidestep) {
  const std::string objs = R"({"x": 7, "y": 3, "type": "door", "color": "red", "state": "open"},
                              {"x": 9, "y": 3, "type": "ball", "color": "blue"})";
  Scene sc = load(objs, 5, 3, 0, mission("pass the red door", leaf("pass", obj("door", "red"))));
  EXPECT_EQ(run(sc.env, {A::Forward, A::Forward, A::Forward}), (std::vector<Status>{C, C, C}));
  // Still "inside": left, forward, right, forward succeeds with an empty cell ahead.
  EXPECT_EQ(run(sc.env, {A::Left, A::Forward, A::Right, A::Forward}),
            (std::vector<Status>{C, C, C, S}));
}

TEST(Verify, PassDoorWalkingBackDisarms) {
  const std::string door = R"({"x": 7, "y": 3, "type": "door", "color": "red", "state": "open"})";
  Scene sc = load(door, 6, 3, 0, mission("pass the red door", leaf("pass", obj("door", "red"))));
  // Reset while facing the open door arms it; step in, turn around, walk back out.
  EXPECT_EQ(run(sc.env, {A::Forward, A::Left, A::Left, A::Forward, A::Forward}),
            (std::vector<Status>{C, C, C, C, C}));
}

TEST(Verify, PassDoorQuirkClosedDoorAtReset) {
  // docs/design/environment.md §9.3.9: reset facing a closed door, a blocked forward arms
  // "inside"; toggle it open and step forward: success while standing in the doorway.
  const std::string door = R"({"x": 7, "y": 3, "type": "door", "color": "red", "state": "closed"})";
  Scene sc = load(door, 6, 3, 0, mission("pass the red door", leaf("pass", obj("door", "red"))));
  EXPECT_EQ(run(sc.env, {A::Forward, A::Toggle, A::Forward}), (std::vector<Status>{C, C, S}));
  EXPECT_EQ(sc.env.agent_pos(), (Vec2{7, 3}));
}

TEST(Verify, PutNext) {
  Scene sc = load(R"({"x": 4, "y": 3, "type": "ball", "color": "red"},
                     {"x": 4, "y": 5, "type": "box", "color": "blue"})",
                  3, 3, 0,
                  mission("put the red ball next to the blue box",
                          R"({"kind": "put_next", "move": {"type": "ball", "color": "red"},
                              "fixed": {"type": "box", "color": "blue"}})"));
  Env far = sc.env;
  // Pick up, turn right (face (3,4)), drop: (3,4) is not adjacent to (4,5).
  EXPECT_EQ(run(far, {A::Pickup, A::Right, A::Drop}), (std::vector<Status>{C, C, C}));
  // Pick up, step forward to (4,3), face south: drop at (4,4) next to the box.
  EXPECT_EQ(run(sc.env, {A::Pickup, A::Forward, A::Right, A::Drop}),
            (std::vector<Status>{C, C, C, S}));
}

TEST(Verify, DropNextOnStepOneAndDesignatedObjectOnly) {
  const std::string objs = R"({"x": 5, "y": 3, "type": "key", "color": "green"})";
  const std::string m =
      mission("drop the red ball next to the green key",
              R"({"kind": "drop_next", "carried": {"type": "ball", "color": "red"},
                                    "fixed": {"type": "key", "color": "green"}})");
  Scene sc = load(objs, 3, 3, 0, m, R"({"type": "ball", "color": "red"})");
  StepResult r = sc.env.step(A::Drop);  // drops at (4,3), next to the key
  EXPECT_EQ(r.status, S);
  EXPECT_EQ(format_reward(r.reward), format_reward(success_reward(1, 128)));
  // Drop elsewhere first, pick it up again and drop next to the key: still the designated one.
  Scene again = load(objs, 3, 3, 2, m, R"({"type": "ball", "color": "red"})");
  EXPECT_EQ(run(again.env, {A::Drop, A::Pickup, A::Left, A::Left, A::Drop}),
            (std::vector<Status>{C, C, C, C, S}));
}

TEST(Verify, DropNextCountsAdjacentDoorAndIgnoresOtherObjects) {
  const std::string objs = R"({"x": 7, "y": 3, "type": "door", "color": "red", "state": "closed"},
                              {"x": 5, "y": 4, "type": "ball", "color": "blue"})";
  Instr in = Instr::drop_next(std::nullopt, ObjDesc(Type::Door, Color::Red));
  // Carrying nothing at reset: picking something up and dropping it never counts.
  Scene nothing = load(objs, 5, 3, 1);
  in.reset(nothing.env);
  nothing.env.step(A::Pickup);
  EXPECT_EQ(in.verify(nothing.env, A::Pickup), C);
  nothing.env.step(A::Left);
  EXPECT_EQ(in.verify(nothing.env, A::Left), C);
  nothing.env.step(A::Drop);  // drops at (6,3), beside the door
  EXPECT_EQ(in.verify(nothing.env, A::Drop), C);
  // Carrying at reset: drop beside the door succeeds.
  Scene carrying = load(objs, 5, 3, 0, "null", R"({"type": "ball", "color": "red"})");
  in.reset(carrying.env);
  carrying.env.step(A::Drop);
  EXPECT_EQ(in.verify(carrying.env, A::Drop), S);
}

TEST(Verify, DropNotNextAndDropNothing) {
  const std::string objs = R"({"x": 5, "y": 3, "type": "key", "color": "green"})";
  Scene a = load(objs, 3, 3, 0,
                 mission("drop the red ball not next to the green key",
                         R"({"kind": "drop_not_next", "carried": {"type": "ball", "color": "red"},
                                            "fixed": {"type": "key", "color": "green"}})"),
                 R"({"type": "ball", "color": "red"})");
  Env a2 = a.env;
  EXPECT_EQ(run(a.env, {A::Drop}), (std::vector<Status>{C}));  // (4,3) is next to the key
  a2.set_agent({3, 3}, 2);
  EXPECT_EQ(run(a2, {A::Drop}), (std::vector<Status>{S}));  // (2,3)
  const std::string dn = mission("drop the red ball", leaf("drop_nothing", obj("ball", "red")));
  Scene b = load(objs, 3, 3, 0, dn, R"({"type": "ball", "color": "red"})");
  EXPECT_EQ(run(b.env, {A::Drop}), (std::vector<Status>{C}));  // key beside (4,3)
  Scene c = load(objs, 2, 1, 2, dn, R"({"type": "ball", "color": "red"})");
  EXPECT_EQ(run(c.env, {A::Drop}), (std::vector<Status>{S}));  // (1,1): walls only beside
}

TEST(Verify, PositionRefreshAfterGridChange) {
  Scene sc = load(R"({"x": 4, "y": 3, "type": "ball", "color": "red"})", 3, 3, 0,
                  mission("go to the red ball", leaf("goto", obj("ball", "red"))));
  // Pick it up, drop it at (3,4); facing the old cell no longer succeeds, the new one does.
  EXPECT_EQ(run(sc.env, {A::Pickup, A::Right, A::Drop, A::Left, A::Right}),
            (std::vector<Status>{C, C, C, C, S}));
}

TEST(Verify, BeforeCanFinishBothOnOneStep) {
  const std::string objs = R"({"x": 3, "y": 2, "type": "ball", "color": "red"},
                              {"x": 2, "y": 3, "type": "key", "color": "blue"})";
  const std::string in = R"({"kind": "before",
      "a": {"kind": "goto", "obj": {"type": "ball", "color": "red"}},
      "b": {"kind": "goto", "obj": {"type": "ball", "color": "red"}}})";
  Scene sc = load(objs, 3, 3, 0, mission("go to the red ball, then go to the red ball", in));
  EXPECT_EQ(run(sc.env, {A::Left}), (std::vector<Status>{S}));
}

TEST(Verify, BeforeOrderAndStrictFailure) {
  const std::string objs = R"({"x": 3, "y": 2, "type": "ball", "color": "red"},
                              {"x": 2, "y": 3, "type": "key", "color": "blue"})";
  const std::string in = R"({"kind": "before",
      "a": {"kind": "goto", "obj": {"type": "ball", "color": "red"}},
      "b": {"kind": "goto", "obj": {"type": "key", "color": "blue"}}})";
  const std::string text = "go to the red ball, then go to the blue key";
  // a (ball) then b (key): both in order.
  Scene lax = load(objs, 3, 3, 0, mission(text, in));
  EXPECT_EQ(run(lax.env, {A::Left, A::Left}), (std::vector<Status>{C, S}));
  // Facing the key before the ball does not count; ball, then key again does.
  Scene seq = load(objs, 3, 3, 1, mission(text, in));
  EXPECT_EQ(run(seq.env, {A::Right, A::Right, A::Left}), (std::vector<Status>{C, C, S}));
  Scene strict = load(objs, 3, 3, 1, mission(text, in, true));
  EXPECT_EQ(run(strict.env, {A::Right}), (std::vector<Status>{F}));
}

TEST(Verify, AfterAndAnd) {
  const std::string objs = R"({"x": 3, "y": 2, "type": "ball", "color": "red"},
                              {"x": 2, "y": 3, "type": "key", "color": "blue"})";
  const std::string after = R"({"kind": "after",
      "a": {"kind": "goto", "obj": {"type": "ball", "color": "red"}},
      "b": {"kind": "goto", "obj": {"type": "key", "color": "blue"}}})";
  Scene af = load(objs, 3, 3, 0, mission("go to the red ball after you go to the blue key", after));
  // Facing the ball first does not finish; the key then the ball does.
  EXPECT_EQ(run(af.env, {A::Left, A::Left, A::Right}), (std::vector<Status>{C, C, S}));
  const std::string conj = R"({"kind": "and",
      "a": {"kind": "goto", "obj": {"type": "ball", "color": "red"}},
      "b": {"kind": "goto", "obj": {"type": "key", "color": "blue"}}})";
  Scene an = load(objs, 3, 3, 0, mission("go to the red ball and go to the blue key", conj));
  EXPECT_EQ(run(an.env, {A::Left, A::Left}), (std::vector<Status>{C, S}));
}

TEST(Instr, NumNavsAndValidation) {
  Scene sc = load(R"({"x": 4, "y": 3, "type": "ball", "color": "red"},
                     {"x": 4, "y": 4, "type": "box", "color": "blue"})",
                  3, 3, 0);
  Instr put = Instr::put_next(ObjDesc(Type::Ball, Color::Red), ObjDesc(Type::Box, Color::Blue));
  EXPECT_EQ(put.num_navs(), 2);
  EXPECT_EQ(Instr::before(put, Instr::go_to(ObjDesc(Type::Box, Color::Blue))).num_navs(), 3);
  put.reset(sc.env);
  EXPECT_FALSE(put.valid_for_generation(sc.env));  // already adjacent
  Instr self = Instr::put_next(ObjDesc(Type::Ball, Color::Red), ObjDesc(Type::Ball, Color::Red));
  self.reset(sc.env);
  EXPECT_FALSE(self.valid_for_generation(sc.env));
  Instr fine = Instr::put_next(ObjDesc(Type::Box, Color::Blue), ObjDesc(Type::Ball, Color::Red));
  Scene apart = load(R"({"x": 4, "y": 3, "type": "ball", "color": "red"},
                       {"x": 2, "y": 5, "type": "box", "color": "blue"})",
                     3, 3, 0);
  fine.reset(apart.env);
  EXPECT_TRUE(fine.valid_for_generation(apart.env));
}

TEST(Verify, DoneActionMode) {
  Scene sc = load(kBallsAndDoor, 3, 3, 0);
  Instr in = Instr::go_to(ObjDesc(Type::Ball, Color::Red));
  in.set_done_actions(true);
  in.reset(sc.env);
  sc.env.step(A::Left);  // facing the ball: success is only reported on done
  EXPECT_EQ(in.verify(sc.env, A::Left), C);
  sc.env.step(A::Done);
  EXPECT_EQ(in.verify(sc.env, A::Done), S);
  Instr early = Instr::go_to(ObjDesc(Type::Ball, Color::Red));
  early.set_done_actions(true);
  Scene other = load(kBallsAndDoor, 3, 3, 0);
  early.reset(other.env);
  other.env.step(A::Done);
  EXPECT_EQ(early.verify(other.env, A::Done), F);
}
