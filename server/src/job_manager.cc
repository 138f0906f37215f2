#include "vlmhrl/server/job_manager.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>

#include "vlmhrl/server/convert.h"
#include "vlmhrl/server/reported_experience.h"
#include "vlmhrl/wire/names.h"

namespace vlmhrl::server {
namespace {

std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

struct JobManager::Job {
  v1::TrainJob proto;
  TrainConfig config;
  std::atomic<bool> cancel{false};
  bool user_cancelled = false;
  std::uint64_t seq = 0;  // bumped on every change watchers should see
  std::uint64_t published = 0;
};

class JobManager::Sink final : public ProgressSink {
 public:
  Sink(JobManager& m, std::shared_ptr<Job> job) : m_(m), job_(std::move(job)) {}

  void report(const TrainProgressUpdate& u) override {
    std::uint64_t target = 0;
    {
      std::lock_guard lock(m_.mu_);
      v1::TrainProgress* p = job_->proto.mutable_progress();
      p->set_frames(u.frames);
      p->set_iteration(u.iteration);
      p->set_eval_return_mean(u.eval_return_mean);
      p->set_eval_return_std(u.eval_return_std);
      p->set_eval_success_rate(u.eval_success_rate);
      p->set_train_return_mean(u.train_return_mean);
      p->set_policy_loss(u.policy_loss);
      p->set_value_loss(u.value_loss);
      p->set_entropy(u.entropy);
      p->set_frames_per_second(u.frames_per_second);
      p->set_message(job_->user_cancelled ? "cancelling: " + u.message : u.message);
      p->set_time_unix_ms(now_ms());
      target = p->target_frames();
      ++job_->seq;
      m_.persist(*job_);
    }
    m_.cv_.notify_all();
    if (m_.metrics_) m_.metrics_->set_job_progress(job_->proto.id(), u.frames, target);
  }

  void checkpoint(const std::string& path) override {
    {
      std::lock_guard lock(m_.mu_);
      job_->proto.set_checkpoint(path);
      ++job_->seq;
      m_.persist(*job_);
    }
    m_.cv_.notify_all();
  }

  void publish(PolicyPtr policy) override { m_.publish_from(job_, std::move(policy)); }

 private:
  JobManager& m_;
  std::shared_ptr<Job> job_;
};

JobManager::JobManager(Options options, Store& store, PolicyTable& policies,
                       const TaskRegistry& registry, Metrics* metrics)
    : options_(std::move(options)),
      store_(store),
      policies_(policies),
      registry_(registry),
      metrics_(metrics),
      reported_(std::make_shared<StoreExperience>(store, registry, options_.limits,
                                                  options_.default_history_mode)) {}

JobManager::~JobManager() {
  shutdown();
}

void JobManager::register_backend(TrainTarget target, std::shared_ptr<TrainingBackend> backend) {
  std::lock_guard lock(mu_);
  backends_[target] = std::move(backend);
}

void JobManager::set_unavailable_reason(TrainTarget target, std::string reason) {
  std::lock_guard lock(mu_);
  unavailable_[target] = std::move(reason);
}

bool JobManager::has_backend(TrainTarget target) const {
  std::lock_guard lock(mu_);
  return backends_.count(target) != 0;
}

void JobManager::persist(const Job& job) {
  store_.put_job(job.proto.id(), job.proto.state(), job.proto.created_unix_ms(),
                 job.proto.SerializeAsString());
}

void JobManager::start() {
  std::lock_guard lock(mu_);
  if (started_) return;
  started_ = true;
  for (const std::string& blob : store_.load_jobs()) {
    auto job = std::make_shared<Job>();
    if (!job->proto.ParseFromString(blob)) {
      spdlog::error("jobs: a stored job record does not parse; skipped");
      continue;
    }
    const std::string id = job->proto.id();
    if (!wire::is_terminal(job->proto.state())) {
      try {
        v1::TrainRequest request = job->proto.request();
        job->config = train_config_from_proto(request, registry_, options_.default_history_mode);
        job->config.job_id = id;
        job->proto.set_state(v1::JOB_STATE_QUEUED);
        job->proto.mutable_progress()->set_state(v1::JOB_STATE_QUEUED);
        job->proto.mutable_progress()->set_message("queued again after a server restart");
        queue_.push_back(id);
      } catch (const std::exception& e) {
        job->proto.set_state(v1::JOB_STATE_FAILED);
        job->proto.mutable_progress()->set_state(v1::JOB_STATE_FAILED);
        job->proto.set_error(std::string("cannot resume after restart: ") + e.what());
        job->proto.set_finished_unix_ms(now_ms());
      }
      persist(*job);
    }
    order_.push_back(id);
    jobs_[id] = std::move(job);
  }
  reload_published_policies();
  for (std::uint32_t i = 0; i < std::max<std::uint32_t>(1, options_.workers); ++i) {
    workers_.emplace_back([this] { work(); });
  }
}

void JobManager::reload_published_policies() {
  // The newest published policy of each level (caller holds mu_).
  std::map<std::string, const v1::TrainJob*> latest;
  for (const auto& [id, job] : jobs_) {
    const v1::TrainJob& j = job->proto;
    if (j.state() != v1::JOB_STATE_SUCCEEDED ||
        j.request().target() != v1::TRAIN_TARGET_HIGH_LEVEL || j.progress().policy_version() == 0 ||
        j.checkpoint().empty()) {
      continue;
    }
    const v1::TrainJob*& best = latest[j.request().level()];
    if (!best || best->progress().policy_version() < j.progress().policy_version()) best = &j;
  }
  auto it = backends_.find(TrainTarget::kHighLevel);
  if (it == backends_.end()) return;
  for (const auto& [level, j] : latest) {
    try {
      PolicyPtr policy = it->second->load_policy(j->checkpoint(), j->progress().policy_version());
      if (!policy) continue;
      policies_.publish(level, policy);
      spdlog::info("reloaded policy version {} for {} from {} ({})", policy->version(), level,
                   j->checkpoint(), j->id());
    } catch (const std::exception& e) {
      spdlog::warn("cannot reload the policy of {} for {}: {}", j->id(), level, e.what());
    }
  }
}

void JobManager::request_stop() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
    for (auto& [id, job] : jobs_) {
      if (job->proto.state() == v1::JOB_STATE_RUNNING) job->cancel = true;
    }
  }
  cv_.notify_all();
}

void JobManager::shutdown() {
  request_stop();
  for (auto& t : workers_) {
    if (t.joinable()) t.join();
  }
  workers_.clear();
}

v1::TrainJob JobManager::submit(const v1::TrainRequest& request) {
  v1::TrainRequest filled = request;
  TrainConfig config = train_config_from_proto(filled, registry_, options_.default_history_mode);
  {
    std::lock_guard lock(mu_);
    if (backends_.count(config.target) == 0) {
      auto why = unavailable_.find(config.target);
      if (why != unavailable_.end()) {
        throw_precondition(std::string("target: ") + target_name(config.target) + ": " +
                           why->second);
      }
      throw_precondition(std::string("target: no training backend for target ") +
                         target_name(config.target) + " is linked into this server");
    }
    if (stopping_) throw_precondition("the server is shutting down");
    const auto live = std::count_if(jobs_.begin(), jobs_.end(), [](const auto& kv) {
      return !wire::is_terminal(kv.second->proto.state());
    });
    if (static_cast<std::uint64_t>(live) >= options_.max_jobs) {
      if (metrics_) metrics_->limit_hit("train_jobs");
      throw RpcError(grpc::StatusCode::RESOURCE_EXHAUSTED,
                     "train: " + std::to_string(live) +
                         " jobs are queued or running (max_train_jobs " +
                         std::to_string(options_.max_jobs) + "); retry when one has ended");
    }
  }
  char id[32];
  std::snprintf(id, sizeof id, "job-%06llu",
                static_cast<unsigned long long>(store_.next_job_number()));
  auto job = std::make_shared<Job>();
  config.job_id = id;
  job->config = std::move(config);
  v1::TrainJob& p = job->proto;
  p.set_id(id);
  p.set_state(v1::JOB_STATE_QUEUED);
  *p.mutable_request() = filled;
  p.set_created_unix_ms(now_ms());
  v1::TrainProgress* progress = p.mutable_progress();
  progress->set_job_id(id);
  progress->set_state(v1::JOB_STATE_QUEUED);
  progress->set_target_frames(filled.frames());
  progress->set_message("queued");
  progress->set_time_unix_ms(p.created_unix_ms());
  {
    std::lock_guard lock(mu_);
    persist(*job);  // durable before it is acknowledged
    jobs_[id] = job;
    order_.push_back(id);
    queue_.push_back(id);
  }
  cv_.notify_all();
  spdlog::info("job {}: accepted ({} {}{})", id, target_name(job->config.target), job->config.level,
               job->config.skill);
  return p;
}

std::optional<v1::TrainJob> JobManager::get(const std::string& id) const {
  std::lock_guard lock(mu_);
  auto it = jobs_.find(id);
  if (it == jobs_.end()) return std::nullopt;
  return it->second->proto;
}

std::vector<v1::TrainJob> JobManager::list(std::size_t limit,
                                           const std::vector<v1::JobState>& states) const {
  std::lock_guard lock(mu_);
  std::vector<v1::TrainJob> out;
  for (auto it = order_.rbegin(); it != order_.rend() && out.size() < limit; ++it) {
    const v1::TrainJob& j = jobs_.at(*it)->proto;
    if (!states.empty() && std::find(states.begin(), states.end(), j.state()) == states.end()) {
      continue;
    }
    out.push_back(j);
  }
  return out;
}

v1::TrainJob JobManager::cancel(const std::string& id) {
  std::shared_ptr<Job> job;
  {
    std::lock_guard lock(mu_);
    auto it = jobs_.find(id);
    if (it == jobs_.end()) throw_not_found("job_id: unknown job \"" + id + "\"");
    job = it->second;
    const v1::JobState s = job->proto.state();
    if (wire::is_terminal(s)) {
      throw_precondition("job_id: job " + id + " already ended (" + wire::job_state_name(s) + ")");
    }
    if (s == v1::JOB_STATE_RUNNING) {
      job->user_cancelled = true;
      job->cancel = true;
      job->proto.mutable_progress()->set_message("cancelling");
      ++job->seq;
      persist(*job);
      cv_.notify_all();
      return job->proto;
    }
    queue_.erase(std::remove(queue_.begin(), queue_.end(), id), queue_.end());
  }
  finish(job, v1::JOB_STATE_CANCELLED, "", "cancelled before it started");
  std::lock_guard lock(mu_);
  return job->proto;
}

bool JobManager::watch(const std::string& id,
                       const std::function<bool(const v1::TrainProgress&)>& write,
                       const std::function<bool()>& stop) const {
  std::unique_lock lock(mu_);
  auto it = jobs_.find(id);
  if (it == jobs_.end()) return false;
  std::shared_ptr<Job> job = it->second;
  bool first = true;
  std::uint64_t seen = 0;
  for (;;) {
    if (first || job->seq != seen) {
      first = false;
      seen = job->seq;
      v1::TrainProgress snapshot = job->proto.progress();
      snapshot.set_job_id(job->proto.id());
      snapshot.set_state(job->proto.state());
      const bool terminal = wire::is_terminal(job->proto.state());
      lock.unlock();
      if (!write(snapshot) || terminal) return true;
      lock.lock();
      continue;
    }
    if (stopping_ || stop()) return true;
    cv_.wait_for(lock, std::chrono::milliseconds(100));
  }
}

std::size_t JobManager::running() const {
  std::lock_guard lock(mu_);
  return running_;
}

void JobManager::work() {
  for (;;) {
    std::shared_ptr<Job> job;
    {
      std::unique_lock lock(mu_);
      cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;  // queued jobs stay QUEUED in the database
      job = jobs_.at(queue_.front());
      queue_.pop_front();
      job->proto.set_state(v1::JOB_STATE_RUNNING);
      job->proto.set_started_unix_ms(now_ms());
      job->proto.mutable_progress()->set_state(v1::JOB_STATE_RUNNING);
      job->proto.mutable_progress()->set_message("running");
      job->proto.mutable_progress()->set_time_unix_ms(job->proto.started_unix_ms());
      ++job->seq;
      ++running_;
      persist(*job);
    }
    cv_.notify_all();
    run_job(job);
    {
      std::lock_guard lock(mu_);
      --running_;
    }
  }
}

void JobManager::start_from_served_policy(TrainConfig& config) const {
  if (config.target != TrainTarget::kHighLevel || config.source != ExperienceSource::kReported ||
      !config.init_checkpoint.empty() || !config.resume_checkpoint.empty() || !config.task) {
    return;
  }
  // The reported episodes are played by the served policy; PPO's ratios and the learning
  // itself must start from its weights, not from fresh ones.
  const PolicyPtr served = policies_.get(config.task->name);
  if (!served) return;
  std::filesystem::create_directories(config.checkpoint_dir);
  const std::string path =
      (std::filesystem::path(config.checkpoint_dir) /
       ("served-policy-v" + std::to_string(served->version()) + ".safetensors"))
          .string();
  if (served->save_weights(path)) config.init_checkpoint = path;
}

void JobManager::run_job(const std::shared_ptr<Job>& job) {
  std::shared_ptr<TrainingBackend> backend;
  TrainConfig config;
  {
    std::lock_guard lock(mu_);
    auto it = backends_.find(job->config.target);
    if (it != backends_.end()) backend = it->second;
    job->config.next_policy_version = policies_.max_version() + 1;
    job->config.resume_checkpoint = job->proto.checkpoint();
    job->config.reported = reported_;
    job->config.checkpoint_dir =
        (std::filesystem::path(options_.checkpoint_dir) / job->proto.id()).string();
    config = job->config;
  }
  if (config.target == TrainTarget::kHighLevel) {
    const std::string task = config.task ? config.task->name : config.level;
    config.served_policy = [this, task] { return policies_.get(task); };
  }
  const std::string& id = job->proto.id();
  if (!backend) {
    finish(job, v1::JOB_STATE_FAILED,
           std::string("no training backend for target ") + target_name(config.target) +
               " is linked into this server",
           "failed");
    return;
  }
  spdlog::info("job {}: running on {}", id, backend->describe());
  Sink sink(*this, job);
  try {
    start_from_served_policy(config);
    TrainResult result = backend->run(config, sink, job->cancel);
    bool interrupted = false;
    bool cancelled = false;
    {
      std::lock_guard lock(mu_);
      if (!result.checkpoint.empty()) job->proto.set_checkpoint(result.checkpoint);
      cancelled = job->user_cancelled;
      interrupted = stopping_ && !cancelled && job->cancel.load();
      if (interrupted) {
        // Persist as QUEUED: the next start runs it again from its checkpoint.
        job->proto.set_state(v1::JOB_STATE_QUEUED);
        job->proto.mutable_progress()->set_state(v1::JOB_STATE_QUEUED);
        job->proto.mutable_progress()->set_message("interrupted by a server shutdown");
        ++job->seq;
        persist(*job);
      }
    }
    if (interrupted) {
      cv_.notify_all();
      spdlog::info("job {}: interrupted by shutdown; resumes at the next start", id);
      return;
    }
    if (cancelled) {
      finish(job, v1::JOB_STATE_CANCELLED, "", "cancelled");
      return;
    }
    if (result.policy && config.target == TrainTarget::kHighLevel) {
      publish_from(job, result.policy);
    }
    std::string message = "succeeded";
    if (!result.publish_decision.empty()) {
      message += "; " + result.publish_decision;
      std::lock_guard lock(mu_);
      job->proto.set_publish_decision(result.publish_decision);
      spdlog::info("job {}: {}", id, result.publish_decision);
    }
    if (config.target == TrainTarget::kSkill && install_skill_ && !result.checkpoint.empty()) {
      // The job's weights stand whatever the library decides; a failed install is reported.
      try {
        message += "; " + install_skill_(config.skill, result.checkpoint);
      } catch (const std::exception& e) {
        message += std::string("; not installed: ") + e.what();
      }
      spdlog::info("job {}: {}", id, message);
    }
    finish(job, v1::JOB_STATE_SUCCEEDED, "", message);
  } catch (const std::exception& e) {
    finish(job, v1::JOB_STATE_FAILED, e.what(), std::string("failed: ") + e.what());
  } catch (...) {
    finish(job, v1::JOB_STATE_FAILED, "the training backend threw a non-standard exception",
           "failed");
  }
}

void JobManager::publish_from(const std::shared_ptr<Job>& job, PolicyPtr policy) {
  if (job->config.target != TrainTarget::kHighLevel) {
    throw std::invalid_argument("only HIGH_LEVEL jobs publish subgoal policies");
  }
  try {
    policies_.publish(job->config.level, policy);
  } catch (const std::exception& e) {
    throw std::runtime_error(std::string("publishing the trained policy failed: ") + e.what());
  }
  store_.set_counter("max_policy_version",
                     std::max(store_.get_counter("max_policy_version"), policy->version()));
  {
    std::lock_guard lock(mu_);
    job->published = policy->version();
    job->proto.mutable_progress()->set_policy_version(policy->version());
    ++job->seq;
    persist(*job);
  }
  cv_.notify_all();
  spdlog::info("job {}: published policy version {} for {}", job->proto.id(), policy->version(),
               job->config.level);
}

void JobManager::finish(const std::shared_ptr<Job>& job, v1::JobState state,
                        const std::string& error, const std::string& message) {
  {
    std::lock_guard lock(mu_);
    job->proto.set_state(state);
    job->proto.set_error(error);
    job->proto.set_finished_unix_ms(now_ms());
    v1::TrainProgress* p = job->proto.mutable_progress();
    p->set_state(state);
    p->set_message(message);
    p->set_time_unix_ms(job->proto.finished_unix_ms());
    ++job->seq;
    persist(*job);
  }
  cv_.notify_all();
  if (state == v1::JOB_STATE_FAILED) {
    spdlog::warn("job {}: failed: {}", job->proto.id(), error);
  } else {
    spdlog::info("job {}: {}", job->proto.id(), wire::job_state_name(state));
  }
}

}  // namespace vlmhrl::server
