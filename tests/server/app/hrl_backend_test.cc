// The HIGH_LEVEL backend inside a real server on loopback: a SIMULATED job trains the Flamingo
// policy with oracle skills, publishes versions that serve proposals, and its policy survives
// a restart; a REPORTED job learns from episodes agents play and report over the wire;
// pretrained-LM jobs fail with a message that says why.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <thread>

#include "../test_support.h"
#include "vlmhrl/agent/observation_images.h"
#include "vlmhrl/agent/skill_executor.h"
#include "vlmhrl/agent/trainer.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/server/job_manager.h"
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

// An untrained small policy that reads 56x56 RGB images.
std::shared_ptr<const model::FlamingoPolicy> untrained_rgb() {
  agent::HrlTrainConfig c;
  c.observations = agent::VisionInput::kRgb;
  c.rgb_size = 56;
  return std::shared_ptr<const model::FlamingoPolicy>(
      model::FlamingoPolicy::create(agent::hrl_model_config(c), "", 1));
}

server::ServerComponents components(bool rgb = false) {
  server::ServerComponents c;
  c.make_policy = [rgb](std::uint64_t version) -> server::PolicyPtr {
    return std::make_shared<FlamingoSubgoalPolicy>(
        rgb ? untrained_rgb() : make_untrained_flamingo("small", 1), tokenizer(), version, "small",
        "untrained");
  };
  c.backends[server::TrainTarget::kHighLevel] = std::make_shared<HrlTrainingBackend>(tokenizer());
  c.unavailable[server::TrainTarget::kSkill] = "not served yet: no skill backend";
  return c;
}

server::ServerConfig config(const std::filesystem::path& dir) {
  server::ServerConfig c = testing::test_config(dir);
  c.policy = "flamingo";
  return c;
}

// A few iterations of a tiny job. The mechanics tests publish ALWAYS: whether so short a run
// beats the served policy is not what they check (AJobPublishesOnlyWhatBeatsTheServedPolicy is).
v1::TrainRequest small_job(v1::ExperienceSource source = v1::EXPERIENCE_SOURCE_SIMULATED,
                           v1::PublishMode publish = v1::PUBLISH_MODE_ALWAYS) {
  v1::TrainRequest t;
  t.set_publish(publish);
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
    const v1::TrainJob done = testing::wait_job_end(r, job.id());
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

v1::Observation obs_proto(const uint8_t* bytes) {
  v1::Observation o;
  o.mutable_symbolic()->set_grid(reinterpret_cast<const char*>(bytes), 147);
  return o;
}

// What a robot with a camera sends: the view rendered at 56x56, as raw RGB bytes.
v1::Observation image_proto(const uint8_t* bytes) {
  static const agent::ObservationImages images(untrained_rgb()->config());
  const std::vector<uint8_t> rgb = images.of(std::span<const uint8_t>(bytes, 147));
  v1::Observation o;
  v1::EncodedImage* im = o.mutable_image();
  im->set_data(reinterpret_cast<const char*>(rgb.data()), rgb.size());
  im->set_encoding(v1::IMAGE_ENCODING_RAW_RGB);
  im->set_width(56);
  im->set_height(56);
  return o;
}

// One episode played as vlmhrl-agent plays it: propose, run the oracle skill, report.
// Returns the number of reports acknowledged.
int play_episode(Running& r, const std::string& run_id, const std::string& episode_id,
                 std::uint64_t seed, bool training,
                 v1::Observation (*make_obs)(const uint8_t*) = obs_proto) {
  auto level = env::make_level(testing::kTask);
  env::Env e;
  level->reset(e, seed);
  v1::History h;
  h.set_goal(e.mission());
  uint8_t o0[147];
  e.observe(o0);
  *h.mutable_initial_observation() = make_obs(o0);
  agent::OracleSkillExecutor oracle;
  int previous = -1, acked = 0;
  double ret = 0.0;
  for (std::uint32_t seq = 0; seq < 40; ++seq) {
    v1::ProposeSubgoalRequest req;
    req.set_episode_id(episode_id);
    req.set_run_id(run_id);
    req.set_subgoal_seq(seq);
    req.mutable_task()->set_name(testing::kTask);
    *req.mutable_history() = h;
    req.set_history_mode(v1::HISTORY_MODE_ABSTRACT);
    req.set_training_enabled(training);
    v1::ProposeSubgoalResponse resp;
    {
      grpc::ClientContext ctx;
      set_deadline(ctx, 20000);
      if (!r.subgoal->ProposeSubgoal(&ctx, req, &resp).ok()) return acked;
    }
    const env::Subgoal& sg = level->subgoals().at(resp.subgoal_id());
    const agent::SubgoalRun run = agent::run_subgoal(e, sg, previous, oracle, 16);
    previous = sg.id;
    ret += run.last_reward;
    v1::SubgoalRecord* rec = h.add_subgoals();
    rec->set_subgoal_seq(seq);
    rec->set_subgoal_id(resp.subgoal_id());
    rec->set_subgoal_text(run.text);
    rec->set_skill(resp.skill());
    for (int k = 0; k < run.steps; ++k)
      *rec->add_observations() = make_obs(&run.observations[k * 147]);
    rec->set_status(run.outcome == agent::SubgoalOutcome::kSuccess ? v1::SUBGOAL_STATUS_SUCCESS
                    : run.outcome == agent::SubgoalOutcome::kFailure
                        ? v1::SUBGOAL_STATUS_FAILURE
                        : v1::SUBGOAL_STATUS_IN_PROGRESS);
    rec->set_reward(run.last_reward);
    rec->set_policy_version(resp.policy_version());
    rec->set_log_prob(resp.log_prob());
    rec->set_value(resp.value());
    v1::ReportSubgoalResultRequest rep;
    rep.set_episode_id(episode_id);
    rep.set_run_id(run_id);
    *rep.mutable_record() = *rec;
    if (seq == 0) {
      v1::EpisodeStart* st = rep.mutable_start();
      st->mutable_task()->set_name(testing::kTask);
      st->set_goal(h.goal());
      *st->mutable_initial_observation() = h.initial_observation();
      st->set_history_mode(v1::HISTORY_MODE_ABSTRACT);
    }
    rep.set_episode_done(run.episode_done);
    rep.set_episode_return(ret);
    rep.set_training_enabled(training);
    v1::ReportSubgoalResultResponse ack;
    grpc::ClientContext ctx;
    set_deadline(ctx);
    const grpc::Status s = r.subgoal->ReportSubgoalResult(&ctx, rep, &ack);
    EXPECT_TRUE(s.ok()) << s.error_message();
    if (!s.ok()) return acked;
    ++acked;
    if (run.episode_done) break;
  }
  return acked;
}

// Starts a job and waits until it runs.
v1::TrainJob start_running(Running& r, const v1::TrainRequest& req) {
  grpc::ClientContext ctx;
  set_deadline(ctx);
  v1::TrainJob job;
  const grpc::Status st = r.training->Train(&ctx, req, &job);
  EXPECT_TRUE(st.ok()) << st.error_message();
  for (int waited = 0;
       waited < 100 && r.server->jobs().get(job.id())->state() != v1::JOB_STATE_RUNNING; ++waited) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  return job;
}

TEST(HrlBackend, ReportedJobLearnsFromTheAgentsReports) {
  const auto dir = testing::temp_dir("hrl-backend-reported");
  {
    Running r(config(dir), components());
    // Played before the job starts: not used (another policy's experience).
    EXPECT_GT(play_episode(r, "run-a", "before", 1, true), 0);
    v1::TrainRequest req = small_job(v1::EXPERIENCE_SOURCE_REPORTED);
    req.set_publish_during_training(true);
    req.set_seed(7);  // fresh weights of this seed would not be the served (seed 1) policy
    const v1::TrainJob job = start_running(r, req);
    int episodes = 0;
    for (; episodes < 60; ++episodes) {
      const auto state = r.server->jobs().get(job.id())->state();
      if (state >= v1::JOB_STATE_SUCCEEDED) break;
      // Evaluation episodes (training disabled) are not learned from.
      play_episode(r, "run-b", "eval-" + std::to_string(episodes), 500 + episodes, false);
      EXPECT_GT(play_episode(r, "run-b", "ep-" + std::to_string(episodes), 100 + episodes, true),
                0);
    }
    const v1::TrainJob done = testing::wait_job_end(r, job.id(), 60000);
    ASSERT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED) << done.error();
    EXPECT_GE(done.progress().frames(), 150U);
    EXPECT_GE(done.progress().iteration(), 1U);
    EXPECT_NE(done.progress().message().find("succeeded"), std::string::npos);
    const std::uint64_t published = done.progress().policy_version();
    EXPECT_GE(published, 2U) << "every update published";
    EXPECT_EQ(r.server->policies().version(testing::kTask), published);
    EXPECT_EQ(propose(r).policy_version(), published);
    EXPECT_TRUE(std::filesystem::exists(done.checkpoint())) << done.checkpoint();
    // Frames count only the training episodes reported after the job started, in whole
    // updates of 2 episodes: at most the frames of the episodes played meanwhile.
    EXPECT_LE(done.progress().iteration(), static_cast<std::uint64_t>(episodes / 2 + 1));
    // It started from the served policy's weights, written next to its checkpoints.
    const auto start =
        std::filesystem::path(done.checkpoint()).parent_path() / "served-policy-v1.safetensors";
    ASSERT_TRUE(std::filesystem::exists(start)) << start;
    const auto written = model::FlamingoPolicy::from_checkpoint(start);
    const auto seed1 = make_untrained_flamingo("small", 1);  // what components() serves
    const model::ParamStore& a = written->params();
    const model::ParamStore& b = seed1->params();
    ASSERT_EQ(a.count(), b.count());
    for (model::ParamStore::Id id = 0; id < static_cast<model::ParamStore::Id>(a.count()); ++id) {
      const auto x = a.values(id), y = b.values(id);
      ASSERT_TRUE(std::equal(x.begin(), x.end(), y.begin(), y.end())) << a.info(id).name;
    }
  }
  std::filesystem::remove_all(dir);
}

// A served policy that reads images learns from robots that report camera frames alone.
TEST(HrlBackend, AReportedJobOnPixelsLearnsFromImageReports) {
  const auto dir = testing::temp_dir("hrl-backend-reported-rgb");
  {
    Running r(config(dir), components(/*rgb=*/true));
    v1::TrainRequest req = small_job(v1::EXPERIENCE_SOURCE_REPORTED);
    const v1::TrainJob job = start_running(r, req);
    // Episodes until the job has its frames (under load the job may start counting late).
    const auto t0 = std::chrono::steady_clock::now();
    for (int episodes = 0; std::chrono::steady_clock::now() - t0 < std::chrono::seconds(90);
         ++episodes) {
      if (r.server->jobs().get(job.id())->state() >= v1::JOB_STATE_SUCCEEDED) break;
      EXPECT_GT(play_episode(r, "run-rgb", "ep-" + std::to_string(episodes), 100 + episodes, true,
                             image_proto),
                0);
    }
    const v1::TrainJob done = testing::wait_job_end(r, job.id(), 60000);
    ASSERT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED) << done.error();
    EXPECT_GE(done.progress().frames(), 150U);
    EXPECT_GE(done.progress().policy_version(), 2U);
    const auto trained = model::FlamingoPolicy::from_checkpoint(done.checkpoint());
    EXPECT_EQ(trained->config().vision.input, agent::VisionInput::kRgb);
    // The published policy still answers camera frames.
    EXPECT_GT(play_episode(r, "run-rgb", "after", 7, false, image_proto), 0);
  }
  std::filesystem::remove_all(dir);
}

TEST(HrlBackend, AJobInterruptedByShutdownResumesFromItsCheckpoint) {
  const auto dir = testing::temp_dir("hrl-backend-resume");
  std::string id;
  std::uint64_t iterations_at_stop = 0;
  {
    Running r(config(dir), components());
    v1::TrainRequest req = small_job();
    req.set_frames(600);
    grpc::ClientContext ctx;
    set_deadline(ctx);
    v1::TrainJob job;
    ASSERT_TRUE(r.training->Train(&ctx, req, &job).ok());
    id = job.id();
    // Stop the server once the job has done at least two iterations.
    for (int waited = 0; waited < 2400; ++waited) {
      if (r.server->jobs().get(id)->progress().iteration() >= 2) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    r.server->shutdown();
    const auto j = r.server->jobs().get(id);
    EXPECT_EQ(j->state(), v1::JOB_STATE_QUEUED) << "interrupted jobs stay resumable";
    iterations_at_stop = j->progress().iteration();
    EXPECT_GE(iterations_at_stop, 2U);
    EXPECT_LT(j->progress().frames(), 600U) << "stopped before the end";
    EXPECT_TRUE(std::filesystem::exists(dir / "checkpoints" / id / "checkpoints" / "latest"));
  }
  {
    Running r(config(dir), components());
    // Resumed, not restarted: no snapshot of the second run reports fewer iterations than
    // were done before the stop (a fresh start would report iteration 0 or 1 first).
    std::uint64_t min_iteration = ~0ULL;
    v1::TrainJob done;
    for (int waited = 0; waited < 12000; ++waited) {
      done = *r.server->jobs().get(id);
      if (done.state() == v1::JOB_STATE_RUNNING && done.progress().message() != "running") {
        min_iteration = std::min<std::uint64_t>(min_iteration, done.progress().iteration());
      }
      if (done.state() >= v1::JOB_STATE_SUCCEEDED) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ASSERT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED) << done.error();
    EXPECT_GE(done.progress().frames(), 600U);
    EXPECT_GE(min_iteration, iterations_at_stop);
    EXPECT_GT(done.progress().iteration(), iterations_at_stop);
    EXPECT_EQ(r.server->policies().version(testing::kTask), done.progress().policy_version());
  }
  std::filesystem::remove_all(dir);
}

v1::TrainJob run_job(Running& r, const v1::TrainRequest& request) {
  grpc::ClientContext ctx;
  set_deadline(ctx);
  v1::TrainJob job;
  EXPECT_TRUE(r.training->Train(&ctx, request, &job).ok());
  return testing::wait_job_end(r, job.id());
}

TEST(HrlBackend, AJobPublishesOnlyWhatBeatsTheServedPolicy) {
  const auto dir = testing::temp_dir("hrl-publish");
  Running r(config(dir), components());
  // ALWAYS: published whatever the evaluations say.
  const v1::TrainJob first = run_job(r, small_job());
  ASSERT_EQ(first.state(), v1::JOB_STATE_SUCCEEDED) << first.error();
  EXPECT_EQ(first.progress().policy_version(), 2U);
  EXPECT_EQ(first.publish_decision().rfind("published v2: publish ALWAYS; its evaluation ", 0), 0U)
      << first.publish_decision();
  ASSERT_EQ(r.server->policies().version(testing::kTask), 2U);
  // IF_BETTER from the served policy's own weights with a learning rate too small to move
  // them: the same weights on the same episodes score the same, which is not better.
  v1::TrainRequest same = small_job(v1::EXPERIENCE_SOURCE_SIMULATED, v1::PUBLISH_MODE_IF_BETTER);
  same.set_init_checkpoint(first.checkpoint());
  same.set_lr(1e-30F);
  const v1::TrainJob second = run_job(r, same);
  ASSERT_EQ(second.state(), v1::JOB_STATE_SUCCEEDED) << second.error();
  EXPECT_EQ(second.progress().policy_version(), 0U) << second.publish_decision();
  EXPECT_EQ(r.server->policies().version(testing::kTask), 2U);
  const std::string& d = second.publish_decision();
  EXPECT_EQ(d.rfind("not published: its evaluation ", 0), 0U) << d;
  EXPECT_NE(d.find("does not beat the served v2's"), std::string::npos) << d;
  EXPECT_NE(d.find("on the same 2 episodes"), std::string::npos) << d;
  // The two returns named are equal: the same weights were compared.
  double ours = -1, theirs = -2;
  ASSERT_EQ(std::sscanf(d.c_str(), "not published: its evaluation %lf", &ours), 1) << d;
  ASSERT_EQ(std::sscanf(d.c_str() + d.find("served v2's ") + 12, "%lf", &theirs), 1) << d;
  EXPECT_EQ(ours, theirs) << d;
  EXPECT_NE(second.progress().message().find(d), std::string::npos)
      << "the job's last message carries the decision";
  // NEVER: nothing published, the checkpoint stays.
  const v1::TrainJob third =
      run_job(r, small_job(v1::EXPERIENCE_SOURCE_SIMULATED, v1::PUBLISH_MODE_NEVER));
  ASSERT_EQ(third.state(), v1::JOB_STATE_SUCCEEDED) << third.error();
  EXPECT_EQ(third.progress().policy_version(), 0U);
  EXPECT_EQ(third.publish_decision().rfind("not published (publish NEVER)", 0), 0U)
      << third.publish_decision();
  EXPECT_EQ(r.server->policies().version(testing::kTask), 2U);
  r.server->shutdown();
  std::filesystem::remove_all(dir);
}

TEST(HrlBackend, UnsupportedJobsFailWithAClearMessage) {
  const auto dir = testing::temp_dir("hrl-backend-unsupported");
  {
    Running r(config(dir), components());
    v1::TrainRequest tuned = small_job();
    tuned.set_lm_mode(v1::LM_MODE_FROZEN_ALL);
    for (const auto& [req, words] : {std::pair{tuned, "pretrained GPT-2 weights"}}) {
      grpc::ClientContext ctx;
      set_deadline(ctx);
      v1::TrainJob job;
      ASSERT_TRUE(r.training->Train(&ctx, req, &job).ok());
      const v1::TrainJob done = testing::wait_job_end(r, job.id(), 20000);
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
    EXPECT_NE(st.error_message().find("SKILL: not served yet: no skill backend"), std::string::npos)
        << st.error_message();
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace vlmhrl::server_app
