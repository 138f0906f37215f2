// The HIGH_LEVEL training backend: `vlmhrl-train hrl` (agent::HrlTrainer, Algorithm 1) run
// inside the server as a job.
//
// Source SIMULATED: the server runs BabyAI episodes of the level itself with the skills it has
// ("oracle" = the env's privileged expert planner acting on each subgoal, an upper bound and
// NOT the paper's learned skills; "pretrained" once skills/pretrained/ holds trained skills).
// Source REPORTED: PPO on the episodes remote agents report (ReportSubgoalResult, stored in
// the server's database): finished, training-enabled episodes of the job's task that end after
// the job starts, episodes_per_iteration per update, each subgoal's log-probability and value
// as the agent reported them (the behaviour policy's; PPO's clipping bounds the update when
// that policy is older than the learner). No simulation and no evaluation: progress shows the
// reported return. With publish_during_training every update is published, so agents act with
// the newest policy; otherwise the final policy is published at the end. The learner starts
// from init_checkpoint, else from fresh weights seeded by the job's seed (the same weights as
// a server started with --model-seed equal to it), and resumes from its own policy.safetensors
// (the optimizer state restarts). Frames count the reported primitive steps used.
//
// Publishing: by default the final policy is published when the job ends. With
// publish_during_training, every evaluation that beats the best so far (the first evaluation,
// of the starting weights, sets the bar) is written to best.safetensors and published at
// once; the job then ends with the best policy serving, not necessarily the last one, and
// publishes nothing when no evaluation beat the start.
//
// Files: the job's checkpoint_dir is the trainer's out_dir (eval.csv, checkpoints/, and
// policy.safetensors, all written atomically by the trainer), so a job interrupted by a
// shutdown resumes from its latest checkpoint. Every published policy is a copy of the
// trainer's weights read back from a file (load, validate, swap happen in the PolicyTable).
#pragma once

#include <memory>
#include <string>

#include "vlmhrl/agent/model_api.h"
#include "vlmhrl/agent/trainer.h"
#include "vlmhrl/server/training.h"
#include "vlmhrl/server_app/flamingo_policy.h"

namespace vlmhrl::server_app {

struct HrlBackendOptions {
  std::string skills = "oracle";  // "oracle" | "pretrained"
  std::string skills_dir;         // pretrained skills ("" = skills/pretrained)
  std::string assets_dir;         // GPT-2 tokenizer files ("" = the build's model/assets/gpt2)
  EpisodeCacheOptions cache;      // for the policies it publishes
  double checkpoint_seconds = 60.0;
};

class HrlTrainingBackend final : public server::TrainingBackend {
 public:
  HrlTrainingBackend(std::shared_ptr<const agent::BpeTokenizer> tokenizer,
                     HrlBackendOptions options = {});

  server::TrainResult run(const server::TrainConfig& config, server::ProgressSink& sink,
                          const std::atomic<bool>& cancel) override;
  server::PolicyPtr load_policy(const std::string& checkpoint, std::uint64_t version) override;
  std::string describe() const override;

 private:
  // A finished simulated job's publication: by config.publish, comparing its final
  // evaluation with the served policy's on the same episodes; fills result.policy (when it
  // publishes) and result.publish_decision.
  void decide_publication(const server::TrainConfig& config, agent::HrlTrainer& trainer,
                          const agent::EvalStats& final_eval, std::uint64_t version,
                          server::TrainResult& result);
  server::TrainResult run_reported(const server::TrainConfig& config, server::ProgressSink& sink,
                                   const std::atomic<bool>& cancel);
  std::shared_ptr<const agent::BpeTokenizer> tokenizer_;
  HrlBackendOptions options_;
};

}  // namespace vlmhrl::server_app
