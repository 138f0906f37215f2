// The expert planner: mission success on every registered level, subgoal solving for every
// skill, advice from states another agent left behind, and the hard cases (pass-door
// sidestep, blocked exits, hidden targets, locked doors, blockers).
#include <gtest/gtest.h>

#include <cstdint>
#include <map>
#include <string>

#include "test_scenes.h"
#include "vlmhrl/env/expert.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/rng.h"
#include "vlmhrl/env/scene.h"
#include "vlmhrl/env/subgoals.h"

namespace vlmhrl::env {
namespace {

constexpr int kSeeds = 200;

TEST(Expert, SolvesEveryRegisteredLevel) {
  ASSERT_EQ(level_registry().size(), 9u);
  for (const LevelEntry& entry : level_registry()) {
    const auto level = entry.make();
    Expert expert;
    Env env;
    int successes = 0;
    for (int seed = 0; seed < kSeeds; ++seed) {
      level->reset(env, 7000 + seed);
      const ExpertRun run = run_expert_episode(env, expert);
      if (run.success) {
        ++successes;
        EXPECT_GT(run.episode_return, 0.0);
        EXPECT_EQ(run.steps, env.step_count());
      }
    }
    EXPECT_GE(successes, kSeeds * 99 / 100) << entry.name;
  }
}

TEST(Expert, EpisodesAreShortAndDeterministic) {
  for (const LevelEntry& entry : level_registry()) {
    const auto level = entry.make();
    Expert a, b;
    Env e1, e2;
    level->reset(e1, 11);
    level->reset(e2, 11);
    const ExpertRun r1 = run_expert_episode(e1, a);
    const ExpertRun r2 = run_expert_episode(e2, b);
    EXPECT_EQ(r1.actions, r2.actions) << entry.name;
    // Two rooms of 6x6: no sensible plan needs more than a third of the 128 steps.
    EXPECT_LT(r1.steps, 45) << entry.name;
  }
}

// Whether the subgoal can be achieved at all from this state (the harness skips the rest).
bool applicable(const Subgoal& sg, const Instr& instr, const Env& env) {
  const InstrNode& n = instr.root();
  switch (sg.skill) {
    case Skill::DropNextTo:
      return env.carrying() != kNoObj && !n.fixed.obj_poss.empty();
    case Skill::DropNextNothing:
      return env.carrying() != kNoObj && env.object(env.carrying()).type == sg.type &&
             env.object(env.carrying()).color == sg.color;
    case Skill::GoTo:
      return !n.desc.obj_poss.empty();  // subgoal positions are not refreshed
    default:
      return !n.desc.obj_set.empty();
  }
}

// Runs every applicable subgoal of the 102-entry vocabulary from each state and returns
// (successes, attempts) per skill.
std::map<Skill, std::pair<int, int>> sweep_subgoals(int seeds, int random_prefix,
                                                    std::uint64_t seed0) {
  std::map<Skill, std::pair<int, int>> out;
  Rng rng(seed0);
  for (const LevelEntry& entry : level_registry()) {
    const auto level = entry.make();
    Expert expert;
    for (int s = 0; s < seeds; ++s) {
      Env base;
      level->reset(base, seed0 + s);
      const int k = random_prefix ? static_cast<int>(rng.below(random_prefix + 1)) : 0;
      for (int i = 0; i < k; ++i)
        if (base.step(static_cast<Action>(rng.below(6))).done()) break;
      base.clear_mission();  // only the subgoal counts
      base.set_step_count(0);
      base.set_max_steps(1000);
      for (const Subgoal& sg : seven_skill_vocabulary()) {
        Env env = base;
        SubgoalOracle oracle;
        oracle.select(sg, env);
        Instr instr = oracle.instr();
        if (!applicable(sg, instr, env)) continue;
        const ExpertRun run = run_expert_subgoal(env, instr, expert, 64);
        auto& [ok, total] = out[sg.skill];
        ok += run.success ? 1 : 0;
        ++total;
      }
    }
  }
  return out;
}

TEST(Expert, SolvesEverySubgoalKindFromGeneratedStates) {
  const auto stats = sweep_subgoals(12, 0, 500);
  for (Skill s : {Skill::OpenDoor, Skill::PassDoor, Skill::OpenBox, Skill::Pickup, Skill::GoTo,
                  Skill::DropNextTo}) {
    ASSERT_TRUE(stats.count(s)) << skill_name(s);
    const auto [ok, total] = stats.at(s);
    EXPECT_GT(total, 10) << skill_name(s);
    EXPECT_GE(ok * 100, total * 99) << skill_name(s) << ": " << ok << "/" << total;
  }
}

TEST(Expert, SolvesSubgoalsFromStatesAnotherAgentLeft) {
  // 0..40 random actions first (objects moved, boxes opened, doors toggled).
  const auto stats = sweep_subgoals(12, 40, 900);
  int ok_all = 0, total_all = 0;
  for (const auto& [skill, counts] : stats) {
    EXPECT_GE(counts.first * 100, counts.second * 97)
        << skill_name(skill) << ": " << counts.first << "/" << counts.second;
    ok_all += counts.first;
    total_all += counts.second;
  }
  EXPECT_GE(ok_all * 100, total_all * 99);
  ASSERT_TRUE(stats.count(Skill::DropNextNothing));  // some prefixes leave something carried
}

TEST(Expert, AdvisesMissionsFromOffPolicyStates) {
  // A different agent acted first; the expert takes over. Failures are allowed only where
  // the expert reports the goal impossible (e.g. the target box was opened and is gone).
  Rng rng(4242);
  for (const LevelEntry& entry : level_registry()) {
    const auto level = entry.make();
    Expert expert;
    int attempts = 0, unexplained = 0;
    for (int seed = 0; seed < 100; ++seed) {
      Env env;
      level->reset(env, 3000 + seed);
      const int k = static_cast<int>(rng.below(41));
      bool ended = false;
      for (int i = 0; i < k && !ended; ++i)
        ended = env.step(static_cast<Action>(rng.below(6))).done();
      if (ended) continue;
      ++attempts;
      bool gave_up = false, success = false;
      for (;;) {
        const Action a = expert.act(env);
        gave_up = gave_up || !expert.solvable();
        const StepResult r = env.step(a);
        if (r.terminated && r.status == Status::Success) success = true;
        if (r.done()) break;
      }
      if (!success && !gave_up) ++unexplained;
    }
    EXPECT_GT(attempts, 50) << entry.name;
    EXPECT_LE(unexplained * 100, attempts) << entry.name;
  }
}

TEST(Expert, TestingLevelDemosChainTheLevelSubgoals) {
  // The demonstrations of docs/design/environment.md §7: the level's own subgoals in order, each
  // solved by the expert, end with the mission's success.
  for (int seed = 0; seed < 50; ++seed) {
    for (const char* name : {"DiscoverHiddenBallBlueBoxR2", "GoToBallNeighborOpenRoomR2",
                             "MoveToNeighborClosedRoomR2"}) {
      const auto level = make_level(name);
      Env env;
      level->reset(env, 100 + seed);
      const InstrNode& m = env.mission_instr().root();
      const std::string target = std::string(color_name(*m.desc.color)) + " ball";
      std::vector<std::string> plan;
      if (std::string(name) == "DiscoverHiddenBallBlueBoxR2") {
        plan = {"open the blue box", "pick up the " + target};
      } else if (std::string(name) == "GoToBallNeighborOpenRoomR2") {
        std::string door;
        for (const Object& o : env.objects())
          if (o.type == Type::Door) door = std::string(color_name(o.color));
        plan = {"pass the " + door + " door", "go to the " + target};
      } else {
        plan = {"pick up the " + target, "open the yellow door", "pass the yellow door",
                "drop next to the blue box"};
      }
      bool mission_done = false;
      for (const std::string& text : plan) {
        const Subgoal* sg = nullptr;
        for (const Subgoal& s : level->subgoals())
          if (s.text == text) sg = &s;
        ASSERT_NE(sg, nullptr) << name << ": no subgoal '" << text << "'";
        SubgoalOracle oracle;
        oracle.select(*sg, env);
        Status st = Status::Continue;
        for (int t = 0; t < 24 && st != Status::Success; ++t) {
          const Action a = Expert().act(env, oracle);
          const StepResult r = env.step(a);
          st = oracle.status(env, a);
          mission_done = mission_done || (r.terminated && r.status == Status::Success);
        }
        EXPECT_EQ(st, Status::Success) << name << " seed " << seed << ": " << text;
      }
      EXPECT_TRUE(mission_done) << name << " seed " << seed;
    }
  }
}

// ---- explicit scenes ------------------------------------------------------------------

Scene scene(const std::string& objects, int ax, int ay, int dir, const std::string& mission,
            const std::string& carrying = "null") {
  return testing::load(objects, ax, ay, dir, mission, carrying);
}

ExpertRun solve(Scene& s) {
  Expert expert;
  return run_expert_episode(s.env, expert);
}

TEST(ExpertScenes, PassDoorSidestepsWhenTheCellBeyondIsTaken) {
  // Open door at (7,3); a ball two cells past it, at (9,3): walking straight out does not
  // count, the expert sidesteps so the verifier sees an empty cell ahead.
  Scene s = scene(R"({"x":7,"y":3,"type":"door","color":"red","state":"open"},
                     {"x":9,"y":3,"type":"ball","color":"green"})",
                  3, 3, 0,
                  R"({"text":"pass the red door","instr":{"kind":"pass",
                      "obj":{"type":"door","color":"red"}}})");
  const ExpertRun run = solve(s);
  EXPECT_TRUE(run.success);
  EXPECT_LT(run.steps, 20);
}

TEST(ExpertScenes, PassDoorClearsAnObjectRightBehindTheDoor) {
  // Balls at (8,3) (right behind the door) and (8,2)/(8,4) around it: no sidestep fits,
  // the expert picks up the one in the way.
  Scene s = scene(R"({"x":7,"y":3,"type":"door","color":"red","state":"closed"},
                     {"x":8,"y":3,"type":"ball","color":"green"},
                     {"x":8,"y":2,"type":"ball","color":"blue"},
                     {"x":8,"y":4,"type":"key","color":"blue"})",
                  5, 3, 0,
                  R"({"text":"pass the red door","instr":{"kind":"pass",
                      "obj":{"type":"door","color":"red"}}})");
  const ExpertRun run = solve(s);
  EXPECT_TRUE(run.success);
}

TEST(ExpertScenes, PassDoorArmedOnAClosedDoorAtReset) {
  // Reset while facing the closed door arms the verifier (docs/design/environment.md §9.3.9); the
  // expert still passes.
  Scene s = scene(R"({"x":7,"y":3,"type":"door","color":"red","state":"closed"})", 6, 3, 0,
                  R"({"text":"pass the red door","instr":{"kind":"pass",
                      "obj":{"type":"door","color":"red"}}})");
  const ExpertRun run = solve(s);
  EXPECT_TRUE(run.success);
  EXPECT_LE(run.steps, 4);
}

TEST(ExpertScenes, GoToAHiddenBallOpensItsBox) {
  Scene s = scene(R"({"x":7,"y":3,"type":"door","color":"red","state":"closed"},
                     {"x":2,"y":2,"type":"box","color":"blue",
                      "contains":{"type":"ball","color":"purple"}})",
                  4, 4, 1,
                  R"({"text":"go to the purple ball","instr":{"kind":"goto",
                      "obj":{"type":"ball","color":"purple"}}})");
  const ExpertRun run = solve(s);
  EXPECT_TRUE(run.success);
}

TEST(ExpertScenes, OpensALockedDoorWithAKeyFromABox) {
  // The key is inside a box and the agent carries a ball it must put down first.
  Scene s = scene(R"({"x":7,"y":3,"type":"door","color":"yellow","state":"locked"},
                     {"x":2,"y":5,"type":"box","color":"green",
                      "contains":{"type":"key","color":"yellow"}})",
                  4, 2, 2,
                  R"({"text":"open the yellow door","instr":{"kind":"open",
                      "obj":{"type":"door","color":"yellow"}}})",
                  R"({"type":"ball","color":"red"})");
  const ExpertRun run = solve(s);
  EXPECT_TRUE(run.success);
}

TEST(ExpertScenes, PutNextClearsABlockedDoorway) {
  // The only way to the door is blocked by a box at (6,3); the expert moves it aside,
  // then carries the ball through and puts it next to the key in room 1.
  Scene s = scene(R"({"x":7,"y":3,"type":"door","color":"yellow","state":"closed"},
                     {"x":6,"y":3,"type":"box","color":"grey"},
                     {"x":2,"y":2,"type":"ball","color":"red"},
                     {"x":11,"y":5,"type":"key","color":"blue"})",
                  3, 5, 3,
                  R"({"text":"put the red ball next to the blue key","instr":{"kind":"put_next",
                      "move":{"type":"ball","color":"red"},"fixed":{"type":"key","color":"blue"}}})");
  const ExpertRun run = solve(s);
  EXPECT_TRUE(run.success);
}

TEST(ExpertScenes, DropNextToADoorAndDropNothing) {
  Scene s = scene(R"({"x":7,"y":3,"type":"door","color":"grey","state":"closed"})", 2, 2, 0,
                  R"({"text":"drop the red key next to the grey door","instr":{"kind":"drop_next",
                      "carried":{"type":"key","color":"red"},"fixed":{"type":"door","color":"grey"}}})",
                  R"({"type":"key","color":"red"})");
  EXPECT_TRUE(solve(s).success);
  Scene t = scene(R"({"x":7,"y":3,"type":"door","color":"grey","state":"closed"},
                     {"x":2,"y":3,"type":"ball","color":"green"})",
                  2, 2, 1,
                  R"({"text":"drop the red key","instr":{"kind":"drop_nothing",
                      "obj":{"type":"key","color":"red"}}})",
                  R"({"type":"key","color":"red"})");
  EXPECT_TRUE(solve(t).success);
}

TEST(ExpertScenes, CompositionsAndDropNotNext) {
  Scene before = scene(R"({"x":7,"y":3,"type":"door","color":"red","state":"closed"},
                          {"x":11,"y":5,"type":"key","color":"blue"})",
                       2, 2, 0,
                       R"({"text":"open the red door, then pick up the blue key","instr":{
                           "kind":"before",
                           "a":{"kind":"open","obj":{"type":"door","color":"red"}},
                           "b":{"kind":"pickup","obj":{"type":"key","color":"blue"}}}})");
  EXPECT_TRUE(solve(before).success);
  Scene after = scene(R"({"x":7,"y":3,"type":"door","color":"red","state":"open"},
                         {"x":2,"y":5,"type":"ball","color":"green"},
                         {"x":11,"y":5,"type":"box","color":"purple"})",
                      4, 4, 2,
                      R"({"text":"go to the purple box after you go to the green ball","instr":{
                          "kind":"after",
                          "a":{"kind":"goto","obj":{"type":"box","color":"purple"}},
                          "b":{"kind":"goto","obj":{"type":"ball","color":"green"}}}})");
  EXPECT_TRUE(solve(after).success);
  Scene both = scene(R"({"x":7,"y":3,"type":"door","color":"red","state":"closed"},
                        {"x":2,"y":5,"type":"box","color":"green"},
                        {"x":5,"y":1,"type":"key","color":"grey"})",
                     4, 4, 2,
                     R"({"text":"open the green box and pass the red door","instr":{
                         "kind":"and",
                         "a":{"kind":"open_box","obj":{"type":"box","color":"green"}},
                         "b":{"kind":"pass","obj":{"type":"door","color":"red"}}}})");
  EXPECT_TRUE(solve(both).success);
  Scene not_next = scene(R"({"x":7,"y":3,"type":"door","color":"red","state":"closed"},
                            {"x":3,"y":3,"type":"ball","color":"green"})",
                         3, 4, 3,
                         R"({"text":"drop the blue key not next to the green ball","instr":{
                             "kind":"drop_not_next","carried":{"type":"key","color":"blue"},
                             "fixed":{"type":"ball","color":"green"}}})",
                         R"({"type":"key","color":"blue"})");
  const ExpertRun run = solve(not_next);
  EXPECT_TRUE(run.success);
  EXPECT_LE(run.steps, 3);  // facing the ball: turn and drop
}

TEST(ExpertScenes, ReportsImpossibleGoals) {
  // "drop next to" with nothing carried designates nothing: impossible, act() says so.
  Scene s = scene(R"({"x":7,"y":3,"type":"door","color":"grey","state":"closed"},
                     {"x":2,"y":3,"type":"ball","color":"green"})",
                  4, 4, 0,
                  R"({"text":"drop next to the green ball","instr":{"kind":"drop_next",
                      "carried":null,"fixed":{"type":"ball","color":"green"}}})");
  Expert expert;
  EXPECT_EQ(expert.act(s.env), Action::Done);
  EXPECT_FALSE(expert.solvable());
}

TEST(ExpertScenes, GoToAnOpenDoorAlreadyFacedTurnsAwayAndBack) {
  Scene s = scene(R"({"x":7,"y":3,"type":"door","color":"blue","state":"open"})", 6, 3, 0,
                  R"({"text":"go to the blue door","instr":{"kind":"goto",
                      "obj":{"type":"door","color":"blue"}}})");
  const ExpertRun run = solve(s);
  EXPECT_TRUE(run.success);
  EXPECT_EQ(run.steps, 2);
}

// ---- ExpertKnowledge::kSeenCells ---------------------------------------------------

TEST(SeenCellsExpert, SolvesEveryRegisteredLevel) {
  for (const LevelEntry& entry : level_registry()) {
    const auto level = entry.make();
    Expert expert(ExpertKnowledge::kSeenCells);
    Env env;
    int successes = 0;
    for (int seed = 0; seed < kSeeds; ++seed) {
      level->reset(env, 7000 + seed);
      successes += run_expert_episode(env, expert).success ? 1 : 0;
    }
    EXPECT_GE(successes, kSeeds * 99 / 100) << entry.name;
  }
}

TEST(SeenCellsExpert, SearchesForATargetOutOfViewTheSameWayWhereverItIs) {
  // The agent at (5,3) looks west over its room; the green ball is behind it, at the top
  // or the bottom of column 6. Knowing the grid, the expert turns toward the ball; knowing
  // only what it has seen, it turns the same way in both scenes.
  const std::string go = R"({"text":"go to the green ball","instr":{"kind":"goto",
                             "obj":{"type":"ball","color":"green"}}})";
  Scene top = scene(R"({"x":6,"y":1,"type":"ball","color":"green"})", 5, 3, 2, go);
  Scene bottom = scene(R"({"x":6,"y":5,"type":"ball","color":"green"})", 5, 3, 2, go);
  Expert full_top, full_bottom;
  EXPECT_EQ(full_top.act(top.env), Action::Right);  // west -> north, toward (6,1)
  EXPECT_EQ(full_bottom.act(bottom.env), Action::Left);
  Expert seen_top(ExpertKnowledge::kSeenCells), seen_bottom(ExpertKnowledge::kSeenCells);
  EXPECT_EQ(seen_top.act(top.env), seen_bottom.act(bottom.env));
  // Both still reach it.
  EXPECT_TRUE(run_expert_episode(top.env, seen_top).success);
  EXPECT_TRUE(run_expert_episode(bottom.env, seen_bottom).success);
}

TEST(SeenCellsExpert, ForgetsWhatItSawWhenTheEpisodeChanges) {
  // One expert over many episodes of one env acts exactly like a fresh expert per episode.
  const auto level = make_level("GoToLocalR2");
  Expert reused(ExpertKnowledge::kSeenCells);
  Env env, env2;
  for (int seed = 0; seed < 30; ++seed) {
    level->reset(env, 500 + seed);
    level->reset(env2, 500 + seed);
    Expert fresh(ExpertKnowledge::kSeenCells);
    EXPECT_EQ(run_expert_episode(env, reused).actions, run_expert_episode(env2, fresh).actions)
        << seed;
  }
}

}  // namespace
}  // namespace vlmhrl::env
