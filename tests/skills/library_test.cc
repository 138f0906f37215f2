// Skill library: subgoal -> skill mapping over the whole vocabulary, loading from a folder of
// <Skill>.safetensors, batched inference equal to one-at-a-time inference, and the
// skill-memory reset rule of docs/design/high-level-policy.md §6.2.
#include "vlmhrl/skills/library.h"

#include <gtest/gtest.h>

#include <unistd.h>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "vlmhrl/env/env.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/skills/checkpoint.h"
#include "vlmhrl/skills/evaluate.h"

namespace vlmhrl::skills {
namespace {

namespace fs = std::filesystem;

fs::path temp_dir(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("vlmhrl_skills_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// A checkpoint of a randomly initialised network whose vocabulary knows the level's words.
void write_skill(const fs::path& dir, env::Skill skill, uint64_t seed) {
  ACModel m(seed);
  Vocab v;
  std::vector<int32_t> ids;
  for (const env::Subgoal& sg : env::seven_skill_vocabulary()) v.encode(sg.text, ids);
  Metadata meta;
  meta["skill"] = std::string(env::skill_name(skill));
  meta["level"] = "test";
  meta["frames"] = "1234";
  meta["eval_success"] = "0.5";
  meta["eval_episodes"] = "10";
  save_checkpoint(dir / (std::string(env::skill_name(skill)) + ".safetensors"), m, v, meta);
}

const env::Subgoal& find_subgoal(const std::string& text) {
  for (const env::Subgoal& sg : env::six_skill_vocabulary())
    if (sg.text == text) return sg;
  throw std::runtime_error("no subgoal " + text);
}

TEST(SkillLibrary, EverySubgoalMapsToItsSkill) {
  const auto& vocab = env::six_skill_vocabulary();
  ASSERT_EQ(vocab.size(), 84u);
  // docs/design/high-level-policy.md §6.1: ids 0-5 OpenDoor, 6-11 PassDoor, 12-17 OpenBox, 18-35
  // Pickup, 36-59 GoTo, 60-83 DropNextTo.
  for (const env::Subgoal& sg : vocab) {
    env::Skill want = sg.id < 6    ? env::Skill::OpenDoor
                      : sg.id < 12 ? env::Skill::PassDoor
                      : sg.id < 18 ? env::Skill::OpenBox
                      : sg.id < 36 ? env::Skill::Pickup
                      : sg.id < 60 ? env::Skill::GoTo
                                   : env::Skill::DropNextTo;
    EXPECT_EQ(skill_for(sg), want) << sg.text;
    const auto from_text = skill_for_text(sg.text);
    ASSERT_TRUE(from_text.has_value()) << sg.text;
    EXPECT_EQ(*from_text, want) << sg.text;
  }
  // Runtime and mission forms.
  EXPECT_EQ(skill_for_text("drop the red ball next to the blue box"), env::Skill::DropNextTo);
  EXPECT_EQ(skill_for_text("drop the red ball"), env::Skill::DropNextNothing);
  EXPECT_EQ(skill_for_text("Go to the grey key!"), env::Skill::GoTo);
  EXPECT_FALSE(skill_for_text("open the red ball").has_value());
  EXPECT_FALSE(skill_for_text("put the red ball next to the box").has_value());
}

TEST(SkillLibrary, LoadsTheSkillsOfAFolder) {
  const fs::path dir = temp_dir("load");
  write_skill(dir, env::Skill::GoTo, 1);
  write_skill(dir, env::Skill::OpenDoor, 2);
  const auto lib = SkillLibrary::load(dir);
  EXPECT_TRUE(lib->has(env::Skill::GoTo));
  EXPECT_TRUE(lib->has(env::Skill::OpenDoor));
  EXPECT_FALSE(lib->has(env::Skill::Pickup));
  ASSERT_EQ(lib->skills().size(), 2u);
  EXPECT_EQ(lib->skills()[0], env::Skill::OpenDoor);  // vocabulary order
  const SkillInfo& info = lib->info(env::Skill::GoTo);
  EXPECT_EQ(info.level, "test");
  EXPECT_EQ(info.frames, 1234);
  EXPECT_DOUBLE_EQ(info.eval_success, 0.5);
  EXPECT_EQ(info.eval_episodes, 10);
  EXPECT_THROW(lib->info(env::Skill::Pickup), std::invalid_argument);
  const std::vector<env::Subgoal> two = {find_subgoal("go to the red ball"),
                                         find_subgoal("open the blue door")};
  EXPECT_TRUE(lib->serves(two));
  EXPECT_FALSE(lib->serves(env::six_skill_vocabulary()));
  const env::Skill need[] = {env::Skill::GoTo, env::Skill::PassDoor};
  EXPECT_THROW(SkillLibrary::load(dir, need), std::runtime_error);
  // A file holding another skill is refused.
  fs::copy_file(dir / "GoTo.safetensors", dir / "Pickup.safetensors");
  EXPECT_THROW(SkillLibrary::load(dir), std::runtime_error);
  fs::remove_all(dir);
}

// Observations of real episodes: the first observation of n episodes of a level.
std::vector<uint8_t> first_observations(const std::string& level, int n, uint64_t seed) {
  auto lv = env::make_level(level);
  std::vector<uint8_t> obs(static_cast<size_t>(n) * kObsBytes);
  for (int i = 0; i < n; ++i) {
    env::Env e;
    lv->reset(e, seed + static_cast<uint64_t>(i));
    e.observe(obs.data() + static_cast<size_t>(i) * kObsBytes);
  }
  return obs;
}

TEST(SkillLibrary, WithFileAddsOrReplacesOneSkillAndLeavesTheOriginal) {
  const fs::path dir = temp_dir("with");
  write_skill(dir, env::Skill::GoTo, 1);
  const auto lib = SkillLibrary::load(dir);
  const fs::path extra = temp_dir("with_extra");
  write_skill(extra, env::Skill::Pickup, 3);
  const auto more = lib->with_file(env::Skill::Pickup, extra / "Pickup.safetensors");
  EXPECT_TRUE(more->has(env::Skill::Pickup));
  EXPECT_TRUE(more->has(env::Skill::GoTo));
  EXPECT_FALSE(lib->has(env::Skill::Pickup)) << "the original is unchanged";
  EXPECT_EQ(more->info(env::Skill::GoTo).path, lib->info(env::Skill::GoTo).path);
  EXPECT_EQ(more->info(env::Skill::Pickup).path, extra / "Pickup.safetensors");
  // Replacing a skill; a file that holds another skill is refused.
  write_skill(extra, env::Skill::GoTo, 4);
  const auto replaced = more->with_file(env::Skill::GoTo, extra / "GoTo.safetensors");
  EXPECT_EQ(replaced->info(env::Skill::GoTo).path, extra / "GoTo.safetensors");
  EXPECT_EQ(more->info(env::Skill::GoTo).path, dir / "GoTo.safetensors");
  EXPECT_THROW(lib->with_file(env::Skill::OpenBox, extra / "GoTo.safetensors"), std::runtime_error);
  fs::remove_all(dir);
  fs::remove_all(extra);
}

TEST(SkillRunner, BatchedEqualsOneAtATimeAndTheMemoryRuleHolds) {
  const fs::path dir = temp_dir("runner");
  write_skill(dir, env::Skill::GoTo, 11);
  write_skill(dir, env::Skill::OpenDoor, 12);
  write_skill(dir, env::Skill::DropNextTo, 13);
  const auto lib = SkillLibrary::load(dir);
  fs::remove_all(dir);

  // Five slots, three skills, missions of different lengths.
  const std::vector<std::pair<std::string, std::string>> plan = {
      {"go to the red ball", "go to the red ball"},
      {"open the blue door", "open the blue door"},
      {"drop next to the grey key", "drop the green box next to the grey key"},
      {"go to the yellow door", "go to the yellow door"},
      {"drop next to the red box", "drop next to the red box"},
  };
  const int n = static_cast<int>(plan.size());
  const int steps = 4;
  std::vector<std::vector<uint8_t>> obs;
  for (int t = 0; t < steps; ++t) obs.push_back(first_observations("GoToLocalR2", n, 100 + t * n));

  SkillRunner batched(lib, n);
  std::vector<int> all(n);
  for (int j = 0; j < n; ++j) {
    all[j] = j;
    batched.begin_episode(j);
    batched.begin_subgoal(j, find_subgoal(plan[j].first), plan[j].second);
  }
  std::vector<int32_t> act(n);
  std::vector<float> probs(static_cast<size_t>(n) * kNumActions), values(n);
  std::vector<std::vector<int32_t>> b_act(steps);
  std::vector<std::vector<float>> b_probs(steps), b_values(steps);
  for (int t = 0; t < steps; ++t) {
    batched.act(all, obs[t].data(), act.data(), probs.data(), values.data());
    b_act[t] = act, b_probs[t] = probs, b_values[t] = values;
  }
  // Each slot alone, in its own runner, gives the same answers.
  for (int j = 0; j < n; ++j) {
    SkillRunner single(lib, 1);
    single.begin_subgoal(0, find_subgoal(plan[j].first), plan[j].second);
    const int zero = 0;
    for (int t = 0; t < steps; ++t) {
      int32_t a = -1;
      float p[kNumActions], v = 0;
      single.act({&zero, 1}, obs[t].data() + static_cast<size_t>(j) * kObsBytes, &a, p, &v);
      EXPECT_EQ(a, b_act[t][j]) << "slot " << j << " step " << t;
      double psum = 0;
      for (int q = 0; q < kNumActions; ++q) {
        EXPECT_NEAR(p[q], b_probs[t][static_cast<size_t>(j) * kNumActions + q], 1e-5);
        psum += p[q];
      }
      EXPECT_NEAR(psum, 1.0, 1e-5);
      EXPECT_NEAR(v, b_values[t][j], 1e-4);
      // The action is the argmax of the probabilities.
      for (int q = 0; q < kNumActions; ++q) EXPECT_LE(p[q], p[a]);
    }
    for (int k = 0; k < kMemorySize; ++k)
      EXPECT_NEAR(single.memory(0)[k], batched.memory(j)[k], 1e-5);
  }

  // Memory rule: the same subgoal id again keeps the memory; a different id clears it; a new
  // episode clears it.
  const std::vector<float> before(batched.memory(0).begin(), batched.memory(0).end());
  double norm = 0;
  for (float x : before) norm += std::abs(x);
  ASSERT_GT(norm, 0.0);
  batched.begin_subgoal(0, find_subgoal("go to the red ball"), "go to the red ball");
  EXPECT_EQ(std::vector<float>(batched.memory(0).begin(), batched.memory(0).end()), before);
  EXPECT_EQ(batched.subgoal_id(0), find_subgoal("go to the red ball").id);
  batched.begin_subgoal(0, find_subgoal("go to the blue ball"), "go to the blue ball");
  for (float x : batched.memory(0)) EXPECT_EQ(x, 0.0f);
  batched.act({all.data(), 1}, obs[0].data(), act.data());
  batched.begin_episode(0);
  for (float x : batched.memory(0)) EXPECT_EQ(x, 0.0f);
  EXPECT_EQ(batched.subgoal_id(0), -1);
  // A cleared memory answers like a fresh runner.
  batched.begin_subgoal(0, find_subgoal("go to the red ball"), "go to the red ball");
  SkillRunner fresh(lib, 1);
  fresh.begin_subgoal(0, find_subgoal("go to the red ball"), "go to the red ball");
  const int zero = 0;
  float p1[kNumActions], p2[kNumActions];
  int32_t a1, a2;
  batched.act({&zero, 1}, obs[1].data(), &a1, p1);
  fresh.act({&zero, 1}, obs[1].data(), &a2, p2);
  EXPECT_EQ(a1, a2);
  for (int q = 0; q < kNumActions; ++q) EXPECT_NEAR(p1[q], p2[q], 1e-6);

  // Errors: unserved skill, slot without subgoal, duplicate slot, bad slot.
  EXPECT_THROW(batched.begin_subgoal(1, find_subgoal("pick up the red key"), "pick up the red key"),
               std::invalid_argument);
  SkillRunner idle(lib, 2);
  EXPECT_THROW(idle.act({&zero, 1}, obs[0].data(), act.data()), std::invalid_argument);
  const int dup[] = {0, 0};
  EXPECT_THROW(batched.act(dup, obs[0].data(), act.data()), std::invalid_argument);
  EXPECT_THROW(batched.begin_episode(n), std::out_of_range);
}

// The shipped skills: each file loads, names its skill, and records an evaluation of at
// least 95% success over at least 1000 episodes on its basic level.
TEST(SkillLibrary, ShippedSkillsLoadAndRecordTheirEvaluation) {
  const auto lib = SkillLibrary::load();
  if (lib->skills().empty()) GTEST_SKIP() << "no skills in " << SkillLibrary::default_dir();
  for (env::Skill s : lib->skills()) {
    const SkillInfo& info = lib->info(s);
    EXPECT_FALSE(info.level.empty()) << env::skill_name(s);
    EXPECT_GE(info.eval_episodes, 1000) << env::skill_name(s);
    EXPECT_GE(info.eval_success, 0.95) << env::skill_name(s);
  }
}

// The shipped weights themselves, not only their metadata: 200 fresh episodes of each basic
// level (seeds apart from the recorded evaluation's) in eval mode with argmax actions.
TEST(SkillLibrary, ShippedSkillsSolveTheirBasicLevels) {
  const auto files = std::filesystem::directory_iterator(SkillLibrary::default_dir());
  int checked = 0;
  for (const auto& f : files) {
    if (f.path().extension() != ".safetensors") continue;
    ACModel net;
    Vocab vocab;
    const Metadata meta = load_checkpoint(f.path().string(), net, vocab);
    const EvalResult r = evaluate(net, vocab, meta.at("level"), 200, /*seed=*/1234);
    EXPECT_GE(r.success_rate, 0.93) << f.path();
    // Every failure is counted once, by how it ended.
    EXPECT_EQ(std::lround(r.success_rate * 200) + r.failed_at_step_limit + r.failed_early, 200)
        << f.path();
    ++checked;
  }
  if (checked == 0) GTEST_SKIP() << "no skills in " << SkillLibrary::default_dir();
}

}  // namespace
}  // namespace vlmhrl::skills
