// Skill training on one level with P parallel environments (docs/design/skill-ppo.md): each update
// collects P x T frames, then runs K epochs of recurrence-length BPTT minibatches.
//
// Two losses share the collection and the minibatch machinery:
// - Imitation (while frames < bc_frames): cross-entropy on the expert's action at every
//   visited state (DAgger: the expert labels the learner's own states). The envs are driven
//   by the expert with probability beta, by the learner's sampled action otherwise; beta
//   decays linearly from 1 to 0 over bc_expert_frames. The critic is trained at the same time
//   on the collected returns, so PPO fine-tuning starts from a useful value function.
// - BabyAI PPO (docs/design/skill-ppo.md §2.2-§2.8): clipped policy and value losses, entropy
//   bonus, GAE, no advantage normalisation, Adam, global grad-norm clipping; training reward =
//   20 x reward.
// The model stays in train mode (BatchNorm on batch statistics) for collection and updates.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vlmhrl/base/communicator.h"
#include "vlmhrl/env/env.h"
#include "vlmhrl/env/expert.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/model/optim.h"
#include "vlmhrl/model/rng.h"
#include "vlmhrl/skills/acmodel.h"
#include "vlmhrl/skills/vocab.h"

namespace vlmhrl::skills {

inline constexpr int kMaxWords = 16;  // longest mission stored per frame

struct TrainConfig {
  std::string level = "GoToLocalR2";
  uint64_t seed = 1;
  // PPO, paper Table 2 (docs/design/skill-ppo.md §2.1).
  int procs = 16;
  int frames_per_proc = 40;
  int recurrence = 20;
  int batch_size = 640;  // frames per minibatch
  int epochs = 4;
  double lr = 1e-4;
  double entropy_coef = 0.01;
  double value_loss_coef = 0.5;
  double max_grad_norm = 0.5;
  double clip_eps = 0.2;
  double discount = 0.99;
  double gae_lambda = 0.99;
  double reward_scale = 20.0;
  double adam_eps = 1e-5;
  // Imitation warm start (0 = pure PPO).
  int64_t bc_frames = 0;
  int64_t bc_expert_frames = 0;  // beta decays 1 -> 0 over these frames (0: bc_frames / 4)
  // Beta never falls below this. On GoTo and Pickup argmax success peaked while the expert
  // still drove a third to a half of the steps and fell as beta went to 0, when the learner's
  // sampled actions fill the batches with long wandering episodes.
  double bc_expert_floor = 0.0;
  double bc_lr = 5e-4;
  int bc_epochs = 1;        // fresh DAgger data beats re-use per unit of compute
  int bc_batch_size = 160;  // frames per minibatch during imitation (4 steps per update)
  // Value-loss weight during imitation. The value loss on 20x returns has a gradient ~20-50x
  // the cross-entropy's (norm 35-65 against ~1.5 on GoTo); with the global clip at 0.5 that
  // shrinks the cross-entropy's share until many of its per-parameter gradients fall below
  // Adam's eps (1e-5), slowing imitation. Adam's per-parameter scaling makes the critic
  // head's own progress nearly independent of this weight, so a small one costs it little.
  double bc_value_coef = 0.01;
  // During imitation the value loss trains the critic head only (see
  // ACModel::set_critic_trunk_gradient): the trunk learns from the expert's labels alone.
  bool bc_critic_detached = true;
  // During imitation the learner drives with its argmax action (the way skills act in
  // evaluation and in the HRL agent) instead of a sample. DAgger then visits the states the
  // deployed skill reaches, its loops included. Off by default: on GoTo (from 128k to 192k
  // frames) it lowered argmax success from 58% to 37% (100-episode evaluations).
  bool bc_greedy = false;
  // The expert labels from the cells the agent has seen this episode, as the reference
  // bot does (env::ExpertKnowledge::kSeenCells), rather than from the whole grid: a target
  // out of view is searched for instead of walked to, which a learner can imitate.
  bool bc_expert_seen_cells = true;
};

struct UpdateStats {
  int64_t frames = 0;  // total after this update
  int64_t updates = 0;
  bool imitation = false;
  double beta = 0.0;  // share of expert-driven steps in this collection
  // Episodes that ended during this collection.
  int episodes = 0;
  double return_sum = 0.0, return_sq_sum = 0.0;
  int successes = 0;
  // Averages over the gradient steps of this update.
  double policy_loss = 0.0, value_loss = 0.0, entropy = 0.0, grad_norm = 0.0;
  double bc_loss = 0.0, bc_accuracy = 0.0;  // imitation only
  double collect_seconds = 0.0, update_seconds = 0.0;
};

class Trainer {
 public:
  // model and vocab are used in place (the vocabulary grows with new mission words).
  // comm: the processes of a data-parallel run (null: this one alone). Every process
  // collects the same batch (the collection is cheap next to the optimisation and stays
  // bit-identical, vocabulary growth included); each minibatch's sequences are split over the
  // processes with BatchNorm over all of them, and the gradients are added before each step.
  Trainer(const TrainConfig& config, ACModel& model, Vocab& vocab,
          std::shared_ptr<base::Communicator> comm = nullptr);
  ~Trainer();

  // One collection plus one optimisation phase.
  UpdateStats update();

  const TrainConfig& config() const { return config_; }
  int64_t frames() const { return frames_; }
  int64_t updates() const { return updates_; }
  bool imitation_phase() const { return frames_ < config_.bc_frames; }
  model::Adam& adam() { return adam_; }
  // Resume: sets the counters (the environments start fresh episodes).
  void set_progress(int64_t frames, int64_t updates);

  // Diagnostics of imitation (vlmhrl-skills probe). collect_only() collects one batch as
  // update() would (counters unchanged, no optimisation). refit() runs one more imitation
  // optimisation phase (bc_epochs) on the last batch. measure_imitation() only measures the
  // cross-entropy and accuracy on the last batch (no step); with swap_instructions each
  // sequence reads the instruction of another sequence of the minibatch instead of its own.
  UpdateStats collect_only(bool imitation);
  UpdateStats refit();
  UpdateStats measure_imitation(bool swap_instructions);

 private:
  struct Batch;
  void collect(bool imitation, UpdateStats& st);
  void forward_current(std::vector<int32_t>& packed);
  void compute_advantages();
  void optimise(bool imitation, UpdateStats& st, bool step = true, bool swap_instr = false);
  void reset_env(int p);

  TrainConfig config_;
  std::shared_ptr<base::Communicator> comm_;
  ACModel& model_;
  Vocab& vocab_;
  model::Adam adam_;
  model::Rng rng_;
  std::unique_ptr<env::Level> level_;
  std::vector<env::Env> envs_;
  std::vector<env::Expert> experts_;
  std::vector<uint64_t> episode_counter_;
  std::vector<double> episode_return_;
  // Current per-env state carried across updates.
  std::vector<uint8_t> obs_;        // [P,147]
  std::vector<int32_t> instr_;      // [P,kMaxWords]
  std::vector<int32_t> instr_len_;  // [P]
  std::vector<float> memory_;       // [P,256]
  std::vector<float> mask_;         // [P]
  std::unique_ptr<Batch> batch_;
  std::vector<StepCache> caches_;
  StepCache collect_cache_;
  int64_t frames_ = 0, updates_ = 0;
};

}  // namespace vlmhrl::skills
