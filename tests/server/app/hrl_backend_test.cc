// The HIGH_LEVEL backend inside a real server on loopback: a SIMULATED job trains the Flamingo
// policy with oracle skills, publishes versions that serve proposals, and its policy survives
// a restart; REPORTED and pretrained-LM jobs fail with messages that say why.
#include <gtest/gtest.h>

#include <thread>

#include "../test_support.h"
#include "vlmhrl/server/policy_table.h"
#include "vlmhrl/server_app/flamingo_policy.h"
#include "vlmhrl/server_app/hrl_backend.h"

namespace vlmhrl::server_app {
namespace {

using testing::Running;
using testing::set_deadline;

std::shared_ptr<const model::BpeTokenizer> tokenizer() {
  static const auto t = load_tokenizer("");
  return t;
}

server::ServerComponents components() {
  server::ServerComponents c;
  c.make_policy = [](std::uint64_t version) -> server::PolicyPtr {
    return std::make_shared<FlamingoSubgoalPolicy>(make_untrained_flamingo("small", 1), tokenizer(),
                                                   version, "small", "untrained");
  };
  c.backends[server::TrainTarget::kHighLevel] = std::make_shared<HrlTrainingBackend>(tokenizer());
  return c;
}

server::ServerConfig config(const std::filesystem::path& dir) {
  server::ServerConfig c = testing::test_config(dir);
  c.policy = "flamingo";
  return c;
}

v1::TrainRequest small_job(v1::ExperienceSource source = v1::EXPERIENCE_SOURCE_SIMULATED) {
  v1::TrainRequest t;
  t.set_target(v1::TRAIN_TARGET_HIGH_LEVEL);
  t.set_level(testing::kTask);
  t.set_source(source);
  t.set_history_mode(v1::HISTORY_MODE_ABSTRACT);
  t.set_frames(150);
  t.set_episodes_per_iteration(2);
  t.set_minibatch_episodes(2);
  t.set_epochs(1);
  t.set_eval_interval_frames(100);
  t.set_eval_episodes(2);
  return t;
}

v1::TrainJob wait_done(Running& r, const std::string& id, int ms = 240000) {
  v1::TrainJob job;
  for (int waited = 0; waited < ms; waited += 50) {
    grpc::ClientContext ctx;
    set_deadline(ctx);
    v1::GetTrainJobRequest req;
    req.set_job_id(id);
    EXPECT_TRUE(r.training->GetTrainJob(&ctx, req, &job).ok());
    if (job.state() >= v1::JOB_STATE_SUCCEEDED) return job;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ADD_FAILURE() << id << " did not end in time";
  return job;
}

v1::ProposeSubgoalResponse propose(Running& r) {
  v1::ProposeSubgoalRequest req = testing::propose_request("ep-x");
  req.set_history_mode(v1::HISTORY_MODE_ABSTRACT);
  req.set_greedy(true);
  grpc::ClientContext ctx;
  set_deadline(ctx, 20000);
  v1::ProposeSubgoalResponse resp;
  const grpc::Status st = r.subgoal->ProposeSubgoal(&ctx, req, &resp);
  EXPECT_TRUE(st.ok()) << st.error_message();
  return resp;
}

TEST(HrlBackend, SimulatedJobPublishesServesAndSurvivesARestart) {
  const auto dir = testing::temp_dir("hrl-backend");
  v1::ProposeSubgoalResponse before_restart;
  std::uint64_t published = 0;
  {
    Running r(config(dir), components());
    EXPECT_EQ(propose(r).policy_version(), 1U) << "the untrained model serves first";
    grpc::ClientContext ctx;
    set_deadline(ctx);
    v1::TrainJob job;
    ASSERT_TRUE(r.training->Train(&ctx, small_job(), &job).ok());
    const v1::TrainJob done = wait_done(r, job.id());
    ASSERT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED) << done.error();
    EXPECT_GE(done.progress().frames(), 150U);
    EXPECT_GE(done.progress().iteration(), 1U);
    EXPECT_GE(done.progress().eval_success_rate(), 0.0);
    EXPECT_LE(done.progress().eval_success_rate(), 1.0);
    EXPECT_NE(done.progress().message(), "");
    EXPECT_FALSE(done.checkpoint().empty());
    EXPECT_TRUE(std::filesystem::exists(done.checkpoint())) << done.checkpoint();
    EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(done.checkpoint()).parent_path() /
                                        "eval.csv"));
    published = done.progress().policy_version();
    EXPECT_EQ(published, 2U) << "the final policy, published at the end";
    EXPECT_EQ(r.server->policies().version(testing::kTask), published);
    EXPECT_EQ(r.server->policies().version(""), 1U) << "other tasks keep the default";
    before_restart = propose(r);
    EXPECT_EQ(before_restart.policy_version(), published);
    r.server->shutdown();
  }
  {
    Running r(config(dir), components());
    EXPECT_EQ(r.server->policies().version(testing::kTask), published) << "reloaded at start";
    const v1::ProposeSubgoalResponse after = propose(r);
    EXPECT_EQ(after.policy_version(), published);
    EXPECT_EQ(after.subgoal_id(), before_restart.subgoal_id());
    ASSERT_EQ(after.probs_size(), before_restart.probs_size());
    for (int i = 0; i < after.probs_size(); ++i) {
      EXPECT_FLOAT_EQ(after.probs(i), before_restart.probs(i)) << "same weights after reload";
    }
    EXPECT_GT(r.server->policies().version(""), published) << "versions are never reused";
  }
  std::filesystem::remove_all(dir);
}

TEST(HrlBackend, UnsupportedJobsFailWithAClearMessage) {
  const auto dir = testing::temp_dir("hrl-backend-unsupported");
  {
    Running r(config(dir), components());
    v1::TrainRequest reported = small_job(v1::EXPERIENCE_SOURCE_REPORTED);
    v1::TrainRequest tuned = small_job();
    tuned.set_lm_mode(v1::LM_MODE_FROZEN_ALL);
    for (const auto& [req, words] : {std::pair{reported, "REPORTED is not implemented"},
                                     std::pair{tuned, "pretrained GPT-2 weights"}}) {
      grpc::ClientContext ctx;
      set_deadline(ctx);
      v1::TrainJob job;
      ASSERT_TRUE(r.training->Train(&ctx, req, &job).ok());
      const v1::TrainJob done = wait_done(r, job.id(), 20000);
      EXPECT_EQ(done.state(), v1::JOB_STATE_FAILED);
      EXPECT_NE(done.error().find(words), std::string::npos) << done.error();
    }
    // SKILL has no backend in this server: refused at submission.
    v1::TrainRequest skill;
    skill.set_target(v1::TRAIN_TARGET_SKILL);
    skill.set_skill("GoTo");
    grpc::ClientContext ctx;
    set_deadline(ctx);
    v1::TrainJob job;
    const grpc::Status st = r.training->Train(&ctx, skill, &job);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << st.error_message();
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace vlmhrl::server_app
