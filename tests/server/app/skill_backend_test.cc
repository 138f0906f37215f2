// The SKILL and BASELINE backends inside a real server on loopback: a SKILL job trains a
// skill checkpoint with its eval.csv, a BASELINE job trains on a testing level, and a cancelled
// job ends CANCELLED with its training state saved.
#include "vlmhrl/server_app/skill_backend.h"

#include "vlmhrl/server_app/skill_library_runner.h"

#include <gtest/gtest.h>

#include <thread>

#include "../test_support.h"
#include "vlmhrl/server/job_manager.h"
#include "vlmhrl/skills/checkpoint.h"

namespace vlmhrl::server_app {
namespace {

using testing::Running;
using testing::set_deadline;
namespace fs = std::filesystem;

// A tiny rollout shape: 2 environments x 20 steps per update.
server::ServerComponents components() {
  SkillBackendOptions o;
  o.procs = 2;
  o.frames_per_proc = 20;
  o.recurrence = 10;
  o.batch_size = 40;
  o.bc_batch_size = 20;
  o.confirm_episodes = 4;
  server::ServerComponents c;
  c.backends[server::TrainTarget::kSkill] =
      std::make_shared<SkillTrainingBackend>(server::TrainTarget::kSkill, o);
  c.backends[server::TrainTarget::kBaseline] =
      std::make_shared<SkillTrainingBackend>(server::TrainTarget::kBaseline, o);
  return c;
}

v1::TrainJob start(Running& r, const v1::TrainRequest& req) {
  grpc::ClientContext ctx;
  set_deadline(ctx);
  v1::TrainJob job;
  const grpc::Status st = r.training->Train(&ctx, req, &job);
  EXPECT_TRUE(st.ok()) << st.error_message();
  return job;
}

v1::TrainRequest request(v1::TrainTarget target, std::uint64_t frames) {
  v1::TrainRequest t;
  t.set_target(target);
  if (target == v1::TRAIN_TARGET_SKILL)
    t.set_skill("GoTo");
  else
    t.set_level(testing::kTask);
  t.set_frames(frames);
  t.set_eval_interval_frames(40);
  t.set_eval_episodes(2);
  return t;
}

TEST(SkillBackend, SkillJobWritesASkillCheckpointAndItsCurveAndInstallsIt) {
  const auto dir = testing::temp_dir("skill-backend");
  // RunSkill's library starts empty; any evaluated skill may be installed.
  SkillInstallOptions install;
  install.install_dir = dir / "installed";
  install.min_success = 0.0;
  auto library =
      std::make_shared<SkillLibraryRunner>(std::make_shared<skills::SkillLibrary>(), install);
  server::ServerComponents comp = components();
  comp.skills = library;
  Running r(testing::test_config(dir), std::move(comp));
  const v1::TrainJob done =
      testing::wait_job_end(r, start(r, request(v1::TRAIN_TARGET_SKILL, 80)).id());
  ASSERT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED) << done.error();
  EXPECT_EQ(done.progress().frames(), 80U);
  EXPECT_EQ(done.progress().iteration(), 2U);
  ASSERT_FALSE(done.checkpoint().empty());
  const fs::path ckpt = done.checkpoint();
  EXPECT_EQ(ckpt.filename(), "final.safetensors");
  EXPECT_TRUE(fs::exists(ckpt.parent_path() / "eval.csv"));
  skills::ACModel m;
  skills::Vocab v;
  const skills::Metadata meta = skills::load_checkpoint(ckpt, m, v);
  EXPECT_EQ(meta.at("skill"), "GoTo");
  EXPECT_EQ(meta.at("level"), "GoToLocalR2");

  // The finished job installed its skill: RunSkill serves it, and a copy survives a restart.
  EXPECT_NE(done.progress().message().find("installed GoTo"), std::string::npos)
      << done.progress().message();
  ASSERT_EQ(library->skills().size(), 1u);
  EXPECT_EQ(library->skill_for("go to the red ball"), "GoTo");
  EXPECT_EQ(fs::path(library->skills()[0].checkpoint), install.install_dir / "GoTo.safetensors");
  SkillLibraryRunner restarted(std::make_shared<skills::SkillLibrary>(), install);
  EXPECT_EQ(restarted.skill_for("go to the red ball"), "GoTo");
  // The same weights again do not beat themselves.
  EXPECT_NE(library->install("GoTo", done.checkpoint()).find("not installed"), std::string::npos);
  r.server->shutdown();
  fs::remove_all(dir);
}

TEST(SkillBackend, BaselineJobTrainsOnTheTestingLevelAndCancelsWithItsState) {
  const auto dir = testing::temp_dir("baseline-backend");
  Running r(testing::test_config(dir), components());
  const v1::TrainJob done =
      testing::wait_job_end(r, start(r, request(v1::TRAIN_TARGET_BASELINE, 40)).id());
  ASSERT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED) << done.error();
  EXPECT_EQ(done.progress().frames(), 40U);
  EXPECT_GE(done.progress().eval_success_rate(), 0.0);

  // A long job, cancelled once it has made progress.
  const v1::TrainJob job = start(r, request(v1::TRAIN_TARGET_BASELINE, 1'000'000));
  for (int waited = 0; waited < 120000 && testing::get_job(r, job.id()).progress().iteration() < 1;
       waited += 50)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  {
    grpc::ClientContext ctx;
    set_deadline(ctx);
    v1::CancelTrainJobRequest req;
    req.set_job_id(job.id());
    v1::TrainJob out;
    ASSERT_TRUE(r.training->CancelTrainJob(&ctx, req, &out).ok());
  }
  const v1::TrainJob cancelled = testing::wait_job_end(r, job.id());
  EXPECT_EQ(cancelled.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_LT(cancelled.progress().frames(), 1'000'000U);
  ASSERT_FALSE(cancelled.checkpoint().empty());
  EXPECT_EQ(fs::path(cancelled.checkpoint()).filename(), "state.safetensors");
  EXPECT_TRUE(fs::exists(cancelled.checkpoint()));
  r.server->shutdown();
  fs::remove_all(dir);
}

}  // namespace
}  // namespace vlmhrl::server_app
