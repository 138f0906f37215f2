// Subgoal vocabularies (docs/design/environment.md §8.5), the Psi oracle and the DropNextTo text
// rewrite (§8.6).
#include <gtest/gtest.h>

#include "test_scenes.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/subgoals.h"

using namespace vlmhrl::env;
using vlmhrl::env::testing::load;

TEST(Vocabulary, SixSkillOrderAndTexts) {
  const auto& v = six_skill_vocabulary();
  ASSERT_EQ(v.size(), 84u);
  const std::vector<std::pair<int, std::string>> spots = {
      {0, "open the blue door"},         {5, "open the yellow door"},
      {6, "pass the blue door"},         {11, "pass the yellow door"},
      {12, "open the blue box"},         {17, "open the yellow box"},
      {18, "pick up the blue box"},      {24, "pick up the blue ball"},
      {28, "pick up the red ball"},      {30, "pick up the blue key"},
      {35, "pick up the yellow key"},    {36, "go to the blue box"},
      {42, "go to the blue ball"},       {48, "go to the blue key"},
      {54, "go to the blue door"},       {59, "go to the yellow door"},
      {60, "drop next to the blue box"}, {83, "drop next to the yellow door"}};
  for (const auto& [i, t] : spots) EXPECT_EQ(v[size_t(i)].text, t) << i;
  for (size_t i = 0; i < v.size(); ++i) EXPECT_EQ(v[i].id, int(i));
  EXPECT_EQ(v[0].skill, Skill::OpenDoor);
  EXPECT_EQ(v[6].skill, Skill::PassDoor);
  EXPECT_EQ(v[12].skill, Skill::OpenBox);
  EXPECT_EQ(v[18].skill, Skill::Pickup);
  EXPECT_EQ(v[36].skill, Skill::GoTo);
  EXPECT_EQ(v[60].skill, Skill::DropNextTo);
}

TEST(Vocabulary, SevenSkillExtendsSixSkill) {
  const auto& v6 = six_skill_vocabulary();
  const auto& v7 = seven_skill_vocabulary();
  ASSERT_EQ(v7.size(), 102u);
  for (size_t i = 0; i < v6.size(); ++i) EXPECT_EQ(v7[i].text, v6[i].text);
  EXPECT_EQ(v7[84].text, "drop the blue box");
  EXPECT_EQ(v7[90].text, "drop the blue ball");
  EXPECT_EQ(v7[101].text, "drop the yellow key");
  EXPECT_EQ(v7[101].skill, Skill::DropNextNothing);
  EXPECT_EQ(skill_name(Skill::DropNextNothing), "DropNextNothing");
  EXPECT_EQ(parse_skill("GoTo"), Skill::GoTo);
}

TEST(Oracle, DiscoverHiddenSequence) {
  Scene sc = load(R"({"x": 4, "y": 3, "type": "box", "color": "blue",
                      "contains": {"type": "ball", "color": "red"}},
                     {"x": 2, "y": 2, "type": "ball", "color": "green"})",
                  3, 3, 0);
  Env& e = sc.env;
  const auto& sgs = make_level("DiscoverHiddenBallBlueBoxR2")->subgoals();
  SubgoalOracle psi;
  psi.select(sgs[0], e);  // open the blue box
  EXPECT_EQ(psi.text(), "open the blue box");
  e.step(Action::Left);
  EXPECT_EQ(psi.status(e, Action::Left), Status::Continue);
  e.step(Action::Right);
  EXPECT_EQ(psi.status(e, Action::Right), Status::Continue);
  e.step(Action::Toggle);
  EXPECT_EQ(psi.status(e, Action::Toggle), Status::Success);
  psi.select(sgs[2], e);  // pick up the red ball (revealed)
  e.step(Action::Pickup);
  EXPECT_EQ(psi.status(e, Action::Pickup), Status::Success);
  // Selecting while carrying: pick up never succeeds until the hand is emptied first.
  psi.select(sgs[1], e);
  EXPECT_EQ(psi.subgoal().text, "pick up the green ball");
}

TEST(Oracle, DropNextToRewriteAndDesignation) {
  const std::string objs = R"({"x": 5, "y": 3, "type": "box", "color": "blue"})";
  const auto& sgs = make_level("MoveToNeighborClosedRoomR2")->subgoals();
  const Subgoal& drop = sgs[4];
  Scene empty = load(objs, 3, 3, 0);
  EXPECT_EQ(subgoal_runtime_text(drop, empty.env), "drop next to the blue box");
  Scene carrying = load(objs, 3, 3, 0, "null", R"({"type": "ball", "color": "green"})");
  SubgoalOracle psi;
  psi.select(drop, carrying.env);
  EXPECT_EQ(psi.text(), "drop the green ball next to the blue box");
  carrying.env.step(Action::Drop);  // (4,3), next to the box
  EXPECT_EQ(psi.status(carrying.env, Action::Drop), Status::Success);
  // Selected with empty hands: never succeeds.
  Scene later = load(objs + R"(, {"x": 3, "y": 2, "type": "ball", "color": "red"})", 3, 3, 3);
  psi.select(drop, later.env);
  later.env.step(Action::Pickup);
  EXPECT_EQ(psi.status(later.env, Action::Pickup), Status::Continue);
  later.env.step(Action::Right);
  psi.status(later.env, Action::Right);
  later.env.step(Action::Drop);
  EXPECT_EQ(psi.status(later.env, Action::Drop), Status::Continue);
}

// The DropNextTo phrase from the carried object, from the agent's view (the carried object in
// the agent's cell) and back to its vocabulary subgoal, for every DropNextTo subgoal and every
// carriable object.
TEST(SubgoalText, TheDropNextToPhraseIsMadeAndReadBackHere) {
  const auto& sgs = make_level("MoveToNeighborClosedRoomR2")->subgoals();
  const Subgoal& drop = sgs[4];
  EXPECT_EQ(subgoal_text_carrying(drop, Type::Ball, Color::Red),
            "drop the red ball next to the blue box");
  EXPECT_EQ(subgoal_text_carrying(sgs[0], Type::Ball, Color::Red), sgs[0].text);
  uint8_t view[kObsSize] = {};
  EXPECT_EQ(subgoal_text_in_view(drop, view), "drop next to the blue box");  // nothing carried
  const int cell = (kAgentViewX * kViewSize + kAgentViewY) * 3;
  view[cell] = static_cast<uint8_t>(Type::Key);
  view[cell + 1] = static_cast<uint8_t>(Color::Purple);
  EXPECT_EQ(subgoal_text_in_view(drop, view), "drop the purple key next to the blue box");
  view[cell] = static_cast<uint8_t>(Type::Wall);  // not carriable
  EXPECT_EQ(subgoal_text_in_view(drop, view), "drop next to the blue box");
  int read_back = 0;
  for (const Subgoal& sg : six_skill_vocabulary()) {
    ASSERT_TRUE(subgoal_of_text(sg.text));
    EXPECT_EQ(subgoal_of_text(sg.text)->id, sg.id);
    if (sg.skill != Skill::DropNextTo) continue;
    for (Type t : {Type::Key, Type::Ball, Type::Box}) {
      for (int c = 0; c < kNumColors; ++c) {
        const auto named = subgoal_of_text(subgoal_text_carrying(sg, t, static_cast<Color>(c)));
        ASSERT_TRUE(named);
        EXPECT_EQ(named->text, sg.text);
        ++read_back;
      }
    }
  }
  EXPECT_GT(read_back, 0);
  EXPECT_FALSE(subgoal_of_text("fly to the moon"));
  EXPECT_FALSE(subgoal_of_text("drop the red ball next to the moon"));
}

TEST(Oracle, DropNothingDesignatesWhateverIsCarried) {
  const auto& v7 = seven_skill_vocabulary();
  const Subgoal* red_ball = nullptr;
  const Subgoal* blue_key = nullptr;
  for (const Subgoal& s : v7) {
    if (s.text == "drop the red ball") red_ball = &s;
    if (s.text == "drop the blue key") blue_key = &s;
  }
  ASSERT_TRUE(red_ball && blue_key);
  Scene a = load("", 3, 3, 0, "null", R"({"type": "ball", "color": "red"})");
  Env b = a.env;
  SubgoalOracle psi;
  psi.select(*red_ball, a.env);
  a.env.step(Action::Drop);
  EXPECT_EQ(psi.status(a.env, Action::Drop), Status::Success);
  // As in the authors' agent: the carried object is designated even when it is not the named
  // one; the drop site decides.
  psi.select(*blue_key, b);
  b.step(Action::Drop);
  EXPECT_EQ(psi.status(b, Action::Drop), Status::Success);
  // A drop beside another object does not succeed.
  Scene c = load(R"({"x": 5, "y": 3, "type": "key", "color": "green"})", 3, 3, 0, "null",
                 R"({"type": "ball", "color": "red"})");
  psi.select(*red_ball, c.env);
  c.env.step(Action::Drop);
  EXPECT_EQ(psi.status(c.env, Action::Drop), Status::Continue);
}

TEST(Oracle, InactiveUntilSelected) {
  Scene a = load("", 3, 3, 0);
  SubgoalOracle psi;
  EXPECT_FALSE(psi.active());
  EXPECT_EQ(psi.status(a.env, Action::Left), Status::Continue);
}
