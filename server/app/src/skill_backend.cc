#include "vlmhrl/server_app/skill_backend.h"

#ifdef VLMHRL_HAVE_SKILLS

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <stdexcept>

#include "vlmhrl/agent/env_api.h"
#include "vlmhrl/agent/skills_api.h"

namespace vlmhrl::server_app {

SkillTrainingBackend::SkillTrainingBackend(server::TrainTarget target, SkillBackendOptions options)
    : target_(target), options_(options) {
  if (target != server::TrainTarget::kSkill && target != server::TrainTarget::kBaseline)
    throw std::invalid_argument("skill backend: trains SKILL or BASELINE jobs only");
}

std::string SkillTrainingBackend::describe() const {
  return target_ == server::TrainTarget::kSkill ? "vlmhrl-skills train (in-process)"
                                                : "vlmhrl-baseline train (in-process)";
}

server::TrainResult SkillTrainingBackend::run(const server::TrainConfig& config,
                                              server::ProgressSink& sink,
                                              const std::atomic<bool>& cancel) {
  if (config.target != target_)
    throw std::invalid_argument("skill backend: this backend trains " + describe() + " jobs");
  if (config.checkpoint_dir.empty())
    throw std::invalid_argument("skill backend: no checkpoint_dir");
  const bool skill = target_ == server::TrainTarget::kSkill;

  agent::TrainJob job;
  agent::TrainConfig& c = job.config;
  c.procs = options_.procs;
  c.frames_per_proc = options_.frames_per_proc;
  c.recurrence = options_.recurrence;
  c.batch_size = options_.batch_size;
  c.bc_batch_size = options_.bc_batch_size;
  c.lr = config.lr;
  c.epochs = static_cast<int>(config.epochs);
  c.seed = config.seed;
  job.frames = static_cast<int64_t>(config.frames);
  if (skill) {
    const agent::Skill s = agent::parse_skill_or_throw(config.skill);
    job.name = job.skill = std::string(agent::skill_name(s));
    c.level = std::string(agent::basic_level(s));
    job.init_weights = config.init_checkpoint;
    if (config.init_checkpoint.empty())
      c.bc_frames = static_cast<int64_t>(options_.bc_share * static_cast<double>(job.frames));
    job.target_success = options_.target_success;
    job.confirm_episodes = options_.confirm_episodes;
  } else {
    job.name = "baseline-" + config.level + "-s" + std::to_string(config.seed);
    c.level = config.level;
  }
  const int64_t per_update = static_cast<int64_t>(c.procs) * c.frames_per_proc;
  job.eval_every = static_cast<int>(
      std::max<int64_t>(1, static_cast<int64_t>(config.eval_interval_frames) / per_update));
  job.eval_episodes = static_cast<int>(config.eval_episodes);
  job.checkpoint_seconds = options_.checkpoint_seconds;
  job.out_dir = config.checkpoint_dir;
  job.log_every = 0;  // progress goes to the job's watchers instead
  job.cancel = &cancel;

  server::TrainProgressUpdate last;  // keeps the latest evaluation between evaluations
  const auto t0 = std::chrono::steady_clock::now();
  int64_t frames_at_start = -1;
  job.on_progress = [&](const agent::TrainProgress& p) {
    if (frames_at_start < 0) frames_at_start = p.frames - per_update;
    last.frames = static_cast<std::uint64_t>(p.frames);
    last.iteration = static_cast<std::uint64_t>(p.updates);
    last.train_return_mean = p.train_return_mean;
    last.policy_loss = p.policy_loss;
    last.value_loss = p.value_loss;
    last.entropy = p.entropy;
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    last.frames_per_second =
        secs > 0 ? static_cast<double>(p.frames - frames_at_start) / secs : p.frames_per_second;
    if (p.evaluated) {
      last.eval_return_mean = p.eval.return_mean;
      last.eval_return_std = p.eval.return_std;
      last.eval_success_rate = p.eval.success_rate;
    }
    char line[256];
    std::snprintf(line, sizeof line, "[%s %s] update %lld: train success %.3f return %.3f%s",
                  job.name.c_str(), p.imitation ? "imitation" : "ppo",
                  static_cast<long long>(p.updates), p.train_success, p.train_return_mean,
                  p.evaluated ? " | evaluated" : "");
    last.message = line;
    if (p.evaluated) {
      char ev[96];
      std::snprintf(ev, sizeof ev, " (success %.3f over %d episodes)", p.eval.success_rate,
                    p.eval.episodes);
      last.message += ev;
    }
    sink.report(last);
    if (!p.checkpoint.empty()) sink.checkpoint(p.checkpoint.string());
  };

  const int rc = agent::run_training(job);
  server::TrainResult result;
  const std::filesystem::path final_path = job.out_dir / "final.safetensors";
  if (rc == 0 && std::filesystem::exists(final_path))
    result.checkpoint = final_path.string();
  else
    result.checkpoint = (job.out_dir / "state.safetensors").string();
  return result;
}

}  // namespace vlmhrl::server_app

#endif  // VLMHRL_HAVE_SKILLS
