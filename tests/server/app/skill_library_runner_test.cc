// RunSkill over the skill library: text -> subgoal mapping, which skills are served, and a
// session's steps (valid actions and probabilities, memory cleared by reset), with an
// untrained skill network added in memory (skills/pretrained/ ships none yet).
#include <gtest/gtest.h>

#ifdef VLMHRL_HAVE_SKILLS

#include <cmath>

#include "vlmhrl/env/levels.h"
#include "vlmhrl/server/convert.h"
#include "vlmhrl/server_app/skill_library_runner.h"

namespace vlmhrl::server_app {
namespace {

std::vector<server::Observation> episode_observations(int n) {
  auto level = env::make_level("GoToBallNeighborOpenRoomR2");
  env::Env e;
  level->reset(e, 3);
  std::vector<server::Observation> out;
  for (int i = 0; i < n; ++i) {
    server::Observation o;
    e.observe(o.grid.data());
    out.push_back(o);
    e.step(i % 3 == 0 ? env::Action::Left : env::Action::Forward);
  }
  return out;
}

TEST(SkillLibraryRunner, ServesLoadedSkillsStepByStep) {
  auto library = std::make_shared<skills::SkillLibrary>();
  skills::ACModel model(5);
  skills::Vocab vocab;
  library->add(env::Skill::GoTo, model, vocab, skills::SkillInfo{});
  SkillLibraryRunner runner(library);
  ASSERT_EQ(runner.skills().size(), 1U);
  EXPECT_EQ(runner.skills()[0].name, "GoTo");
  EXPECT_EQ(runner.skill_for("go to the red ball"), "GoTo");
  EXPECT_EQ(runner.skill_for("open the blue box"), "") << "OpenBox is not loaded";
  EXPECT_THROW(runner.open("OpenBox"), std::invalid_argument);

  auto session = runner.open("GoTo");
  const auto obs = episode_observations(6);
  std::vector<std::uint32_t> first;
  for (const auto& o : obs) {
    const server::SkillStep s = session->step("go to the red ball", o);
    EXPECT_LT(s.action, 7U);
    float sum = 0.0F;
    for (float p : s.action_probs) sum += p;
    EXPECT_NEAR(sum, 1.0F, 1e-4F);
    EXPECT_TRUE(std::isfinite(s.value));
    first.push_back(s.action);
  }
  session->reset();
  std::vector<std::uint32_t> again;
  for (const auto& o : obs) again.push_back(session->step("go to the red ball", o).action);
  EXPECT_EQ(first, again) << "reset clears the memory: the same inputs give the same actions";
  EXPECT_THROW(session->step("open the blue box", obs[0]), server::RpcError)
      << "a GoTo session does not run another skill's subgoal";
  server::Observation image;
  image.kind = server::Observation::Kind::kImage;
  EXPECT_THROW(session->step("go to the red ball", image), server::RpcError);
}

}  // namespace
}  // namespace vlmhrl::server_app

#else

TEST(SkillLibraryRunner, NeedsTheSkillsModule) {
  GTEST_SKIP() << "skills/ is not built";
}

#endif
