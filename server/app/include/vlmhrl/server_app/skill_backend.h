// The SKILL and BASELINE training backends: the skill trainer of skills/ (`vlmhrl-skills
// train`, `vlmhrl-baseline train`) run inside the server as a job.
//
// SKILL: the skill's basic level. Imitation (DAgger from the seen-cells expert) for the first
// bc_share of the frames, then BabyAI PPO with the paper's Table 2 settings; a job that
// warm-starts from init_checkpoint skips imitation. It stops early once a periodic evaluation
// and a confirmation run both reach target_success.
// BASELINE: the same network trained with PPO on primitive actions directly on the testing
// level, no imitation (the paper's baseline; its eval.csv plots beside the HRL curves).
//
// Files: the job's checkpoint_dir is the trainer's out_dir (state/best/final.safetensors,
// eval.csv, all written atomically), so a job interrupted by a shutdown or cancelled resumes
// from state.safetensors when run again with the same directory. Skills do not serve
// proposals: the result carries no policy, only the final weights. Shipping a skill stays an
// explicit step (`vlmhrl-skills eval --weights <dir>/final.safetensors --save-to
// skills/pretrained/<Skill>.safetensors`).
#pragma once

#include <string>

#include "vlmhrl/server/training.h"

namespace vlmhrl::server_app {

struct SkillBackendOptions {
  // Rollout shape (Table 2: 16 environments x 40 steps, BPTT 20, minibatch 640 frames).
  int procs = 16;
  int frames_per_proc = 40;
  int recurrence = 20;
  int batch_size = 640;
  int bc_batch_size = 160;
  double bc_share = 0.5;  // SKILL jobs without init_checkpoint: imitation share of the frames
  double target_success = 0.96;
  int confirm_episodes = 1000;
  double checkpoint_seconds = 60.0;
};

class SkillTrainingBackend final : public server::TrainingBackend {
 public:
  // target: kSkill or kBaseline.
  explicit SkillTrainingBackend(server::TrainTarget target, SkillBackendOptions options = {});

  server::TrainResult run(const server::TrainConfig& config, server::ProgressSink& sink,
                          const std::atomic<bool>& cancel) override;
  std::string describe() const override;

 private:
  server::TrainTarget target_;
  SkillBackendOptions options_;
};

}  // namespace vlmhrl::server_app
