// The pretrained-skill executor: it acts exactly as a SkillRunner driven by hand, keeps the
// memory across subgoals with the same id, and the factory reports a folder without skills.
#include "vlmhrl/agent/pretrained_skills.h"

#include <gtest/gtest.h>

#ifdef VLMHRL_HAVE_SKILLS

#include <unistd.h>
#include <filesystem>
#include <string>
#include <vector>

#include "vlmhrl/env/levels.h"

namespace vlmhrl::agent {
namespace {

namespace fs = std::filesystem;

// The shipped skill networks (real policies, not random ones); GoTo among them.
fs::path shipped_dir() {
  return skills::SkillLibrary::default_dir();
}

const env::Subgoal& subgoal_with_text(const std::string& text) {
  for (const env::Subgoal& sg : env::six_skill_vocabulary())
    if (sg.text == text) return sg;
  throw std::runtime_error("no subgoal " + text);
}

// Runs the subgoals by hand with a SkillRunner (memory reset only at the episode's start)
// and returns every post-action observation.
std::vector<uint8_t> by_hand(env::Env& e, const std::vector<env::Subgoal>& sgs, int budget,
                             std::shared_ptr<const skills::SkillLibrary> library) {
  skills::SkillRunner runner(std::move(library), 1);
  runner.begin_episode(0);
  std::vector<uint8_t> seen;
  std::vector<uint8_t> obs(kObservationBytes);
  const int slot = 0;
  for (const env::Subgoal& sg : sgs) {
    env::SubgoalOracle oracle;
    oracle.select(sg, e);
    runner.begin_subgoal(0, sg, env::subgoal_runtime_text(sg, e));
    for (int t = 0; t < budget; ++t) {
      e.observe(obs.data());
      int32_t a = 0;
      runner.act(std::span<const int>(&slot, 1), obs.data(), &a);
      const env::StepResult r = e.step(static_cast<env::Action>(a));
      e.observe(obs.data());
      seen.insert(seen.end(), obs.begin(), obs.end());
      if (oracle.status(e, static_cast<env::Action>(a)) == env::Status::Success) return seen;
      if (r.done()) return seen;
    }
  }
  return seen;
}

TEST(PretrainedSkills, ActLikeTheSkillRunnerAndKeepMemoryWithinOneSubgoalId) {
  const auto exec = load_pretrained_skills(shipped_dir());
  ASSERT_TRUE(exec->library().has(env::Skill::GoTo));
  const auto level = env::make_level("GoToLocalR2");
  int successes = 0;
  for (uint64_t seed = 0; seed < 12; ++seed) {
    env::Env e, copy;
    level->reset(e, 900 + seed);
    level->reset(copy, 900 + seed);
    const env::Subgoal& sg = subgoal_with_text(e.mission());
    // Two subgoals with the same id: the second keeps the first's memory (budget 6 each,
    // so that most episodes reach the second one).
    std::vector<uint8_t> through_executor;
    int previous = -1;
    for (int i = 0; i < 2; ++i) {
      const SubgoalRun r = run_subgoal(e, sg, previous, *exec, 6);
      through_executor.insert(through_executor.end(), r.observations.begin(), r.observations.end());
      successes += r.outcome == SubgoalOutcome::kSuccess;
      if (r.outcome == SubgoalOutcome::kSuccess || r.episode_done) break;
      previous = sg.id;
    }
    const auto library = skills::SkillLibrary::load(shipped_dir());
    EXPECT_EQ(through_executor, by_hand(copy, {sg, sg}, 6, library)) << seed;
  }
  EXPECT_GT(successes, 0);  // the trained network does reach its targets
}

// A folder with the shipped GoTo alone, whatever else ships.
fs::path goto_only_dir() {
  const fs::path dir =
      fs::temp_directory_path() / ("vlmhrl_goto_only_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  fs::copy_file(shipped_dir() / "GoTo.safetensors", dir / "GoTo.safetensors",
                fs::copy_options::overwrite_existing);
  return dir;
}

TEST(PretrainedSkills, RejectsBadObservationsAndUnservedSubgoals) {
  const fs::path dir = goto_only_dir();
  const auto exec = load_pretrained_skills(dir);
  fs::remove_all(dir);
  env::Env e;
  env::make_level("PickupLocalR2")->reset(e, 1);
  env::SubgoalOracle oracle;
  const env::Subgoal& go = subgoal_with_text("go to the red ball");
  exec->begin_subgoal(go, go.text, true);
  const std::vector<uint8_t> short_obs(10);
  EXPECT_THROW(exec->act(e, short_obs, oracle), std::invalid_argument);
  const env::Subgoal& pick = subgoal_with_text("pick up the red ball");  // no Pickup skill
  EXPECT_THROW(exec->begin_subgoal(pick, pick.text, true), std::invalid_argument);
  // A level's check names the first subgoal without a skill.
  EXPECT_NO_THROW(exec->check_serves(std::vector<env::Subgoal>{go}));
  try {
    exec->check_serves(env::make_level("DiscoverHiddenBallBlueBoxR2")->subgoals());
    ADD_FAILURE() << "expected an error";
  } catch (const std::invalid_argument& err) {
    EXPECT_NE(std::string(err.what()).find("OpenBox"), std::string::npos) << err.what();
  }
}

TEST(PretrainedSkills, FactoryNamesAFolderWithoutSkills) {
  const fs::path empty =
      fs::temp_directory_path() / ("vlmhrl_no_skills_" + std::to_string(::getpid()));
  fs::create_directories(empty);
  try {
    make_skill_executor("pretrained", empty.string());
    ADD_FAILURE() << "expected an error";
  } catch (const std::runtime_error& err) {
    EXPECT_NE(std::string(err.what()).find(empty.string()), std::string::npos) << err.what();
  }
  fs::remove_all(empty);
  EXPECT_EQ(make_skill_executor("pretrained", shipped_dir().string())->name(), "pretrained");
}

}  // namespace
}  // namespace vlmhrl::agent

#endif  // VLMHRL_HAVE_SKILLS
