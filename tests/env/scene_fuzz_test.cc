// Random and mutated scenes: the loader either accepts them or throws a std::exception-derived
// error; it never crashes. Accepted scenes replay without crashing.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "test_scenes.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/env/rng.h"
#include "vlmhrl/env/scene.h"

using namespace vlmhrl::env;
using json = nlohmann::json;

namespace {

std::vector<json> base_scenes() {
  std::vector<json> v;
  for (const std::string& name : level_names()) {
    auto level = make_level(name);
    for (uint64_t seed : {1u, 2u}) {
      Env e;
      level->reset(e, seed);
      v.push_back(json::parse(save_scene(e, {Action::Forward, Action::Toggle})));
    }
  }
  v.push_back(json::parse(vlmhrl::env::testing::scene_json(
      R"({"x": 7, "y": 3, "type": "door", "color": "red", "state": "locked"},
         {"x": 2, "y": 2, "type": "box", "color": "red", "contains": {"type": "key", "color": "red"}},
         {"x": 4, "y": 4, "type": "ball", "color": "green"})",
      3, 3, 0,
      R"({"text": "go to the green ball, then open the red door", "instr": {"kind": "before",
          "a": {"kind": "goto", "obj": {"type": "ball", "color": "green"}},
          "b": {"kind": "open", "obj": {"type": "door", "color": "red"}}}, "strict": true})",
      R"({"type": "key", "color": "blue"})", 64,
      R"(, "probes": [{"reset_at": 1, "instr": {"kind": "pass", "obj": {"type": "door", "color": "red"}}}],
         "actions": [0, 1, 2, 5, 3])")));
  return v;
}

void collect_paths(const json& j, const json::json_pointer& p,
                   std::vector<json::json_pointer>& out) {
  out.push_back(p);
  if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) collect_paths(it.value(), p / it.key(), out);
  } else if (j.is_array()) {
    for (size_t i = 0; i < j.size(); ++i) collect_paths(j[i], p / i, out);
  }
}

const std::vector<std::string> kWords = {"door",
                                         "key",
                                         "ball",
                                         "box",
                                         "wall",
                                         "floor",
                                         "goal",
                                         "lava",
                                         "agent",
                                         "red",
                                         "green",
                                         "blue",
                                         "purple",
                                         "yellow",
                                         "grey",
                                         "open",
                                         "closed",
                                         "locked",
                                         "goto",
                                         "pickup",
                                         "open_box",
                                         "pass",
                                         "put_next",
                                         "drop_next",
                                         "drop_not_next",
                                         "drop_nothing",
                                         "before",
                                         "after",
                                         "and",
                                         "left",
                                         "behind",
                                         "",
                                         "#",
                                         "...............",
                                         "###############",
                                         "babyai-scene/1"};

json random_value(Rng& r, int depth) {
  switch (r.below(depth > 2 ? 6 : 8)) {
    case 0:
      return nullptr;
    case 1:
      return r.coin();
    case 2: {
      const int64_t picks[] = {0,  1,  -1,  2,   3,       6,       7,         8,
                               14, 15, 127, 128, 1 << 20, -100000, INT64_MAX, INT64_MIN};
      return picks[r.below(16)];
    }
    case 3:
      return static_cast<double>(r.range(-100, 100)) / 7.0;
    case 4:
      return kWords[r.below(kWords.size())];
    case 5: {
      std::string s;
      const int n = r.range(0, 20);
      for (int i = 0; i < n; ++i) s.push_back(static_cast<char>(r.range(32, 127)));
      return s;
    }
    case 6: {
      json a = json::array();
      const int n = r.range(0, 4);
      for (int i = 0; i < n; ++i) a.push_back(random_value(r, depth + 1));
      return a;
    }
    default: {
      json o = json::object();
      const int n = r.range(0, 4);
      for (int i = 0; i < n; ++i) o[kWords[r.below(kWords.size())]] = random_value(r, depth + 1);
      return o;
    }
  }
}

void mutate(json& doc, Rng& r) {
  std::vector<json::json_pointer> paths;
  collect_paths(doc, json::json_pointer(), paths);
  const json::json_pointer p = paths[r.below(paths.size())];
  if (p.empty()) return;
  const json::json_pointer parent = p.parent_pointer();
  json& par = doc[parent];
  const std::string key = p.back();
  switch (r.below(5)) {
    case 0:  // delete the key / element
      if (par.is_object()) {
        par.erase(key);
      } else if (par.is_array() && !par.empty()) {
        par.erase(par.begin() + static_cast<long>(std::stoul(key)));
      }
      break;
    case 1:  // random value of any type
      doc[p] = random_value(r, 0);
      break;
    case 2:  // duplicate into an array, or copy a sibling value
      if (par.is_array()) {
        par.push_back(doc[p]);
      } else {
        doc[p] = doc[paths[r.below(paths.size())]];
      }
      break;
    case 3:  // small integer nudges
      if (doc[p].is_number_integer())
        doc[p] = doc[p].get<int64_t>() + r.range(-2, 3);
      else
        doc[p] = random_value(r, 0);
      break;
    default:  // string edits
      if (doc[p].is_string()) {
        std::string s = doc[p].get<std::string>();
        if (!s.empty() && r.coin())
          s.erase(r.below(s.size()), 1);
        else
          s.insert(s.begin() + static_cast<long>(r.below(s.size() + 1)), "#.xX"[r.below(4)]);
        doc[p] = s;
      } else {
        doc[p] = random_value(r, 0);
      }
      break;
  }
}

// Loads text; on success replays a few random actions. Returns true when it loaded.
bool try_scene(const std::string& text, Rng& r) {
  try {
    Scene sc = load_scene(text);
    sc.actions.clear();
    for (int i = 0; i < 12; ++i) sc.actions.push_back(static_cast<Action>(r.below(kNumActions)));
    const std::string t = replay_trace(sc);
    EXPECT_FALSE(t.empty());
    return true;
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()), "");
    return false;
  } catch (...) {
    ADD_FAILURE() << "non-standard exception for: " << text.substr(0, 200);
    return false;
  }
}

}  // namespace

TEST(SceneFuzz, BaseScenesLoad) {
  Rng r(1);
  for (const json& d : base_scenes()) EXPECT_TRUE(try_scene(d.dump(), r)) << d.dump();
}

TEST(SceneFuzz, MutatedScenesFailCleanly) {
  Rng r(2024);
  const std::vector<json> bases = base_scenes();
  int loaded = 0, total = 0;
  for (int it = 0; it < 6000; ++it) {
    json d = bases[r.below(bases.size())];
    const int n = 1 + static_cast<int>(r.below(3));
    for (int k = 0; k < n; ++k) mutate(d, r);
    loaded += try_scene(d.dump(), r);
    ++total;
  }
  // Some mutations keep the scene valid (e.g. a changed action), most do not.
  EXPECT_GT(loaded, 0);
  EXPECT_LT(loaded, total);
}

TEST(SceneFuzz, CorruptTextFailsCleanly) {
  Rng r(7);
  const std::vector<json> bases = base_scenes();
  for (int it = 0; it < 1500; ++it) {
    std::string s = bases[r.below(bases.size())].dump();
    switch (r.below(3)) {
      case 0:
        s.resize(r.below(s.size()));
        break;
      case 1:
        s[r.below(s.size())] = static_cast<char>(r.range(0, 256));
        break;
      default:
        s.insert(r.below(s.size()), std::string(r.range(1, 5), "{}[],:\"0"[r.below(8)]));
        break;
    }
    try_scene(s, r);
  }
}

TEST(SceneFuzz, RandomDocumentsFailCleanly) {
  Rng r(99);
  for (int it = 0; it < 1500; ++it) {
    json d = random_value(r, 0);
    if (r.coin()) {
      d = json::object();
      d["format"] = "babyai-scene/1";
      for (const char* k : {"width", "height", "rooms", "rows", "objects", "agent", "carrying",
                            "mission", "max_steps", "step_count", "probes", "actions"})
        if (r.below(4) != 0) d[k] = random_value(r, 1);
    }
    // Random documents are never valid scenes.
    EXPECT_FALSE(try_scene(d.dump(), r));
  }
}
