// The training driver on a tiny configuration: a job warm-started from another checkpoint
// begins from its weights and vocabulary (and records it), trains, checkpoints, and a second
// run of the same job resumes instead of starting again.
#include "vlmhrl/skills/train_loop.h"

#include <gtest/gtest.h>

#include <unistd.h>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "vlmhrl/skills/checkpoint.h"
#include "vlmhrl/skills/library.h"
#include "vlmhrl/skills/trainer.h"

namespace vlmhrl::skills {
namespace {

namespace fs = std::filesystem;

double mean_abs_diff(ACModel& a, ACModel& b, const std::string& name) {
  auto& pa = a.params();
  auto& pb = b.params();
  const auto ta = pa.value(pa.at(name));
  const auto tb = pb.value(pb.at(name));
  double s = 0;
  for (int64_t i = 0; i < ta.numel(); ++i) s += std::abs(double(ta.data[i]) - tb.data[i]);
  return s / static_cast<double>(ta.numel());
}

// Two environments, 20 steps each, imitation throughout: one update is 40 frames.
TrainConfig tiny_pickup_config() {
  TrainConfig c;
  c.level = "PickupLocalR2";
  c.procs = 2;
  c.frames_per_proc = 20;
  c.recurrence = 10;
  c.batch_size = 40;
  c.bc_batch_size = 20;
  c.bc_frames = 1000;
  return c;
}

TEST(TrainLoop, WarmStartTrainsFromTheGivenWeightsAndResumes) {
  const fs::path dir =
      fs::temp_directory_path() / ("vlmhrl_skills_trainloop_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  // The "other skill": seed 21, a vocabulary that already knows some words.
  ACModel init(21);
  Vocab init_vocab;
  std::vector<int32_t> ids;
  init_vocab.encode("go to the red ball", ids);
  save_checkpoint(dir / "init.safetensors", init, init_vocab, {{"skill", "GoTo"}});

  TrainJob job;
  job.name = job.skill = "Pickup";
  job.config = tiny_pickup_config();
  job.frames = 40;  // one update
  job.eval_every = 1;
  job.eval_episodes = 2;
  job.out_dir = dir / "job";
  job.init_weights = dir / "init.safetensors";
  ASSERT_EQ(run_training(job), 0);

  ACModel trained;
  Vocab vocab;
  const Metadata meta = load_checkpoint(job.out_dir / "state.safetensors", trained, vocab);
  EXPECT_EQ(meta.at("init_weights"), "init.safetensors");
  EXPECT_EQ(meta.at("frames"), "40");
  ASSERT_GE(vocab.size(), 6);  // the init words first, then "pick", "up", ...
  for (int i = 0; i < init_vocab.size(); ++i) EXPECT_EQ(vocab.words()[i], init_vocab.words()[i]);
  EXPECT_NE(vocab.find("pick"), 0);
  // One update moves the weights a little away from the init; a fresh network is far away.
  ACModel fresh(job.config.seed);
  const double moved = mean_abs_diff(trained, init, "image_conv.1.weight");
  EXPECT_GT(moved, 0.0);
  EXPECT_LT(moved, 0.1 * mean_abs_diff(fresh, init, "image_conv.1.weight"));
  EXPECT_TRUE(fs::exists(job.out_dir / "final.safetensors"));
  EXPECT_TRUE(fs::exists(job.out_dir / "eval.csv"));

  // Re-running with a larger budget resumes at 40 frames (the init is not read again).
  job.frames = 80;
  ASSERT_EQ(run_training(job), 0);
  ACModel again;
  Vocab v2;
  const Metadata m2 = load_checkpoint(job.out_dir / "state.safetensors", again, v2);
  EXPECT_EQ(m2.at("frames"), "80");
  EXPECT_LT(mean_abs_diff(again, trained, "image_conv.1.weight"), moved * 10);
  fs::remove_all(dir);
}

// The expert's share of acting decays linearly to bc_expert_floor and stays there; a floor
// outside [0, 1] is refused.
TEST(Trainer, ExpertShareDecaysToItsFloor) {
  TrainConfig c = tiny_pickup_config();
  c.bc_expert_frames = 80;  // beta 1 at 0 frames, 0.5 at 40, 0 from 80 on
  c.bc_expert_floor = 0.25;
  ACModel model(3);
  Vocab vocab;
  Trainer tr(c, model, vocab);
  std::vector<double> betas;
  for (int u = 0; u < 4; ++u) betas.push_back(tr.update().beta);
  EXPECT_DOUBLE_EQ(betas[0], 1.0);
  EXPECT_DOUBLE_EQ(betas[1], 0.5);
  EXPECT_DOUBLE_EQ(betas[2], 0.25);
  EXPECT_DOUBLE_EQ(betas[3], 0.25);
  for (double bad : {-0.1, 1.5}) {
    TrainConfig b = c;
    b.bc_expert_floor = bad;
    ACModel m(3);
    Vocab v;
    EXPECT_THROW(Trainer(b, m, v), std::invalid_argument) << bad;
  }
}

TEST(TrainLoop, ReportsProgressAndStopsWithACheckpointWhenCancelled) {
  const fs::path dir =
      fs::temp_directory_path() / ("vlmhrl_skills_cancel_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  TrainJob job;
  job.name = "baseline";
  job.config.level = "GoToLocalR2";
  job.config.procs = 2;
  job.config.frames_per_proc = 20;
  job.config.recurrence = 10;
  job.config.batch_size = 40;
  job.frames = 200;
  job.eval_every = 2;
  job.eval_gate = 0.0;
  job.eval_episodes = 2;
  job.log_every = 0;
  job.out_dir = dir;
  std::atomic<bool> cancel{false};
  std::vector<TrainProgress> seen;
  job.cancel = &cancel;
  job.on_progress = [&](const TrainProgress& p) {
    seen.push_back(p);
    if (p.updates == 2) cancel = true;  // takes effect after the third update
  };
  ASSERT_EQ(run_training(job), kTrainingCancelled);
  ASSERT_EQ(seen.size(), 3u);
  EXPECT_EQ(seen[0].frames, 40);
  EXPECT_FALSE(seen[0].evaluated);
  EXPECT_TRUE(seen[1].evaluated);  // every second update
  EXPECT_EQ(seen[1].eval.episodes, 2);
  EXPECT_EQ(seen[2].checkpoint, dir / "state.safetensors");  // written on cancel
  EXPECT_GT(seen[2].frames_per_second, 0.0);
  ACModel m;
  Vocab v;
  EXPECT_EQ(load_checkpoint(dir / "state.safetensors", m, v).at("frames"), "120");
  EXPECT_FALSE(fs::exists(dir / "final.safetensors"));

  // Running it again continues at 120 frames and finishes the budget.
  cancel = false;
  seen.clear();
  job.on_progress = [&](const TrainProgress& p) { seen.push_back(p); };
  ASSERT_EQ(run_training(job), 0);
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.front().frames, 160);
  EXPECT_EQ(seen.back().frames, 200);
  EXPECT_TRUE(fs::exists(dir / "final.safetensors"));
  fs::remove_all(dir);
}

// A confirmation run keeps its weights in confirmed.safetensors with its result, whether or
// not it reaches the stop target: warm-started from the shipped OpenBox, a target of 1.0 is
// met by the 4-episode evaluation but not (here) by the 40-episode confirmation, so the job
// runs on to its budget; with a target of 0.5 the same job stops with them as final.
TEST(TrainLoop, KeepsTheBestConfirmationRunsWeights) {
  const fs::path shipped = SkillLibrary::default_dir() / "OpenBox.safetensors";
  if (!fs::exists(shipped)) GTEST_SKIP() << "no " << shipped;
  const fs::path dir =
      fs::temp_directory_path() / ("vlmhrl_skills_confirm_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  TrainJob job;
  job.name = job.skill = "OpenBox";
  job.config = tiny_pickup_config();
  job.config.level = "OpenBoxLocalR2";
  job.frames = 40;
  job.eval_every = 1;
  job.eval_gate = 0.0;
  job.eval_episodes = 4;
  job.confirm_episodes = 40;
  job.target_success = 1.0;
  job.log_every = 0;
  job.out_dir = dir;
  job.init_weights = shipped;
  ASSERT_EQ(run_training(job), 0);
  ACModel m;
  Vocab v;
  ASSERT_TRUE(fs::exists(dir / "confirmed.safetensors")) << "the evaluation did not reach 1.0";
  const Metadata first = load_checkpoint(dir / "confirmed.safetensors", m, v);
  EXPECT_EQ(first.at("eval_episodes"), "40");
  const double confirmed = std::stod(first.at("eval_success"));
  ASSERT_LT(confirmed, 1.0) << "all 40 confirmation episodes succeeded";
  EXPECT_GT(confirmed, 0.5);
  EXPECT_EQ(load_checkpoint(dir / "state.safetensors", m, v).at("status"), "done");

  // The same job with a target of 0.5 stops at its first confirmation, and its final weights
  // are the confirmed ones.
  fs::remove_all(dir);
  job.target_success = 0.5;
  ASSERT_EQ(run_training(job), 0);
  const Metadata final_meta = load_checkpoint(dir / "final.safetensors", m, v);
  EXPECT_EQ(final_meta.at("eval_episodes"), "40");
  EXPECT_EQ(final_meta.at("eval_success"), first.at("eval_success"));  // same seeds, same run
  EXPECT_EQ(load_checkpoint(dir / "confirmed.safetensors", m, v).at("eval_success"),
            first.at("eval_success"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace vlmhrl::skills
