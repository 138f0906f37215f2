// `vlmhrl-skills forward`'s JSON step equals the library's own ACModel calls on a shipped
// skill: logits, value and memory, across two steps with the memory fed back, from ids or
// from text; malformed inputs name their field.
#include "vlmhrl/skills/inspect.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "vlmhrl/env/env.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/skills/checkpoint.h"

namespace vlmhrl::skills {
namespace {

using nlohmann::json;

struct Shipped {
  ACModel net;
  Vocab vocab;
  Shipped() {
    load_checkpoint(std::string(VLMHRL_SKILLS_PRETRAINED) + "/GoTo.safetensors", net, vocab);
  }
};

// Three real observations and missions of the GoTo skill's level.
void views(std::vector<uint8_t>& obs, std::vector<std::string>& missions) {
  auto level = env::make_level("GoToLocalR2");
  for (uint64_t seed = 1; seed <= 3; ++seed) {
    env::Env e;
    level->reset(e, seed);
    uint8_t o[147];
    e.observe(o);
    obs.insert(obs.end(), o, o + 147);
    missions.push_back(e.mission());
  }
}

TEST(SkillForwardJson, EqualsTheLibraryCallsOverTwoSteps) {
  Shipped s;
  std::vector<uint8_t> obs;
  std::vector<std::string> missions;
  views(obs, missions);
  const int B = 3;
  json input;
  input["observations"] = json::array();
  input["instruction_ids"] = json::array();
  std::vector<std::vector<int32_t>> ids(B);
  int L = 0;
  for (int b = 0; b < B; ++b) {
    input["observations"].push_back(
        std::vector<int>(obs.begin() + 147 * b, obs.begin() + 147 * (b + 1)));
    for (const std::string& w : Vocab::split(missions[b])) ids[b].push_back(s.vocab.find(w));
    input["instruction_ids"].push_back(ids[b]);
    L = std::max(L, static_cast<int>(ids[b].size()));
  }
  std::vector<int32_t> instr(B * L, 0), lens(B);
  for (int b = 0; b < B; ++b) {
    std::copy(ids[b].begin(), ids[b].end(), instr.begin() + b * L);
    lens[b] = static_cast<int32_t>(ids[b].size());
  }
  const StepInput in = StepInput::of(B, obs.data(), instr.data(), lens.data(), L);
  std::vector<float> mask = {1.0f, 0.0f, 1.0f};
  StepCache c1, c2;
  s.net.forward(in, c1, false);
  s.net.forward(
      StepInput::of(B, obs.data(), instr.data(), lens.data(), L, c1.memory_out.data(), mask.data()),
      c2, false);

  const json out1 = forward_json(s.net, s.vocab, input);
  json second = input;
  second["memory"] = out1["memory"];
  second["mask"] = mask;
  const json out2 = forward_json(s.net, s.vocab, second);
  for (const auto& [out, c] : {std::pair<const json&, StepCache&>(out1, c1), {out2, c2}}) {
    ASSERT_EQ(out["logits"].size(), 3U);
    for (int b = 0; b < B; ++b) {
      double total = 0.0;
      for (int a = 0; a < kNumActions; ++a) {
        EXPECT_EQ(out["logits"][b][a].get<float>(), c.logits[b * kNumActions + a]);
        total += std::exp(out["log_probs"][b][a].get<double>());
      }
      EXPECT_NEAR(total, 1.0, 1e-5);
      EXPECT_EQ(out["value"][b].get<float>(), c.value[b]);
      for (int k = 0; k < kMemorySize; ++k)
        EXPECT_EQ(out["memory"][b][k].get<float>(), c.memory_out[b * kMemorySize + k]);
    }
  }
  // The missions as text give the same step.
  json text = input;
  text.erase("instruction_ids");
  text["instructions"] = missions;
  EXPECT_EQ(forward_json(s.net, s.vocab, text)["logits"], out1["logits"]);
}

TEST(SkillForwardJson, MalformedInputsNameTheirField) {
  Shipped s;
  const json obs = {std::vector<int>(147, 1)};
  const auto error = [&](const json& in) {
    try {
      forward_json(s.net, s.vocab, in);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(error(json::object()).find("observations"), std::string::npos);
  EXPECT_NE(error({{"observations", obs}}).find("instruction_ids"), std::string::npos);
  EXPECT_NE(error({{"observations", {std::vector<int>(140, 1)}}, {"instruction_ids", {{1}}}})
                .find("observations[0]"),
            std::string::npos);
  EXPECT_NE(error({{"observations", obs}, {"instruction_ids", {{1}}}, {"memory", {{1.0}}}})
                .find("memory[0]"),
            std::string::npos);
  EXPECT_NE(error({{"observations", obs}, {"instruction_ids", {{1, 500}}}}).find("[0, 99]"),
            std::string::npos);
}

}  // namespace
}  // namespace vlmhrl::skills
