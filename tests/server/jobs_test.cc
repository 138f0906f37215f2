// Training jobs through the wire: lifecycle with a test backend, publishing, cancel, watch
// streams, failures, persistence across restarts.
#include <gtest/gtest.h>

#include <thread>

#include "test_support.h"
#include "vlmhrl/server/job_manager.h"
#include "vlmhrl/server/policy_table.h"

namespace vlmhrl::server {
namespace {

using testing::Running;
using testing::set_deadline;
using testing::temp_dir;
using testing::test_config;
using testing::TestBackend;

v1::TrainRequest high_level(std::uint64_t frames = 1000) {
  v1::TrainRequest t;
  t.set_target(v1::TRAIN_TARGET_HIGH_LEVEL);
  t.set_level(testing::kTask);
  t.set_frames(frames);
  t.set_label("test");
  return t;
}

grpc::Status train(Running& r, const v1::TrainRequest& req, v1::TrainJob* job) {
  grpc::ClientContext ctx;
  set_deadline(ctx);
  return r.training->Train(&ctx, req, job);
}

// Polls until the job reaches `state` (bounded).
v1::TrainJob wait_for(Running& r, const std::string& id, v1::JobState state, int ms = 10000) {
  v1::TrainJob job;
  for (int waited = 0; waited < ms; waited += 10) {
    job = testing::get_job(r, id);
    if (job.state() == state) return job;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ADD_FAILURE() << id << " never reached " << v1::JobState_Name(state) << "; it is "
                << v1::JobState_Name(job.state());
  return job;
}

std::vector<v1::TrainProgress> watch(Running& r, const std::string& id, grpc::Status* status) {
  grpc::ClientContext ctx;
  set_deadline(ctx, 20000);
  v1::WatchTrainJobRequest req;
  req.set_job_id(id);
  auto reader = r.training->WatchTrainJob(&ctx, req);
  std::vector<v1::TrainProgress> out;
  v1::TrainProgress p;
  while (reader->Read(&p)) out.push_back(p);
  *status = reader->Finish();
  return out;
}

class JobsTest : public ::testing::Test {
 protected:
  std::filesystem::path dir = temp_dir("jobs");
  std::shared_ptr<TestBackend> backend = std::make_shared<TestBackend>();
  ServerComponents components() {
    ServerComponents c;
    c.backends[TrainTarget::kHighLevel] = backend;
    return c;
  }
  void TearDown() override { std::filesystem::remove_all(dir); }
};

TEST_F(JobsTest, SucceedsStreamsProgressAndPublishes) {
  backend->iterations = 5;
  backend->step_ms = 30;
  Running r(test_config(dir), components());
  EXPECT_EQ(r.server->policies().version(testing::kTask), 1U);
  v1::TrainJob job;
  ASSERT_TRUE(train(r, high_level(1000), &job).ok());
  EXPECT_TRUE(job.state() == v1::JOB_STATE_QUEUED || job.state() == v1::JOB_STATE_RUNNING);
  EXPECT_EQ(job.request().lr(), 1e-4F) << "defaults filled in";
  EXPECT_GT(job.created_unix_ms(), 0);
  grpc::Status st;
  const auto progress = watch(r, job.id(), &st);
  ASSERT_TRUE(st.ok()) << st.error_message();
  ASSERT_GE(progress.size(), 2U);
  EXPECT_EQ(progress.back().state(), v1::JOB_STATE_SUCCEEDED) << "ends after a terminal state";
  for (std::size_t i = 0; i + 1 < progress.size(); ++i) {
    EXPECT_LE(progress[i].frames(), progress[i + 1].frames());
    EXPECT_FALSE(progress[i].state() == v1::JOB_STATE_SUCCEEDED) << "one terminal message";
  }
  EXPECT_EQ(progress.back().frames(), 1000U);
  EXPECT_EQ(progress.back().target_frames(), 1000U);
  EXPECT_EQ(progress.back().iteration(), 5U);
  const v1::TrainJob done = testing::get_job(r, job.id());
  EXPECT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_GE(done.started_unix_ms(), done.created_unix_ms());
  EXPECT_GE(done.finished_unix_ms(), done.started_unix_ms());
  EXPECT_NE(done.checkpoint().find(job.id()), std::string::npos);
  EXPECT_EQ(done.progress().policy_version(), 2U);
  EXPECT_EQ(r.server->policies().version(testing::kTask), 2U) << "published for its level";
  EXPECT_EQ(r.server->policies().version(""), 1U) << "other tasks keep the default";
  // A watch of an ended job gets the final snapshot and ends.
  const auto again = watch(r, job.id(), &st);
  ASSERT_EQ(again.size(), 1U);
  EXPECT_EQ(again[0].state(), v1::JOB_STATE_SUCCEEDED);
}

TEST_F(JobsTest, CancelRunningAndQueuedJobs) {
  backend->iterations = 1000;
  backend->step_ms = 5;
  Running r(test_config(dir), components());  // one job worker
  v1::TrainJob first, second;
  ASSERT_TRUE(train(r, high_level(), &first).ok());
  ASSERT_TRUE(train(r, high_level(), &second).ok());
  wait_for(r, first.id(), v1::JOB_STATE_RUNNING);
  EXPECT_EQ(testing::get_job(r, second.id()).state(), v1::JOB_STATE_QUEUED);
  {
    grpc::ClientContext ctx;
    v1::CancelTrainJobRequest req;
    req.set_job_id(second.id());
    v1::TrainJob out;
    ASSERT_TRUE(r.training->CancelTrainJob(&ctx, req, &out).ok());
    EXPECT_EQ(out.state(), v1::JOB_STATE_CANCELLED);
  }
  {
    grpc::ClientContext ctx;
    v1::CancelTrainJobRequest req;
    req.set_job_id(first.id());
    v1::TrainJob out;
    ASSERT_TRUE(r.training->CancelTrainJob(&ctx, req, &out).ok());
  }
  const v1::TrainJob cancelled = wait_for(r, first.id(), v1::JOB_STATE_CANCELLED);
  EXPECT_FALSE(cancelled.checkpoint().empty()) << "it checkpointed before it stopped";
  EXPECT_LT(cancelled.progress().frames(), 1000U);
  EXPECT_EQ(r.server->policies().version(testing::kTask), 1U)
      << "a cancelled job publishes nothing";
  grpc::ClientContext ctx;
  v1::CancelTrainJobRequest req;
  req.set_job_id(first.id());
  v1::TrainJob out;
  const grpc::Status st = r.training->CancelTrainJob(&ctx, req, &out);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(st.error_message().find("already ended"), std::string::npos);
}

TEST_F(JobsTest, AFailingBackendEndsFailedWithItsMessage) {
  backend->fail_with = "diverged: value loss is NaN";
  Running r(test_config(dir), components());
  v1::TrainJob job;
  ASSERT_TRUE(train(r, high_level(), &job).ok());
  grpc::Status st;
  const auto progress = watch(r, job.id(), &st);
  ASSERT_FALSE(progress.empty());
  EXPECT_EQ(progress.back().state(), v1::JOB_STATE_FAILED);
  const v1::TrainJob failed = testing::get_job(r, job.id());
  EXPECT_EQ(failed.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(failed.error(), "diverged: value loss is NaN");
  // The manager keeps working after a failure.
  backend->fail_with.clear();
  ASSERT_TRUE(train(r, high_level(), &job).ok());
  wait_for(r, job.id(), v1::JOB_STATE_SUCCEEDED);
}

TEST_F(JobsTest, TargetsWithoutBackendAreRefused) {
  Running r(test_config(dir), components());
  v1::TrainRequest req;
  req.set_target(v1::TRAIN_TARGET_SKILL);
  req.set_skill("GoTo");
  v1::TrainJob job;
  const grpc::Status st = train(r, req, &job);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(st.error_message().find("SKILL"), std::string::npos);
  req.set_target(v1::TRAIN_TARGET_UNSPECIFIED);
  EXPECT_EQ(train(r, req, &job).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  grpc::Status ws;
  watch(r, "job-424242", &ws);
  EXPECT_EQ(ws.error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(JobsTest, ListNewestFirstAndFilterByState) {
  backend->iterations = 1;
  backend->step_ms = 1;
  Running r(test_config(dir), components());
  std::vector<std::string> ids;
  for (int i = 0; i < 3; ++i) {
    v1::TrainJob job;
    ASSERT_TRUE(train(r, high_level(), &job).ok());
    wait_for(r, job.id(), v1::JOB_STATE_SUCCEEDED);
    ids.push_back(job.id());
  }
  grpc::ClientContext ctx;
  v1::ListTrainJobsRequest req;
  req.set_limit(2);
  v1::ListTrainJobsResponse resp;
  ASSERT_TRUE(r.training->ListTrainJobs(&ctx, req, &resp).ok());
  ASSERT_EQ(resp.jobs_size(), 2);
  EXPECT_EQ(resp.jobs(0).id(), ids[2]);
  EXPECT_EQ(resp.jobs(1).id(), ids[1]);
  grpc::ClientContext ctx2;
  req.set_limit(0);
  req.add_states(v1::JOB_STATE_FAILED);
  ASSERT_TRUE(r.training->ListTrainJobs(&ctx2, req, &resp).ok());
  EXPECT_EQ(resp.jobs_size(), 0);
}

TEST_F(JobsTest, JobsSurviveARestartAndInterruptedOnesResume) {
  auto config = test_config(dir);
  backend->iterations = 1000;
  backend->step_ms = 5;
  std::string done_id, running_id;
  {
    auto quick = std::make_shared<TestBackend>();
    quick->iterations = 1;
    quick->step_ms = 1;
    ServerComponents comp;
    comp.backends[TrainTarget::kHighLevel] = quick;
    Running r(config, comp);
    v1::TrainJob job;
    ASSERT_TRUE(train(r, high_level(), &job).ok());
    wait_for(r, job.id(), v1::JOB_STATE_SUCCEEDED);
    done_id = job.id();
    quick->iterations = 1000;
    quick->step_ms = 5;
    ASSERT_TRUE(train(r, high_level(), &job).ok());
    running_id = job.id();
    wait_for(r, running_id, v1::JOB_STATE_RUNNING);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    r.server->shutdown();  // interrupts the running job at a checkpoint
  }
  backend->iterations = 2;
  Running r(config, components());
  EXPECT_EQ(testing::get_job(r, done_id).state(), v1::JOB_STATE_SUCCEEDED)
      << "job records are durable";
  const v1::TrainJob resumed = wait_for(r, running_id, v1::JOB_STATE_SUCCEEDED);
  EXPECT_TRUE(backend->saw_resume.load()) << "the resumed run got its checkpoint";
  EXPECT_EQ(resumed.request().label(), "test");
  // Ids keep counting after a restart.
  v1::TrainJob next;
  ASSERT_TRUE(train(r, high_level(), &next).ok());
  EXPECT_NE(next.id(), done_id);
  EXPECT_NE(next.id(), running_id);
  // The baseline's weights did not change, so neither did its version.
  EXPECT_EQ(r.server->policies().version(""), 1U);
}

TEST_F(JobsTest, PublishedPoliciesAreReloadedAtStart) {
  auto config = test_config(dir);
  backend->iterations = 1;
  backend->step_ms = 1;
  std::string checkpoint;
  {
    Running r(config, components());
    v1::TrainJob job;
    ASSERT_TRUE(train(r, high_level(), &job).ok());
    checkpoint = wait_for(r, job.id(), v1::JOB_STATE_SUCCEEDED).checkpoint();
    EXPECT_EQ(r.server->policies().version(testing::kTask), 2U);
  }
  {
    Running r(config, components());  // the backend cannot load: the default serves
    EXPECT_EQ(r.server->policies().version(testing::kTask), 1U);
  }
  backend->loadable = true;
  Running r(config, components());
  EXPECT_EQ(backend->loaded_checkpoint, checkpoint);
  EXPECT_EQ(r.server->policies().version(testing::kTask), 2U) << "the trained policy is back";
  EXPECT_EQ(r.server->policies().version(""), 1U) << "the unchanged baseline keeps its version";
}

TEST_F(JobsTest, ShutdownEndsWatchStreams) {
  backend->iterations = 100000;
  backend->step_ms = 5;
  auto r = std::make_unique<Running>(test_config(dir), components());
  v1::TrainJob job;
  ASSERT_TRUE(train(*r, high_level(), &job).ok());
  wait_for(*r, job.id(), v1::JOB_STATE_RUNNING);
  grpc::Status st;
  std::vector<v1::TrainProgress> seen;
  std::thread watcher([&] { seen = watch(*r, job.id(), &st); });
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const auto t0 = std::chrono::steady_clock::now();
  r->server->shutdown();
  watcher.join();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(5));
  EXPECT_FALSE(seen.empty());
}

TEST_F(JobsTest, QueuedPlusRunningJobsAreCappedWithARetryHint) {
  backend->hold = true;
  server::ServerConfig config = test_config(dir);
  config.max_train_jobs = 2;
  config.retry_pushback_ms = 750;
  Running r(config, components());
  v1::TrainJob first, second, third;
  ASSERT_TRUE(train(r, high_level(), &first).ok());
  ASSERT_TRUE(train(r, high_level(), &second).ok());
  grpc::ClientContext ctx;
  set_deadline(ctx);
  const grpc::Status refused = r.training->Train(&ctx, high_level(), &third);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(refused.error_message().find("max_train_jobs 2"), std::string::npos)
      << refused.error_message();
  const auto& trailers = ctx.GetServerTrailingMetadata();
  const auto hint = trailers.find("grpc-retry-pushback-ms");
  ASSERT_NE(hint, trailers.end());
  EXPECT_EQ(std::string(hint->second.data(), hint->second.size()), "750");
  // Once a job has ended there is room again.
  v1::TrainJob cancelled;
  grpc::ClientContext cancel_ctx;
  set_deadline(cancel_ctx);
  v1::CancelTrainJobRequest cancel;
  cancel.set_job_id(second.id());
  ASSERT_TRUE(r.training->CancelTrainJob(&cancel_ctx, cancel, &cancelled).ok());
  wait_for(r, second.id(), v1::JOB_STATE_CANCELLED);
  EXPECT_TRUE(train(r, high_level(), &third).ok());
  backend->hold = false;
}

TEST_F(JobsTest, TrainRefusesUnknownFieldsAndBadLabels) {
  Running r(test_config(dir), components());
  v1::TrainJob job;
  // Field 100 (varint 1) is not a TrainRequest field.
  v1::TrainRequest with_unknown = high_level();
  with_unknown.GetReflection()->MutableUnknownFields(&with_unknown)->AddVarint(100, 1);
  grpc::Status st = train(r, with_unknown, &job);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("field number 100"), std::string::npos) << st.error_message();
  v1::TrainRequest bad_label = high_level();
  bad_label.set_label("two\nlines");
  st = train(r, bad_label, &job);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("label"), std::string::npos);
  v1::TrainRequest late_eval = high_level(1000);
  late_eval.set_eval_interval_frames(5000);
  st = train(r, late_eval, &job);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("eval_interval_frames"), std::string::npos);
}

}  // namespace
}  // namespace vlmhrl::server
