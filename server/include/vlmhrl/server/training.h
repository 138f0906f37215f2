// The training seam: what a job manager needs from something that trains.
//
// A TrainingBackend is registered per target (HIGH_LEVEL, SKILL, BASELINE); the job
// manager runs it on a worker thread, streams its progress to watchers, persists it, and
// publishes the policy it returns. No gRPC or tensors cross this header.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "vlmhrl/server/policy.h"
#include "vlmhrl/server/types.h"

namespace vlmhrl::server {

enum class TrainTarget { kHighLevel = 1, kSkill = 2, kBaseline = 3 };
enum class ExperienceSource { kSimulated = 1, kReported = 2 };
enum class PublishMode { kIfBetter = 1, kAlways = 2, kNever = 3 };

// One finished episode reported by a remote agent (ExperienceSource::kReported).
struct ReportedEpisode {
  std::string run_id;
  std::string episode_id;
  EpisodeHistory history;  // every reported subgoal; records carry policy_version, log_prob,
                           // value and reward as the agent reported them
  HistoryMode history_mode = HistoryMode::kFull;
  double episode_return = 0.0;
  std::int64_t finished_unix_ms = 0;
};

// Read access to the reported experience, for backends that learn from it. Thread-safe.
class ReportedExperience {
 public:
  virtual ~ReportedExperience() = default;
  // Finished, training-enabled episodes of a task whose last report arrived at or after
  // `since_unix_ms`, oldest first, at most `limit`. Episodes that no longer parse or validate
  // are skipped.
  virtual std::vector<ReportedEpisode> finished_since(const std::string& task_name,
                                                      std::int64_t since_unix_ms,
                                                      std::size_t limit) const = 0;
};

// A job's configuration with the defaults of its target filled in.
struct TrainConfig {
  std::string job_id;
  TrainTarget target = TrainTarget::kHighLevel;
  std::string level;  // testing level (HIGH_LEVEL, BASELINE) or the skill's basic level
  std::string skill;  // SKILL only
  ExperienceSource source = ExperienceSource::kSimulated;
  LmMode lm_mode = LmMode::kRandomInit;
  std::string lm_preset = "small";
  HistoryMode history_mode = HistoryMode::kFull;
  float lr = 1e-4F;
  std::uint64_t frames = 1'000'000;
  std::uint64_t seed = 1;
  std::uint32_t episodes_per_iteration = 4;
  std::uint32_t minibatch_episodes = 4;
  std::uint32_t epochs = 4;
  std::uint32_t skill_budget_steps = 16;
  std::uint64_t eval_interval_frames = 50'000;
  std::uint32_t eval_episodes = 100;
  std::string init_checkpoint;    // empty: fresh, or resume_checkpoint when set
  std::string resume_checkpoint;  // the job's own latest checkpoint after a restart
  std::string checkpoint_dir;     // where the job may write its checkpoints
  bool publish_during_training = false;
  // At the end of a HIGH_LEVEL job (without publish_during_training): whether its policy
  // replaces the served one. kIfBetter compares evaluations on the same episodes; a backend
  // that cannot evaluate (REPORTED experience) publishes and says why.
  PublishMode publish = PublishMode::kIfBetter;
  // The policy serving the job's task at the moment of asking (set by the job manager).
  std::function<PolicyPtr()> served_policy;
  // For HIGH_LEVEL: the task the job trains, and the version a policy it publishes must
  // carry (the first publish; later publishes add 1 each).
  std::shared_ptr<const TaskSpec> task;
  std::uint64_t next_policy_version = 1;
  // For source REPORTED: the episodes agents reported (set by the job manager).
  std::shared_ptr<const ReportedExperience> reported;
};

// One progress snapshot reported by a backend.
struct TrainProgressUpdate {
  std::uint64_t frames = 0;
  std::uint64_t iteration = 0;
  double eval_return_mean = 0.0;
  double eval_return_std = 0.0;
  double eval_success_rate = 0.0;
  double train_return_mean = 0.0;
  double policy_loss = 0.0;
  double value_loss = 0.0;
  double entropy = 0.0;
  double frames_per_second = 0.0;
  std::string message;
};

// Where a running backend sends what it does. Called from the backend's thread.
class ProgressSink {
 public:
  virtual ~ProgressSink() = default;
  virtual void report(const TrainProgressUpdate& update) = 0;
  // Records the path of the job's latest checkpoint (written atomically by the backend).
  virtual void checkpoint(const std::string& path) = 0;
  // Publishes an intermediate policy (publish_during_training). Throws std::exception
  // when the server rejects it (wrong task, non-increasing version, failed validation).
  virtual void publish(PolicyPtr policy) = 0;
};

// What a finished run hands back: the policy to publish (HIGH_LEVEL; null for targets that
// do not serve proposals, or when the job decided not to publish), its final checkpoint, and
// in words what it published or did not, and why.
struct TrainResult {
  PolicyPtr policy;
  std::string checkpoint;
  std::string publish_decision;
};

class TrainingBackend {
 public:
  virtual ~TrainingBackend() = default;
  // Trains until config.frames are spent or `cancel` becomes true (then it finishes the
  // current iteration, checkpoints and returns promptly). Throws std::exception on
  // failure; the job ends FAILED with what().
  virtual TrainResult run(const TrainConfig& config, ProgressSink& sink,
                          const std::atomic<bool>& cancel) = 0;
  // Loads the policy a finished HIGH_LEVEL job published, from its final checkpoint, with
  // the version it was published under; the server calls it at start so published
  // policies survive a restart. Returns null when the backend cannot (the task then
  // serves the default policy); throws std::exception on a corrupt checkpoint.
  virtual PolicyPtr load_policy(const std::string& checkpoint, std::uint64_t version) {
    (void)checkpoint;
    (void)version;
    return nullptr;
  }
  virtual std::string describe() const = 0;
};

}  // namespace vlmhrl::server
