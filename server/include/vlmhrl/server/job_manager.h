// Training jobs: accepted, persisted, run by a registered TrainingBackend on worker
// threads, watched, cancelled. A job that succeeds publishes its policy through the
// PolicyTable (load, validate, swap). Jobs interrupted by a shutdown are persisted as
// QUEUED and run again (resuming from their checkpoint) at the next start.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "vlmhrl/server/convert.h"
#include "vlmhrl/server/metrics.h"
#include "vlmhrl/server/policy_table.h"
#include "vlmhrl/server/store.h"
#include "vlmhrl/server/task_registry.h"
#include "vlmhrl/server/training.h"
#include "vlmhrl/v1/subgoal.pb.h"

namespace vlmhrl::server {

class JobManager {
 public:
  struct Options {
    std::uint32_t workers = 1;
    std::uint32_t max_jobs = 16;  // queued plus running; beyond it submit() is RESOURCE_EXHAUSTED
    std::string checkpoint_dir = "checkpoints";
    HistoryMode default_history_mode = HistoryMode::kFull;
    ValidationLimits limits;  // for re-reading reported episodes
  };
  JobManager(Options options, Store& store, PolicyTable& policies, const TaskRegistry& registry,
             Metrics* metrics);
  ~JobManager();
  JobManager(const JobManager&) = delete;
  JobManager& operator=(const JobManager&) = delete;

  // Before start(): the backend that trains a target.
  void register_backend(TrainTarget target, std::shared_ptr<TrainingBackend> backend);
  bool has_backend(TrainTarget target) const;
  // Before start(): why `target` has no backend here (the FAILED_PRECONDITION message).
  void set_unavailable_reason(TrainTarget target, std::string reason);
  // Before start(): offered every SKILL job's final checkpoint when the job succeeds, as
  // (skill, checkpoint); returns what it did, which ends the job's message.
  using SkillInstaller = std::function<std::string(const std::string&, const std::string&)>;
  void set_skill_installer(SkillInstaller installer) { install_skill_ = std::move(installer); }

  // Loads the persisted jobs, queues the unfinished ones again, reloads the newest
  // published policy of each level (TrainingBackend::load_policy), starts the workers.
  void start();
  // Interrupts running jobs (they checkpoint and stay resumable) and ends watch streams;
  // returns at once. New jobs are refused from then on.
  void request_stop();
  // request_stop(), then joins the workers (each returns once its backend has returned).
  void shutdown();

  // Checks and accepts a request (RpcError: INVALID_ARGUMENT / NOT_FOUND from validation,
  // FAILED_PRECONDITION when no backend for the target is linked or shutting down).
  v1::TrainJob submit(const v1::TrainRequest& request);
  std::optional<v1::TrainJob> get(const std::string& id) const;
  // Newest first; `states` empty means all.
  std::vector<v1::TrainJob> list(std::size_t limit, const std::vector<v1::JobState>& states) const;
  // RpcError NOT_FOUND for an unknown job, FAILED_PRECONDITION for an ended one.
  v1::TrainJob cancel(const std::string& id);

  // Streams a job's progress: the latest snapshot at once, then each newer one, returning
  // after writing a terminal state, when `write` returns false, when `stop()` is true, or on
  // shutdown. Returns false for an unknown job (nothing written).
  bool watch(const std::string& id, const std::function<bool(const v1::TrainProgress&)>& write,
             const std::function<bool()>& stop) const;

  std::size_t running() const;

 private:
  struct Job;
  class Sink;
  void work();
  void reload_published_policies();
  void run_job(const std::shared_ptr<Job>& job);
  // A REPORTED high-level job without a starting checkpoint starts from the served policy.
  void start_from_served_policy(TrainConfig& config) const;
  void persist(const Job& job);  // caller holds mu_
  void finish(const std::shared_ptr<Job>& job, v1::JobState state, const std::string& error,
              const std::string& message);
  void publish_from(const std::shared_ptr<Job>& job, PolicyPtr policy);

  Options options_;
  Store& store_;
  PolicyTable& policies_;
  const TaskRegistry& registry_;
  Metrics* metrics_;
  std::map<TrainTarget, std::shared_ptr<TrainingBackend>> backends_;
  std::shared_ptr<const ReportedExperience> reported_;
  std::map<TrainTarget, std::string> unavailable_;
  SkillInstaller install_skill_;

  mutable std::mutex mu_;
  mutable std::condition_variable cv_;
  std::map<std::string, std::shared_ptr<Job>> jobs_;
  std::vector<std::string> order_;  // ids, oldest first
  std::deque<std::string> queue_;
  bool started_ = false;
  bool stopping_ = false;
  std::size_t running_ = 0;
  std::vector<std::thread> workers_;
};

}  // namespace vlmhrl::server
