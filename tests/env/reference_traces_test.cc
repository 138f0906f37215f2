// Traces recorded from the authors' reference implementation (the fork the paper ran) on our
// scene files: edge cases (docs/design/environment.md §9.2) and random-action rollouts of every
// level. Our replay must reproduce them field by field (images bit-exact, reward strings
// equal).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "vlmhrl/env/scene.h"

using namespace vlmhrl::env;
using json = nlohmann::json;

namespace {
json load_corpus() {
  const std::filesystem::path here = std::filesystem::path(__FILE__).parent_path();
  for (const std::filesystem::path& p :
       {here / "data" / "reference_traces.json",
        std::filesystem::path("tests/env/data/reference_traces.json")}) {
    std::ifstream f(p);
    if (!f) continue;
    std::stringstream ss;
    ss << f.rdbuf();
    return json::parse(ss.str());
  }
  return json();
}
}  // namespace

TEST(ReferenceTraces, ReplayMatchesFieldByField) {
  const json corpus = load_corpus();
  ASSERT_TRUE(corpus.is_array()) << "tests/env/data/reference_traces.json not found";
  ASSERT_GE(corpus.size(), 30u);
  for (const json& c : corpus) {
    SCOPED_TRACE(c["name"].get<std::string>());
    Scene sc = load_scene(c["scene"].dump());
    const json ours = json::parse(replay_trace(sc));
    const json& ref = c["trace"];
    EXPECT_EQ(ours["mission"], ref["mission"]);
    EXPECT_EQ(ours["max_steps"], ref["max_steps"]);
    EXPECT_EQ(ours["initial"], ref["initial"]);
    ASSERT_EQ(ours["steps"].size(), ref["steps"].size());
    for (size_t i = 0; i < ref["steps"].size(); ++i) {
      const json& a = ours["steps"][i];
      const json& b = ref["steps"][i];
      for (auto it = b.begin(); it != b.end(); ++it)
        EXPECT_EQ(a[it.key()], it.value()) << "step " << i << " field " << it.key();
    }
  }
}
