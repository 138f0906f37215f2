// The high-level trainer (Algorithm 1): N episodes per iteration collected with the
// incremental Flamingo path, per-subgoal GAE, K epochs of minibatch PPO (Eq. 1), periodic
// greedy evaluation on fixed seeds, a CSV log, atomic checkpoints and resume.
//
// Files in out_dir:
//   eval.csv       frames,return_mean,return_std,success_rate,policy_loss,value_loss,entropy,fps,
//                  train_return,train_success,eval_subgoals,eval_frames,capacity_hits_train,
//                  capacity_hits_eval
//                  (one row per evaluation, the first at frame 0; returns are raw env returns,
//                  success = return > 0; loss terms, entropy and the sampled training return and
//                  success are averaged over the iterations since the last row; capacity hits
//                  count the episodes cut at the model's image or token capacity, training ones
//                  since the last row and those of this evaluation)
//   checkpoints/iter-<n>/{policy,train}.safetensors and checkpoints/latest (its name):
//                  the policy (weights + BatchNorm statistics + config), the Adam state, the
//                  counters and the RNG state. A checkpoint directory is complete before
//                  `latest` (written atomically) names it; the two newest are kept.
//   policy.safetensors  the latest policy alone (FlamingoPolicy::from_checkpoint loads it).
// Seeds: training episode e uses mix_seed(seed, e) mod 1e9 for its level and samples its
// subgoals from its own generator (mix_seed(seed ^ a constant, e)), so a run's episodes do not
// depend on how many processes collect them; evaluation episode i uses eval_seed_base + i
// (1e9 + i by default), so the two never overlap. The update's shuffles draw from the run's
// generator (saved in checkpoints).
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "vlmhrl/agent/action_space.h"
#include "vlmhrl/agent/ppo.h"
#include "vlmhrl/agent/rng.h"
#include "vlmhrl/agent/rollout.h"
#include "vlmhrl/agent/skill_executor.h"
#include "vlmhrl/base/communicator.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/model/bpe_tokenizer.h"
#include "vlmhrl/model/flamingo/config.h"
#include "vlmhrl/model/flamingo/policy.h"
#include "vlmhrl/model/optim.h"

namespace vlmhrl::agent {

struct HrlTrainConfig {
  std::string level = "DiscoverHiddenBallBlueBoxR2";
  std::string lm_preset = "small";  // FlamingoConfig preset
  model::LmMode lm_mode = model::LmMode::kRandomInit;
  std::string lm_checkpoint;  // GPT-2 weights for tune-all / frozen-all
  // Our default: BatchNorm on running statistics (tracked during updates), so rollout and
  // update log-probabilities agree exactly; the authors used batch statistics.
  model::BnMode bn_mode = model::BnMode::kRunningStats;
  // What the policy sees: the symbolic views (kSymbolic) or the agent's-eye view rendered as
  // rgb_size x rgb_size RGB images (kRgb, through the RGB vision encoder; ObservationImages).
  // The skills read the symbolic views either way.
  model::VisionInput observations = model::VisionInput::kSymbolic;
  int rgb_size = 56;
  // Images an episode's history may hold (the resampler's media position embeddings); 0: the
  // preset's. An episode that would need more is cut and counted (EvalStats::capacity_hits).
  int max_media = 0;
  RolloutConfig rollout;          // history mode/style, skill budget 16, reward x20
  std::string skills = "oracle";  // "oracle" | "pretrained"
  std::string skills_dir;
  int64_t frames = 1'000'000;
  uint64_t seed = 1;
  int episodes_per_iteration = 4;  // N
  PpoConfig ppo;                   // K = 4 epochs, M = 4 episodes, clip 0.1, c_V 0.5, c_H 0.002
  float lr = 1e-4f;                // fixed
  float gamma = 0.99f, lambda = 0.99f;
  int64_t eval_interval_frames = 50'000;
  int eval_episodes = 100;
  uint64_t eval_seed_base = 1'000'000'000;
  double checkpoint_seconds = 180.0;
  std::filesystem::path out_dir;  // empty: no files
  // GPT-2 tokenizer files (encoder.json, vocab.bpe); empty: BpeTokenizer::default_dir().
  std::filesystem::path tokenizer_dir;
  // Overrides the preset (tests use tiny models); applied after lm_preset.
  std::function<void(model::FlamingoConfig&)> customize_model;
  // The processes training this run together (null: this one alone). Each collects the
  // iteration's episodes e with e mod P = its rank and plays the evaluation episodes likewise;
  // updates add gradients over them (HrlPpo::update_shared); process 0 alone writes files.
  // Every process must build its trainer from the same config. Needs running-statistics
  // BatchNorm when P > 1.
  std::shared_ptr<base::Communicator> comm;
};

struct EvalStats {
  int episodes = 0;
  double return_mean = 0.0, return_std = 0.0, success_rate = 0.0;
  double subgoals_mean = 0.0, frames_mean = 0.0;
  int capacity_hits = 0;  // episodes cut at the model's capacity (scored 0, counted here)
};

struct IterationStats {
  int64_t iteration = 0;  // 1-based count of finished iterations
  int64_t frames = 0;     // total primitive steps so far
  int episodes = 0;
  double train_return_mean = 0.0, train_success_rate = 0.0, subgoals_mean = 0.0;
  int capacity_hits = 0;  // episodes cut at the model's capacity
  UpdateStats update;
  double collect_seconds = 0.0, update_seconds = 0.0;          // wall
  double collect_cpu_seconds = 0.0, update_cpu_seconds = 0.0;  // process CPU (all threads)
};

// What a run reports (the server's job manager adapts this to its ProgressSink).
struct HrlProgress {
  IterationStats iteration;
  bool has_eval = false;
  EvalStats eval;
  double fps = 0.0;  // primitive steps per second of training wall time
  std::string line;  // the human-readable progress line
};

class HrlProgressListener {
 public:
  virtual ~HrlProgressListener() = default;
  virtual void on_progress(const HrlProgress&) {}
  virtual void on_checkpoint(const std::filesystem::path& /*latest_policy*/) {}
};

class HrlTrainer {
 public:
  // Builds the policy (seeded by config.seed), Adam, the level and the skill executor (from
  // config.skills unless one is given).
  explicit HrlTrainer(HrlTrainConfig config, std::unique_ptr<SkillExecutor> executor = nullptr);
  ~HrlTrainer();

  // Loads out_dir's latest checkpoint if there is one; returns whether it did.
  bool resume();
  // One Algorithm 1 iteration: collect N episodes, GAE, K epochs of PPO.
  IterationStats iterate();
  // Greedy evaluation on episodes eval_seed_base + 0..episodes-1.
  EvalStats evaluate(int episodes);
  // The same episodes played by another policy (e.g. the one serving when a job ends), with
  // this trainer's level, skills and rollout settings.
  EvalStats evaluate(model::FlamingoPolicy& policy, int episodes);
  // Trains until config.frames (evaluating, logging and checkpointing on the way) or until
  // cancel becomes true; then checkpoints and returns. Progress lines go to stderr when
  // `print` is set. Returns the final evaluation.
  EvalStats run(const std::atomic<bool>* cancel = nullptr, HrlProgressListener* listener = nullptr,
                bool print = true);

  void save_checkpoint(const std::filesystem::path& dir);
  void load_checkpoint(const std::filesystem::path& dir);

  model::FlamingoPolicy& policy() { return *policy_; }
  const HrlTrainConfig& config() const { return config_; }
  const ActionSpace& actions() const { return actions_; }
  const env::Level& level() const { return *level_; }
  const model::BpeTokenizer& tokenizer() const { return *tokenizer_; }
  std::shared_ptr<const model::BpeTokenizer> shared_tokenizer() const { return tokenizer_; }
  int64_t frames() const { return frames_; }
  int64_t iterations() const { return iterations_; }
  int64_t episodes() const { return episodes_; }
  int64_t capacity_hits() const { return capacity_hits_; }
  // More than 0.1% of the training episodes so far were cut at the model's capacity.
  bool capacity_warning() const;
  std::string capacity_summary() const;
  const AgentRng& rng() const { return rng_; }
  // FNV-1a of the parameters, BatchNorm statistics and Adam moments: equal on every process of
  // a data-parallel run.
  uint64_t state_checksum() const;
  // Copy of the current policy (through a checkpoint in memory-independent form), for
  // publishing to servers while training continues.
  std::shared_ptr<const model::FlamingoPolicy> snapshot_policy(
      const std::filesystem::path& scratch_file);

 private:
  // Compares the counters, the generator and state_checksum() over the processes; throws on
  // every process, naming `when`, when they differ.
  void check_processes_agree(const std::string& when);

  HrlTrainConfig config_;
  std::shared_ptr<base::Communicator> comm_;
  std::shared_ptr<const model::BpeTokenizer> tokenizer_;
  std::unique_ptr<env::Level> level_;
  std::unique_ptr<model::FlamingoPolicy> policy_;
  std::unique_ptr<model::Adam> adam_;
  std::unique_ptr<HrlPpo> ppo_;
  std::unique_ptr<SkillExecutor> executor_;
  ActionSpace actions_;
  model::Arena rollout_arena_;
  AgentRng rng_;
  int64_t frames_ = 0, iterations_ = 0, episodes_ = 0, capacity_hits_ = 0;
  int64_t next_eval_frames_ = 0;
  double wall_seconds_ = 0.0;  // training wall time over all runs (resumed)
};

// Builds the FlamingoConfig the trainer uses (preset, lm_mode, bn_mode, dropout 0).
model::FlamingoConfig hrl_model_config(const HrlTrainConfig& config);

}  // namespace vlmhrl::agent
