// The resumable training driver behind `vlmhrl-skills train` and `vlmhrl-baseline train`:
// runs Trainer updates until the frame budget (or the success target) is reached, prints a
// progress line per update on stderr, evaluates periodically (eval mode, argmax), appends
// one CSV row per evaluation, keeps the best weights, and checkpoints the full training
// state every few minutes. Re-running the same job continues from the checkpoint.
//
// Files in out_dir: state.safetensors (weights, running stats, vocab, Adam, counters),
// best.safetensors (weights of the best evaluation), final.safetensors (weights when the job
// finished: the best), confirmed.safetensors (weights of the best confirmation run so far,
// with its result: a checkpoint that clears a lower bar than the target), eval.csv
// (frames,return_mean,return_std,success_rate,policy_loss,value_loss,entropy,fps,
// train_return,train_success: the sampled training episodes since the previous row).
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "vlmhrl/base/communicator.h"
#include "vlmhrl/skills/evaluate.h"
#include "vlmhrl/skills/trainer.h"

namespace vlmhrl::skills {

// What the driver reports to a host after every update (and with the evaluation, when one
// ran after it).
struct TrainProgress {
  int64_t frames = 0, updates = 0;
  bool imitation = false;
  int episodes = 0;  // training episodes that ended in this update
  double train_return_mean = 0.0, train_success = 0.0;
  double policy_loss = 0.0, value_loss = 0.0, entropy = 0.0;
  double frames_per_second = 0.0;  // this update's collection + optimisation
  bool evaluated = false;
  EvalResult eval;
  std::filesystem::path checkpoint;  // state.safetensors when it was just written, else empty
};

struct TrainJob {
  std::string name;   // recorded in the checkpoints ("GoTo", "baseline", ...)
  std::string skill;  // skill name for skill checkpoints; empty for the baseline
  TrainConfig config;
  int64_t frames = 10'000'000;  // total budget, imitation included
  std::filesystem::path out_dir;
  int eval_every = 20;         // updates between evaluations
  int eval_episodes = 200;     // per periodic evaluation
  bool eval_at_start = false;  // a fresh run evaluates the untrained network (a row at frame 0)
  // Failing episodes run to max_steps, so early evaluations are costly: a periodic evaluation
  // runs only when the last update's training episodes succeeded at least this often, or at
  // every fourth evaluation slot.
  double eval_gate = 0.8;
  // Stop early once a periodic evaluation and a confirmation run of confirm_episodes both
  // reach target_success (0 = never stop early).
  double target_success = 0.0;
  int confirm_episodes = 1000;
  double checkpoint_seconds = 180.0;
  // Warm start: weights, running statistics and vocabulary from this checkpoint (e.g. another
  // skill), read only when the job starts fresh (no state.safetensors). The vocabulary grows
  // with the new level's words; their embedding rows start untrained. Empty = random init.
  std::filesystem::path init_weights;
  int log_every = 1;  // updates between progress lines (0: none)
  // Host hooks (the server's training jobs): called on the training thread after every
  // update; when *cancel becomes true the job checkpoints after the current update and
  // returns kTrainingCancelled (re-running it continues).
  std::function<void(const TrainProgress&)> on_progress;
  const std::atomic<bool>* cancel = nullptr;
  // The processes training this job together (null: this one alone; Trainer says how the
  // work is split). Every process runs run_training with the same job; process 0 alone
  // writes the files and prints; a checksum of the training state is compared at every
  // checkpoint.
  std::shared_ptr<base::Communicator> comm;
};

inline constexpr int kTrainingCancelled = 1;

// Returns 0 when the job finished (budget or target), kTrainingCancelled when cancelled,
// throws on errors.
int run_training(const TrainJob& job);

}  // namespace vlmhrl::skills
