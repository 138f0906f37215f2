// A robot team's own task, declared in a task file: listed by GetServerInfo, served by a
// policy of its own (one actor output per subgoal), its goals and history mode enforced, and
// learned from scripted reports alone (no simulator): rewards that favour one subgoal make
// the published policy prefer it, and that policy is served again after a restart.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <thread>

#include "../test_support.h"
#include "vlmhrl/server/job_manager.h"
#include "vlmhrl/server/policy_table.h"
#include "vlmhrl/server_app/flamingo_policy.h"
#include "vlmhrl/server_app/hrl_backend.h"
#include "vlmhrl/server_app/task_policy.h"

namespace vlmhrl::server_app {
namespace {

using testing::Running;
using testing::set_deadline;

constexpr const char* kSort = "SortParcel";
constexpr const char* kGoal = "sort the parcel";

std::shared_ptr<const model::BpeTokenizer> tokenizer() {
  static const auto t = load_tokenizer("");
  return t;
}

std::filesystem::path write_task_file(const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  const auto path = dir / "tasks.json";
  std::ofstream(path) << R"({"tasks": {"SortParcel": {
      "goals": ["sort the parcel", "sort the letter"],
      "subgoals": [{"text": "scan the label", "skill": "Scan"},
                   {"text": "push it left", "skill": "Push"},
                   {"text": "push it right", "skill": "Push"}],
      "history_mode": "abstract", "observations": "symbolic", "model_seed": 3}}})";
  return path;
}

server::ServerConfig config(const std::filesystem::path& dir) {
  server::ServerConfig c = testing::test_config(dir);
  c.policy = "flamingo";
  c.task_files = {write_task_file(dir).string()};
  return c;
}

server::ServerComponents components() {
  server::ServerComponents c;
  c.make_policy = [](std::uint64_t version) -> server::PolicyPtr {
    return std::make_shared<FlamingoSubgoalPolicy>(make_untrained_flamingo("small", 1), tokenizer(),
                                                   version, "small", "untrained");
  };
  c.make_task_policy = [](const server::TaskSpec& task, std::uint64_t version) {
    return make_task_policy(task, version, tokenizer());
  };
  c.backends[server::TrainTarget::kHighLevel] = std::make_shared<HrlTrainingBackend>(tokenizer());
  return c;
}

v1::ProposeSubgoalRequest ask(const std::string& episode, bool greedy,
                              const std::string& goal = kGoal) {
  v1::ProposeSubgoalRequest req;
  req.set_episode_id(episode);
  req.set_run_id("robot-1");
  req.mutable_task()->set_name(kSort);
  req.mutable_history()->set_goal(goal);
  *req.mutable_history()->mutable_initial_observation() = testing::symbolic_obs();
  req.set_greedy(greedy);
  req.set_training_enabled(!greedy);
  return req;
}

grpc::Status propose(Running& r, const v1::ProposeSubgoalRequest& req,
                     v1::ProposeSubgoalResponse* resp) {
  grpc::ClientContext ctx;
  set_deadline(ctx, 20000);
  return r.subgoal->ProposeSubgoal(&ctx, req, resp);
}

// One scripted one-subgoal episode: the robot runs what the policy proposes; the favoured
// subgoal pays +1 and any other -1. With returns of +-1 every sample's advantage has the
// right sign whatever the value head estimates, so the job cannot drift to another subgoal
// while the favoured one is rarely sampled (a 0/1 reward left that to luck and timing).
// Returns whether both calls succeeded.
bool play(Running& r, const std::string& episode, std::uint32_t favoured) {
  const v1::ProposeSubgoalRequest req = ask(episode, /*greedy=*/false);
  v1::ProposeSubgoalResponse resp;
  if (!propose(r, req, &resp).ok()) return false;
  const bool paid = resp.subgoal_id() == favoured;
  v1::ReportSubgoalResultRequest rep;
  rep.set_episode_id(episode);
  rep.set_run_id("robot-1");
  v1::SubgoalRecord* rec = rep.mutable_record();
  rec->set_subgoal_seq(0);
  rec->set_subgoal_id(resp.subgoal_id());
  rec->set_subgoal_text(resp.subgoal_text());
  rec->set_skill(resp.skill());
  rec->set_end_step(2);
  for (int i = 0; i < 2; ++i) *rec->add_observations() = testing::symbolic_obs();
  rec->set_status(paid ? v1::SUBGOAL_STATUS_SUCCESS : v1::SUBGOAL_STATUS_FAILURE);
  rec->set_reward(paid ? 1.0 : -1.0);
  rec->set_policy_version(resp.policy_version());
  rec->set_log_prob(resp.log_prob());
  rec->set_value(resp.value());
  v1::EpisodeStart* start = rep.mutable_start();
  start->mutable_task()->set_name(kSort);
  start->set_goal(kGoal);
  *start->mutable_initial_observation() = req.history().initial_observation();
  rep.set_episode_done(true);
  rep.set_episode_return(paid ? 1.0 : -1.0);
  rep.set_training_enabled(true);
  v1::ReportSubgoalResultResponse ack;
  grpc::ClientContext ctx;
  set_deadline(ctx);
  return r.subgoal->ReportSubgoalResult(&ctx, rep, &ack).ok();
}

v1::ServerInfo server_info(Running& r) {
  grpc::ClientContext ctx;
  set_deadline(ctx);
  v1::ServerInfo info;
  EXPECT_TRUE(r.subgoal->GetServerInfo(&ctx, v1::GetServerInfoRequest(), &info).ok());
  return info;
}

TEST(DeclaredTask, IsListedServedByItsOwnPolicyAndKeepsItsRules) {
  const auto dir = testing::temp_dir("declared-task");
  {
    Running r(config(dir), components());
    const v1::ServerInfo info = server_info(r);
    const v1::TaskInfo* sort = nullptr;
    for (const v1::TaskInfo& t : info.tasks()) {
      if (t.name() == kSort) sort = &t;
      if (t.name() == testing::kTask) {
        EXPECT_FALSE(t.declared());
      }
    }
    ASSERT_NE(sort, nullptr) << "the task file's task is listed";
    EXPECT_TRUE(sort->declared());
    ASSERT_EQ(sort->goals_size(), 2);
    EXPECT_EQ(sort->goals(0), kGoal);
    EXPECT_EQ(sort->history_mode(), v1::HISTORY_MODE_ABSTRACT);
    ASSERT_EQ(sort->subgoals_size(), 3);
    EXPECT_EQ(sort->subgoals(2).text(), "push it right");
    EXPECT_EQ(sort->subgoals(2).skill(), "Push");
    EXPECT_TRUE(sort->observations().symbolic());
    EXPECT_FALSE(sort->observations().images());
    EXPECT_EQ(sort->model().preset(), "small");
    EXPECT_EQ(sort->model().history_mode(), v1::HISTORY_MODE_ABSTRACT);
    EXPECT_GT(sort->model().parameters(), 0U);
    EXPECT_NE(sort->policy_version(), info.policy_version()) << "its own policy, not the default";

    v1::ProposeSubgoalResponse resp;
    grpc::Status st = propose(r, ask("ep-ok", true), &resp);
    ASSERT_TRUE(st.ok()) << st.error_message();
    EXPECT_EQ(resp.probs_size(), 3);
    EXPECT_EQ(resp.policy_version(), sort->policy_version());
    EXPECT_EQ(resp.skill(), resp.subgoal_id() == 0 ? "Scan" : "Push");

    st = propose(r, ask("ep-goal", true, "fetch the mug"), &resp);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(st.error_message().find("is not a goal of task SortParcel"), std::string::npos)
        << st.error_message();
    EXPECT_NE(st.error_message().find("\"sort the letter\""), std::string::npos);

    v1::ProposeSubgoalRequest full = ask("ep-full", true);
    full.set_history_mode(v1::HISTORY_MODE_FULL);
    st = propose(r, full, &resp);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(st.error_message().find("declared with history mode ABSTRACT"), std::string::npos)
        << st.error_message();

    // Its subgoals are the robot's: a custom list cannot borrow them for the default policy.
    v1::ProposeSubgoalRequest borrowed = testing::propose_request("ep-borrow");
    borrowed.mutable_task()->mutable_custom()->add_subgoals("push it left");
    st = propose(r, borrowed, &resp);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();

    // No simulator plays it: only REPORTED HIGH_LEVEL jobs train it.
    v1::TrainRequest sim;
    sim.set_target(v1::TRAIN_TARGET_HIGH_LEVEL);
    sim.set_level(kSort);
    v1::TrainJob job;
    grpc::ClientContext ctx;
    set_deadline(ctx);
    st = r.training->Train(&ctx, sim, &job);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_NE(st.error_message().find("source REPORTED"), std::string::npos) << st.error_message();
  }
  std::filesystem::remove_all(dir);
}

TEST(DeclaredTask, AReportedJobLearnsTheSubgoalTheReportsFavour) {
  const auto dir = testing::temp_dir("declared-task-learns");
  v1::ProposeSubgoalResponse trained;
  {
    Running r(config(dir), components());
    v1::ProposeSubgoalResponse before;
    ASSERT_TRUE(propose(r, ask("probe-before", true), &before).ok());
    // The reports favour the subgoal the fresh policy likes least.
    const auto least = std::min_element(before.probs().begin(), before.probs().end());
    const auto favoured = static_cast<std::uint32_t>(least - before.probs().begin());
    v1::TrainRequest req;
    req.set_target(v1::TRAIN_TARGET_HIGH_LEVEL);
    req.set_level(kSort);
    req.set_source(v1::EXPERIENCE_SOURCE_REPORTED);
    req.set_frames(480);  // 30 updates of 8 two-frame episodes
    req.set_episodes_per_iteration(8);
    req.set_minibatch_episodes(8);
    req.set_epochs(4);
    req.set_lr(1e-3F);
    // The robots play each update as it is published: PPO moves a policy only so far from the
    // one that played its episodes.
    req.set_publish_during_training(true);
    grpc::ClientContext ctx;
    set_deadline(ctx);
    v1::TrainJob job;
    const grpc::Status st = r.training->Train(&ctx, req, &job);
    ASSERT_TRUE(st.ok()) << st.error_message();
    EXPECT_EQ(job.request().history_mode(), v1::HISTORY_MODE_ABSTRACT) << "the task's own mode";
    while (r.server->jobs().get(job.id())->state() != v1::JOB_STATE_RUNNING) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    const auto t0 = std::chrono::steady_clock::now();
    for (int e = 0; std::chrono::steady_clock::now() - t0 < std::chrono::seconds(200); ++e) {
      if (r.server->jobs().get(job.id())->state() >= v1::JOB_STATE_SUCCEEDED) break;
      ASSERT_TRUE(play(r, "ep-" + std::to_string(e), favoured));
    }
    const v1::TrainJob done = testing::wait_job_end(r, job.id(), 60000);
    ASSERT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED) << done.error();
    EXPECT_GE(done.progress().frames(), 480U);
    ASSERT_GT(done.progress().policy_version(), before.policy_version()) << done.publish_decision();
    EXPECT_EQ(r.server->policies().version(kSort), done.progress().policy_version());
    ASSERT_TRUE(propose(r, ask("probe-after", true), &trained).ok());
    EXPECT_EQ(trained.policy_version(), done.progress().policy_version());
    std::printf("favoured subgoal %u: probability %.3f before, %.3f after %llu updates\n", favoured,
                before.probs(favoured), trained.probs(favoured),
                static_cast<unsigned long long>(done.progress().iteration()));
    EXPECT_EQ(trained.subgoal_id(), favoured);
    EXPECT_GT(trained.probs(favoured), 0.8F) << "before: " << before.probs(favoured);
    const auto model = model::FlamingoPolicy::from_checkpoint(done.checkpoint());
    EXPECT_EQ(model->config().heads.num_actions, 3) << "one actor output per subgoal";
    r.server->shutdown();
  }
  {
    Running r(config(dir), components());
    v1::ProposeSubgoalResponse again;
    ASSERT_TRUE(propose(r, ask("probe-restart", true), &again).ok());
    EXPECT_EQ(again.policy_version(), trained.policy_version()) << "reloaded at start";
    EXPECT_EQ(again.subgoal_id(), trained.subgoal_id());
    ASSERT_EQ(again.probs_size(), trained.probs_size());
    for (int i = 0; i < again.probs_size(); ++i) EXPECT_FLOAT_EQ(again.probs(i), trained.probs(i));
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace vlmhrl::server_app
