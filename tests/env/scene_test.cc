// Scene loading rules (docs/design/environment.md §9.1, §9.3.8) and the babyai-trace/1 output
// (§9.2, §9.3).
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

#include "test_scenes.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/scene.h"

using namespace vlmhrl::env;
using json = nlohmann::json;
using vlmhrl::env::testing::load;
using vlmhrl::env::testing::scene_json;

namespace {

// The load error message, or "" when the scene loads.
std::string load_error(const std::string& text) {
  try {
    load_scene(text);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

// Applies an edit to a valid base scene and returns the load error.
template <typename F>
std::string error_after(F edit) {
  json d =
      json::parse(scene_json(R"({"x": 7, "y": 3, "type": "door", "color": "red", "state": "closed"},
                                     {"x": 2, "y": 2, "type": "ball", "color": "red"})",
                             3, 3, 0,
                             R"({"text": "pick up the red ball", "instr": {"kind": "pickup",
                                      "obj": {"type": "ball", "color": "red", "loc": null}}})"));
  edit(d);
  return load_error(d.dump());
}

json trace_of(Scene& sc) {
  return json::parse(replay_trace(sc));
}

}  // namespace

TEST(SceneLoad, ValidBaseLoads) {
  EXPECT_EQ(error_after([](json&) {}), "");
}

TEST(SceneLoad, ErrorsNameTheFieldAndValue) {
  struct Case {
    std::function<void(json&)> edit;
    std::string expect;  // substring of the message
  };
  const std::vector<Case> cases = {
      {[](json& d) { d["format"] = "babyai-scene/2"; }, "babyai-scene/2"},
      {[](json& d) { d.erase("rows"); }, "rows"},
      {[](json& d) { d["rows"][2] = "#....#"; }, "rows[2]"},
      {[](json& d) { d["rows"].erase(d["rows"].begin()); }, "expected 8 rows"},
      {[](json& d) { d["rows"][1] = "#.....x.......#"; }, "unknown cell character 'x'"},
      {[](json& d) { d["objects"][1]["type"] = "dragon"; }, "objects[1].type"},
      {[](json& d) { d["objects"][1]["color"] = "pink"; }, "unknown colour 'pink'"},
      {[](json& d) { d["objects"][1].erase("color"); }, "objects[1].color"},
      {[](json& d) { d["objects"][0].erase("state"); }, "objects[0].state"},
      {[](json& d) { d["objects"][0]["state"] = "ajar"; }, "ajar"},
      {[](json& d) { d["objects"][1]["state"] = "open"; }, "only doors have a state"},
      {[](json& d) {
         d["objects"][1]["contains"] = json{{"type", "key"}, {"color", "red"}};
       },
       "only boxes"},
      {[](json& d) { d["objects"][1]["x"] = 15; }, "objects[1].x"},
      {[](json& d) { d["objects"][1]["y"] = "2"; }, "expected an integer"},
      {[](json& d) { d["objects"].push_back(d["objects"][1]); }, "a second object"},
      {[](json& d) { d["agent"]["x"] = 0; }, "inside a wall"},
      {[](json& d) {
         d["agent"] = {{"x", 7}, {"y", 3}, {"dir", 0}};
       },
       "inside a door"},
      {[](json& d) { d["agent"]["x"] = -1; }, "agent.x"},
      {[](json& d) { d["agent"]["dir"] = 4; }, "agent.dir"},
      {[](json& d) { d["rooms"]["num_cols"] = 1; }, "does not cover width"},
      {[](json& d) { d["rooms"]["room_size"] = 2; }, "rooms.room_size"},
      {[](json& d) { d["rows"][0] = "#######.#######"; }, "outer cell (7, 0)"},
      {[](json& d) { d["mission"]["text"] = "pick up the blue ball"; }, "does not match"},
      {[](json& d) { d["mission"]["instr"]["kind"] = "fly"; }, "unknown instruction kind 'fly'"},
      {[](json& d) { d["mission"]["instr"]["obj"]["color"] = nullptr; }, "matches nothing"},
      {[](json& d) { d["mission"]["instr"]["obj"].erase("type"); }, "matches nothing"},
      {[](json& d) { d["mission"]["instr"]["obj"]["color"] = "blue"; }, "no object matches"},
      {[](json& d) { d["mission"]["instr"]["obj"]["type"] = "door"; }, "cannot be door"},
      {[](json& d) {
         d["mission"] = {
             {"text", "go to the red ball"},
             {"instr",
              {{"kind", "goto"}, {"strict", true}, {"obj", {{"type", "ball"}, {"color", "red"}}}}}};
       },
       "goto has no strict mode"},
      {[](json& d) { d["mission"]["strict"] = "yes"; }, "mission.strict"},
      {[](json& d) { d["max_steps"] = 0; }, "max_steps"},
      {[](json& d) { d["step_count"] = -1; }, "step_count"},
      {[](json& d) {
         d["step_count"] = 5;
         d["probes"] = json::array(
             {{{"reset_at", 2},
               {"instr", {{"kind", "goto"}, {"obj", {{"type", "ball"}, {"color", "red"}}}}}}});
       },
       "below the scene's step_count"},
      {[](json& d) {
         d["probes"] = json::array(
             {{{"reset_at", 0},
               {"instr", {{"kind", "before"}, {"a", json::object()}, {"b", json::object()}}}}});
       },
       "expected a leaf"},
      {[](json& d) {
         d["actions"] = json::array({1, 7});
       },
       "actions[1]"},
      {[](json& d) {
         d["carrying"] = {{"type", "door"}, {"color", "red"}, {"state", "open"}};
       },
       "cannot carry"},
      {[](json& d) {
         d["carrying"] = {{"type", "key"}, {"color", "red"}, {"x", 1}};
       },
       "without position"},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    const std::string msg = error_after(cases[i].edit);
    EXPECT_NE(msg.find(cases[i].expect), std::string::npos)
        << "case " << i << ": got '" << msg << "', want '" << cases[i].expect << "'";
  }
  EXPECT_NE(load_error("{not json").find("not valid JSON"), std::string::npos);
  EXPECT_NE(load_error("[1,2]").find("expected an object"), std::string::npos);
}

TEST(SceneLoad, OuterLockedDoorOnlyWithoutItsKey) {
  auto edit_door = [](const std::string& carrying) {
    return [carrying](json& d) {
      d["objects"].push_back(
          {{"x", 14}, {"y", 3}, {"type", "door"}, {"color", "blue"}, {"state", "locked"}});
      if (!carrying.empty()) d["carrying"] = json::parse(carrying);
    };
  };
  EXPECT_EQ(error_after(edit_door("")), "");
  EXPECT_NE(error_after(edit_door(R"({"type": "key", "color": "blue"})")).find("outer cell"),
            std::string::npos);
  // A key hidden in a box counts too.
  EXPECT_NE(error_after(edit_door(R"({"type": "box", "color": "red",
                                     "contains": {"type": "key", "color": "blue"}})"))
                .find("outer cell"),
            std::string::npos);
}

TEST(SceneLoad, ArticleFollowsHiddenMatches) {
  const std::string objs = R"({"x": 2, "y": 2, "type": "ball", "color": "red"},
                              {"x": 4, "y": 4, "type": "box", "color": "blue",
                               "contains": {"type": "ball", "color": "red"}})";
  const std::string instr = R"({"kind": "pickup", "obj": {"type": "ball", "color": "red"}})";
  EXPECT_NO_THROW(load(objs, 3, 3, 0, R"({"text": "pick up a red ball", "instr": )" + instr + "}"));
  EXPECT_THROW(load(objs, 3, 3, 0, R"({"text": "pick up the red ball", "instr": )" + instr + "}"),
               std::invalid_argument);
}

TEST(Trace, FormatInitialAndSteps) {
  Scene sc = load(R"({"x": 3, "y": 2, "type": "ball", "color": "red"})", 3, 3, 0,
                  R"({"text": "pick up the red ball", "instr": {"kind": "pickup",
                      "obj": {"type": "ball", "color": "red"}}})",
                  "null", 128, R"(, "actions": [0, 3, 1, 1])");
  json t = trace_of(sc);
  EXPECT_EQ(t["format"], "babyai-trace/1");
  EXPECT_EQ(t["mission"], "pick up the red ball");
  EXPECT_EQ(t["max_steps"], 128);
  EXPECT_EQ(t["initial"]["agent"], json::array({3, 3, 0}));
  EXPECT_TRUE(t["initial"]["carrying"].is_null());
  EXPECT_EQ(t["initial"]["image"].size(), 147u);
  ASSERT_EQ(t["steps"].size(), 2u);  // stops at the success
  const json& s2 = t["steps"][1];
  EXPECT_EQ(s2["t"], 2);
  EXPECT_EQ(s2["action"], 3);
  EXPECT_EQ(s2["reward"], "0.98593750000000002");
  EXPECT_EQ(s2["terminated"], true);
  EXPECT_EQ(s2["truncated"], false);
  EXPECT_EQ(s2["status"], "success");
  EXPECT_EQ(s2["carrying"], json({{"type", "ball"}, {"color", "red"}}));
  EXPECT_EQ(s2["probes"], json::array());
  EXPECT_EQ(t["steps"][0]["reward"], "0");
  EXPECT_EQ(t["steps"][0]["status"], "continue");
  EXPECT_FALSE(s2.contains("grid"));
  // Agent cell of the image shows the carried ball.
  EXPECT_EQ(s2["image"][(3 * 7 + 6) * 3], 6);
}

TEST(Trace, NoMissionMeansNullStatusAndGridOption) {
  Scene sc = load("", 3, 3, 0, "null", "null", 2, R"(, "actions": [2, 2, 2])");
  json t = json::parse(replay_trace(sc, true));
  EXPECT_TRUE(t["mission"].is_null());
  ASSERT_EQ(t["steps"].size(), 2u);  // truncated at max_steps 2
  EXPECT_TRUE(t["steps"][0]["status"].is_null());
  EXPECT_EQ(t["steps"][1]["truncated"], true);
  EXPECT_EQ(t["steps"][1]["terminated"], false);
  EXPECT_EQ(t["steps"][0]["grid"].size(), 15u * 8u * 3u);
  // Grid index (x*H + y)*3: (0,0) is a wall, (1,1) empty.
  EXPECT_EQ(t["steps"][0]["grid"][0], 2);
  EXPECT_EQ(t["steps"][0]["grid"][(1 * 8 + 1) * 3], 1);
}

TEST(Trace, SuccessOnFinalStepIsBothTerminatedAndTruncated) {
  Scene sc = load(R"({"x": 3, "y": 2, "type": "ball", "color": "red"})", 3, 3, 0,
                  R"({"text": "go to the red ball", "instr": {"kind": "goto",
                      "obj": {"type": "ball", "color": "red"}}})",
                  "null", 128, R"(, "step_count": 127, "actions": [0, 0])");
  json t = trace_of(sc);
  ASSERT_EQ(t["steps"].size(), 1u);
  EXPECT_EQ(t["steps"][0]["t"], 128);  // t continues from step_count
  EXPECT_EQ(t["steps"][0]["reward"], "0.099999999999999978");
  EXPECT_EQ(t["steps"][0]["terminated"], true);
  EXPECT_EQ(t["steps"][0]["truncated"], true);
}

TEST(Trace, ProbesResetAtTheirStepAndDoNotLatch) {
  Scene sc =
      load(R"({"x": 3, "y": 2, "type": "ball", "color": "red"})", 3, 3, 0, "null", "null", 128,
           R"(, "probes": [
                       {"reset_at": 0, "instr": {"kind": "goto", "obj": {"type": "ball", "color": "red"}}},
                       {"reset_at": 2, "instr": {"kind": "goto", "obj": {"type": "ball", "color": "red"}}}],
                     "actions": [0, 1, 0, 0, 1, 1, 0])");
  json t = trace_of(sc);
  ASSERT_EQ(t["steps"].size(), 7u);
  auto probes = [&](int i) { return t["steps"][size_t(i)]["probes"]; };
  EXPECT_EQ(probes(0), json::array({"success", nullptr}));
  EXPECT_EQ(probes(1), json::array({"continue", nullptr}));
  EXPECT_EQ(probes(2), json::array({"success", "success"}));
  EXPECT_EQ(probes(3), json::array({"continue", "continue"}));
  EXPECT_EQ(probes(6), json::array({"success", "success"}));
}

TEST(Trace, DropProbeDesignatesWhatIsCarriedAtReset) {
  Scene sc = load(R"({"x": 3, "y": 2, "type": "ball", "color": "red"},
                     {"x": 5, "y": 3, "type": "key", "color": "green"})",
                  3, 3, 3, "null", "null", 128,
                  R"(, "probes": [
                       {"reset_at": 0, "instr": {"kind": "drop_next", "carried": null, "fixed": {"type": "key", "color": "green"}}},
                       {"reset_at": 1, "instr": {"kind": "drop_next", "carried": null, "fixed": {"type": "key", "color": "green"}}}],
                     "actions": [3, 1, 4])");
  json t = trace_of(sc);
  ASSERT_EQ(t["steps"].size(), 3u);
  EXPECT_EQ(t["steps"][2]["probes"], json::array({"continue", "success"}));
}

TEST(Trace, ActionsOverrideAndStepOneDropInDropNextToLevel) {
  // A generated DropNextToLocalR2 start dumped and replayed: dropping on step 1 succeeds
  // when the front cell is empty and next to the target.
  auto level = make_level("DropNextToLocalR2");
  int found = 0;
  for (int seed = 0; seed < 300 && found < 3; ++seed) {
    Env e;
    level->reset(e, seed);
    Env probe = e;
    const StepResult r = probe.step(Action::Drop);
    if (r.status != Status::Success) continue;
    ++found;
    Scene sc = load_scene(save_scene(e, {Action::Left}));
    sc.actions = {Action::Drop};  // what --actions does
    json t = trace_of(sc);
    ASSERT_EQ(t["steps"].size(), 1u);
    EXPECT_EQ(t["steps"][0]["status"], "success");
    EXPECT_EQ(t["steps"][0]["reward"], "0.99296874999999996");
    EXPECT_TRUE(t["initial"]["carrying"].is_object());
  }
  EXPECT_GT(found, 0);
}

TEST(SceneSave, RoundTripKeepsInstrTree) {
  Scene sc =
      load(R"({"x": 3, "y": 2, "type": "ball", "color": "red"},
                     {"x": 2, "y": 3, "type": "key", "color": "blue"},
                     {"x": 5, "y": 5, "type": "wall", "color": "red"})",
           3, 3, 0,
           R"({"text": "go to the red ball, then pick up the blue key", "instr": {"kind": "before",
                      "a": {"kind": "goto", "obj": {"type": "ball", "color": "red"}},
                      "b": {"kind": "pickup", "obj": {"type": "key", "color": "blue"}, "strict": true}}})");
  const std::string saved = save_scene(sc.env);
  Scene again = load_scene(saved);
  EXPECT_EQ(again.env.mission(), sc.env.mission());
  EXPECT_EQ(save_scene(again.env), saved);
  json d = json::parse(saved);
  EXPECT_EQ(d["mission"]["instr"]["b"]["strict"], true);
  EXPECT_EQ(d["objects"][2]["type"], "wall");
  EXPECT_EQ(d["objects"][2]["color"], "red");
}
