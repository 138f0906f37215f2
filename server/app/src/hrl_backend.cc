#include "vlmhrl/server_app/hrl_backend.h"

#include <filesystem>
#include <stdexcept>

#include "vlmhrl/agent/trainer.h"
#include "vlmhrl/env/levels.h"
#include "vlmhrl/model/safetensors.h"

namespace vlmhrl::server_app {
namespace fs = std::filesystem;

namespace {

model::LmMode to_model(server::LmMode m) {
  switch (m) {
    case server::LmMode::kTuneAll:
      return model::LmMode::kTuneAll;
    case server::LmMode::kFrozenAll:
      return model::LmMode::kFrozenAll;
    case server::LmMode::kRandomInit:
      break;
  }
  return model::LmMode::kRandomInit;
}

// Reports the trainer's progress to the job, publishing improved policies when asked to.
class Listener final : public agent::HrlProgressListener {
 public:
  Listener(const server::TrainConfig& config, server::ProgressSink& sink,
           agent::HrlTrainer& trainer, const std::shared_ptr<const model::BpeTokenizer>& tokenizer,
           const EpisodeCacheOptions& cache)
      : config_(config), sink_(sink), trainer_(trainer), tokenizer_(tokenizer), cache_(cache) {}

  void on_progress(const agent::HrlProgress& p) override {
    if (p.has_eval) last_eval_ = p.eval, has_eval_ = true;
    server::TrainProgressUpdate u;
    u.frames = static_cast<std::uint64_t>(trainer_.frames());
    u.iteration = static_cast<std::uint64_t>(trainer_.iterations());
    u.eval_return_mean = last_eval_.return_mean;
    u.eval_return_std = last_eval_.return_std;
    u.eval_success_rate = last_eval_.success_rate;
    u.train_return_mean = p.iteration.train_return_mean;
    u.policy_loss = p.iteration.update.terms.policy;
    u.value_loss = p.iteration.update.terms.value;
    u.entropy = p.iteration.update.terms.entropy;
    u.frames_per_second = p.fps;
    u.message = p.line.empty() ? (p.has_eval ? "evaluated" : "running") : p.line;
    if (p.has_eval) {
      char buf[160];
      std::snprintf(buf, sizeof buf, " | eval return %.3f +- %.3f success %.2f (%d episodes)",
                    p.eval.return_mean, p.eval.return_std, p.eval.success_rate, p.eval.episodes);
      u.message += buf;
    }
    sink_.report(u);
    if (!p.has_eval || !config_.publish_during_training) return;
    if (!has_best_ || p.eval.return_mean > best_return_) {
      // The first evaluation (before any update, or of the resumed weights) sets the bar;
      // every later one that beats it is published.
      const bool first = !has_best_;
      has_best_ = true;
      best_return_ = p.eval.return_mean;
      if (!first || trainer_.iterations() > 0) publish_snapshot();
    }
  }

  void on_checkpoint(const fs::path& latest_policy) override {
    sink_.checkpoint(latest_policy.string());
  }

  std::uint64_t next_version() const { return next_version_; }
  bool published_any() const { return published_any_; }

 private:
  // The best policy so far: written to best.safetensors (temp file, then rename) and published.
  void publish_snapshot() {
    const fs::path dir = config_.checkpoint_dir;
    auto flamingo = trainer_.snapshot_policy(dir / "best.safetensors.tmp");
    fs::rename(dir / "best.safetensors.tmp", dir / "best.safetensors");
    auto policy = std::make_shared<FlamingoSubgoalPolicy>(
        flamingo, tokenizer_, next_version_, config_.lm_preset,
        config_.job_id + " at " + std::to_string(trainer_.frames()) + " frames", cache_);
    sink_.publish(policy);  // throws when the server rejects it
    ++next_version_;
    published_any_ = true;
  }

  const server::TrainConfig& config_;
  server::ProgressSink& sink_;
  agent::HrlTrainer& trainer_;
  std::shared_ptr<const model::BpeTokenizer> tokenizer_;
  EpisodeCacheOptions cache_;
  agent::EvalStats last_eval_;
  bool has_eval_ = false;
  bool has_best_ = false;
  bool published_any_ = false;
  double best_return_ = 0.0;
  std::uint64_t next_version_ = config_.next_policy_version;
};

}  // namespace

HrlTrainingBackend::HrlTrainingBackend(std::shared_ptr<const model::BpeTokenizer> tokenizer,
                                       HrlBackendOptions options)
    : tokenizer_(std::move(tokenizer)), options_(std::move(options)) {
  if (!tokenizer_) throw std::invalid_argument("hrl backend: a tokenizer is required");
}

std::string HrlTrainingBackend::describe() const {
  return "vlmhrl-train hrl (in-process, " + options_.skills + " skills)";
}

server::TrainResult HrlTrainingBackend::run(const server::TrainConfig& config,
                                            server::ProgressSink& sink,
                                            const std::atomic<bool>& cancel) {
  if (config.target != server::TrainTarget::kHighLevel) {
    throw std::invalid_argument("hrl backend: trains HIGH_LEVEL jobs only");
  }
  if (config.source == server::ExperienceSource::kReported) {
    throw std::runtime_error(
        "source REPORTED is not implemented yet: this server trains the high-level policy only "
        "from episodes it simulates itself (source SIMULATED); reported episodes are stored "
        "but not learned from");
  }
  if (config.lm_mode != server::LmMode::kRandomInit) {
    throw std::runtime_error(
        "lm_mode TUNE_ALL and FROZEN_ALL need pretrained GPT-2 weights, which a TrainRequest "
        "cannot name yet; use LM_MODE_RANDOM_INIT (or vlmhrl-train hrl --lm-checkpoint)");
  }
  if (config.checkpoint_dir.empty()) throw std::invalid_argument("hrl backend: no checkpoint_dir");
  // The trainer learns the level's own subgoal set; the job's task must be that set.
  const auto level = env::make_level(config.level);
  if (!level->subgoals().empty() && config.task) {
    bool same = config.task->subgoals.size() == level->subgoals().size();
    for (std::size_t i = 0; same && i < level->subgoals().size(); ++i) {
      same = config.task->subgoals[i].text == level->subgoals()[i].text;
    }
    if (!same) {
      throw std::runtime_error("task " + config.task->name +
                               ": its subgoal set differs from level " + config.level +
                               "'s (the simulated trainer learns the level's own set, in its "
                               "order)");
    }
  }

  agent::HrlTrainConfig c;
  c.level = config.level;
  c.lm_preset = config.lm_preset;
  c.lm_mode = to_model(config.lm_mode);
  c.tokenizer_dir = options_.assets_dir;
  c.rollout.history_mode = config.history_mode == server::HistoryMode::kAbstract
                               ? agent::HistoryMode::kAbstract
                               : agent::HistoryMode::kFull;
  c.rollout.skill_budget = static_cast<int>(config.skill_budget_steps);
  c.skills = options_.skills;
  c.skills_dir = options_.skills_dir;
  c.frames = static_cast<std::int64_t>(config.frames);
  c.seed = config.seed;
  c.episodes_per_iteration = static_cast<int>(config.episodes_per_iteration);
  c.ppo.minibatch_episodes = static_cast<int>(config.minibatch_episodes);
  c.ppo.epochs = static_cast<int>(config.epochs);
  c.lr = config.lr;
  c.eval_interval_frames = static_cast<std::int64_t>(config.eval_interval_frames);
  c.eval_episodes = static_cast<int>(config.eval_episodes);
  c.checkpoint_seconds = options_.checkpoint_seconds;
  c.out_dir = config.checkpoint_dir;

  agent::HrlTrainer trainer(c);
  if (!trainer.resume() && !config.init_checkpoint.empty()) {
    trainer.policy().load(model::SafetensorsFile::open(config.init_checkpoint));
  }
  Listener listener(config, sink, trainer, tokenizer_, options_.cache);
  trainer.run(&cancel, &listener, /*print=*/false);

  server::TrainResult result;
  const fs::path dir = config.checkpoint_dir;
  if (config.publish_during_training) {
    // The best evaluated policy is already serving (the final evaluation took part); the
    // job's checkpoint names it so a restarted server reloads that one. Nothing published
    // means no evaluation beat the starting policy.
    if (listener.published_any()) result.checkpoint = (dir / "best.safetensors").string();
    return result;
  }
  // The file the trainer's final checkpoint wrote, which a restarted server reloads.
  result.checkpoint = (dir / "policy.safetensors").string();
  if (!cancel.load()) result.policy = load_policy(result.checkpoint, listener.next_version());
  return result;
}

server::PolicyPtr HrlTrainingBackend::load_policy(const std::string& checkpoint,
                                                  std::uint64_t version) {
  std::shared_ptr<const model::FlamingoPolicy> flamingo(
      model::FlamingoPolicy::from_checkpoint(checkpoint));
  const std::string preset = flamingo->config().lm.n_embd == 768 ? "distilgpt2" : "small";
  return std::make_shared<FlamingoSubgoalPolicy>(flamingo, tokenizer_, version, preset,
                                                 "trained, " + checkpoint, options_.cache);
}

}  // namespace vlmhrl::server_app
