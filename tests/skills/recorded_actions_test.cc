// The shipped skills choose the same actions as when tests/skills/data/recorded_actions.txt
// was recorded, over fixed episodes of their basic levels (greedy, evaluation mode, memory
// carried; at least 1000 steps in all): the guard for any change to how the skill network is
// computed. The episodes follow the recorded actions, and a step counts as changed when the
// network now prefers another action by more than float rounding (hosts with other vector
// widths sum the products in another order). VLMHRL_RECORD_ACTIONS=1 rewrites the recording
// from the current build instead.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "vlmhrl/env/env.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/skills/checkpoint.h"
#include "vlmhrl/skills/skill_levels.h"

namespace vlmhrl::skills {
namespace {

const char* kRecording = "tests/skills/data/recorded_actions.txt";
constexpr int kEpisodesPerSkill = 20;
constexpr int kMaxSteps = 64;

// Logits closer than this are a tie within float rounding.
constexpr float kTie = 1e-4f;

struct Played {
  std::string actions;  // the greedy action of every step, as digits
  int changed = 0;      // steps where the network now clearly prefers another action
};

// One episode. With `follow`, the env takes the recorded actions and each step is checked
// against the network's preference; without, the network's own greedy actions.
Played play(ACModel& net, Vocab& vocab, const env::Level& level, uint64_t seed,
            const std::string* follow) {
  env::Env e;
  level.reset(e, seed);
  std::vector<int32_t> words;
  vocab.encode(e.mission(), words);
  const int32_t len = static_cast<int32_t>(words.size());
  std::vector<float> memory(kMemorySize, 0.0f);
  float mask = 0.0f;
  uint8_t obs[kObsBytes];
  StepCache cache;
  Played out;
  const int steps = follow ? static_cast<int>(follow->size()) : kMaxSteps;
  for (int t = 0; t < steps; ++t) {
    e.observe(obs);
    net.forward(StepInput::of(1, obs, words.data(), &len, len, memory.data(), &mask), cache, false);
    const float* z = cache.logits.data();
    const int best = static_cast<int>(std::max_element(z, z + kNumActions) - z);
    const int a = follow ? (*follow)[t] - '0' : best;
    if (a != best && z[best] - z[a] > kTie) ++out.changed;
    out.actions.push_back(static_cast<char>('0' + a));
    std::copy(cache.memory_out.begin(), cache.memory_out.begin() + kMemorySize, memory.begin());
    mask = 1.0f;
    if (e.step(static_cast<env::Action>(a)).done()) break;
  }
  return out;
}

TEST(RecordedActions, TheShippedSkillsChooseTheRecordedActions) {
  const bool record = std::getenv("VLMHRL_RECORD_ACTIONS") != nullptr;
  std::map<std::string, std::string> recorded;  // "<skill> <seed>" -> actions
  if (!record) {
    std::ifstream in(kRecording);
    ASSERT_TRUE(in) << kRecording << " not found";
    std::string skill, seed, actions;
    while (in >> skill >> seed >> actions) recorded[skill + " " + seed] = actions;
  }
  std::ostringstream now;
  std::size_t steps = 0;
  for (const char* name : {"OpenDoor", "PassDoor", "OpenBox", "Pickup", "GoTo", "DropNextTo"}) {
    ACModel net;
    Vocab vocab;
    load_checkpoint(std::string(VLMHRL_SKILLS_PRETRAINED) + "/" + name + ".safetensors", net,
                    vocab);
    const auto level = env::make_level(basic_level(parse_skill_or_throw(name)));
    for (uint64_t seed = 1; seed <= kEpisodesPerSkill; ++seed) {
      const std::string key = std::string(name) + " " + std::to_string(seed);
      const std::string* follow = nullptr;
      if (!record) {
        ASSERT_TRUE(recorded.count(key)) << key << " is not in " << kRecording;
        follow = &recorded[key];
      }
      const Played p = play(net, vocab, *level, seed, follow);
      EXPECT_EQ(p.changed, 0) << key << ": the network now prefers other actions";
      if (follow) {
        EXPECT_EQ(p.actions, *follow) << key << ": the episode ended elsewhere";
      }
      now << key << ' ' << p.actions << '\n';
      steps += p.actions.size();
    }
  }
  EXPECT_GE(steps, 1000U) << "the recording must cover at least 1000 steps";
  if (record) {
    std::ofstream(kRecording) << now.str();
    GTEST_SKIP() << "recorded " << kRecording << " (" << steps << " steps)";
  }
}

}  // namespace
}  // namespace vlmhrl::skills
