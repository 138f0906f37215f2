#include "vlmhrl/server_app/hrl_backend.h"

#include <chrono>
#include <filesystem>
#include <set>
#include <stdexcept>
#include <thread>

#include "vlmhrl/agent/capacity.h"
#include "vlmhrl/agent/env_api.h"
#include "vlmhrl/agent/model_api.h"
#include "vlmhrl/agent/ppo.h"
#include "vlmhrl/agent/rollout.h"
#include "vlmhrl/agent/trainer.h"
#include "vlmhrl/base/atomic_file.h"
#include "vlmhrl/server_app/observation_bytes.h"
#include "vlmhrl/server_app/task_policy.h"

namespace vlmhrl::server_app {
namespace fs = std::filesystem;

namespace {

agent::LmMode to_model(server::LmMode m) {
  switch (m) {
    case server::LmMode::kTuneAll:
      return agent::LmMode::kTuneAll;
    case server::LmMode::kFrozenAll:
      return agent::LmMode::kFrozenAll;
    case server::LmMode::kRandomInit:
      break;
  }
  return agent::LmMode::kRandomInit;
}

// Reports the trainer's progress to the job, publishing improved policies when asked to.
class Listener final : public agent::HrlProgressListener {
 public:
  Listener(const server::TrainConfig& config, server::ProgressSink& sink,
           agent::HrlTrainer& trainer, const std::shared_ptr<const agent::BpeTokenizer>& tokenizer,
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
    std::shared_ptr<const agent::FlamingoPolicy> flamingo;
    base::replace_file_atomically(dir / "best.safetensors", [&](const fs::path& tmp) {
      flamingo = trainer_.snapshot_policy(tmp);
    });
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
  std::shared_ptr<const agent::BpeTokenizer> tokenizer_;
  EpisodeCacheOptions cache_;
  agent::EvalStats last_eval_;
  bool has_eval_ = false;
  bool has_best_ = false;
  bool published_any_ = false;
  double best_return_ = 0.0;
  std::uint64_t next_version_ = config_.next_policy_version;
};

std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// A reported episode as the PPO update reads it: the final history tokenised as the server
// tokenises proposals, its images, and per subgoal the choice, the behaviour policy's
// log-probability and value (as reported), the scaled reward and the outcome. Throws
// std::invalid_argument when the episode cannot be trained on (images instead of symbolic
// views, a subgoal without observations) and agent::CapacityExceeded for a history beyond
// the model's capacity.
agent::HrlEpisode to_hrl_episode(const server::ReportedEpisode& r,
                                 const agent::FlamingoPolicy& policy,
                                 const agent::BpeTokenizer& tokenizer,
                                 const agent::ActionSpace& actions, float reward_scale) {
  const agent::FlamingoConfig& mc = policy.config();
  const auto bytes = [&mc](const server::Observation& o) {
    return observation_bytes(o, mc, "a reported observation");
  };
  agent::HrlEpisode ep;
  ep.goal = r.history.goal;
  agent::HistoryBuilder builder(tokenizer, r.history_mode == server::HistoryMode::kAbstract
                                               ? agent::HistoryMode::kAbstract
                                               : agent::HistoryMode::kFull);
  builder.start(ep.goal);
  std::vector<agent::SubgoalView> views;  // over the report's bytes
  for (const server::SubgoalRecord& rec : r.history.subgoals) {
    if (rec.observations.empty()) throw std::invalid_argument("a subgoal without observations");
    if (rec.subgoal_id >= static_cast<std::uint32_t>(actions.num_subgoals())) {
      throw std::invalid_argument("subgoal id outside the task's set");
    }
    agent::SubgoalView view;
    for (const server::Observation& o : rec.observations) view.observations.push_back(bytes(o));
    const int steps = static_cast<int>(rec.observations.size());
    const agent::SubgoalOutcome outcome =
        rec.status == server::SubgoalStatus::kSuccess   ? agent::SubgoalOutcome::kSuccess
        : rec.status == server::SubgoalStatus::kFailure ? agent::SubgoalOutcome::kFailure
                                                        : agent::SubgoalOutcome::kInProgress;
    builder.add_subgoal(rec.subgoal_text, steps, outcome);
    const int id = static_cast<int>(rec.subgoal_id);
    ep.subgoals.push_back(id);
    ep.actions.push_back(actions.action(id));
    ep.logp_old.push_back(rec.log_prob);
    ep.value_old.push_back(rec.value);
    ep.rewards.push_back(reward_scale * static_cast<float>(rec.reward));
    ep.raw_return += rec.reward;
    ep.steps.push_back(steps);
    ep.outcomes.push_back(outcome);
    ep.frames += steps;
    views.push_back(std::move(view));
  }
  if (ep.subgoals.empty()) throw std::invalid_argument("no subgoals");
  ep.history = builder.history();
  agent::check_capacity(mc, ep.history);
  agent::gather_images(ep.history.media, 0, ep.history.media.size(),
                       bytes(r.history.initial_observation), views, ep.images, mc.image_bytes());
  ep.success = ep.raw_return > 0.0;
  return ep;
}

void save_atomically(agent::FlamingoPolicy& policy, const fs::path& path,
                     const std::map<std::string, std::string>& metadata) {
  base::replace_file_atomically(path, [&](const fs::path& tmp) { policy.save(tmp, metadata); });
}

}  // namespace

server::TrainResult HrlTrainingBackend::run_reported(const server::TrainConfig& config,
                                                     server::ProgressSink& sink,
                                                     const std::atomic<bool>& cancel) {
  if (!config.reported) throw std::runtime_error("source REPORTED: this server passes no reports");
  if (!config.task) throw std::runtime_error("source REPORTED: no task");
  agent::HrlTrainConfig c;
  c.lm_preset = config.lm_preset;
  c.lm_mode = to_model(config.lm_mode);
  const fs::path dir = config.checkpoint_dir;
  fs::create_directories(dir);
  const fs::path latest = dir / "policy.safetensors";
  // The model is the one of the weights it starts from (a policy trained on pixels learns from
  // images; a declared task's actor has one output per subgoal); fresh weights are the task's
  // model (a declared task's own, else the trainer's for the preset).
  const fs::path from = fs::exists(latest) ? latest : fs::path(config.init_checkpoint);
  const agent::FlamingoConfig fc =
      !from.empty()
          ? agent::FlamingoPolicy::config_from_checkpoint(agent::SafetensorsFile::open(from))
      : config.task->declared() ? task_model_config(*config.task)
                                : agent::hrl_model_config(c);
  const std::uint64_t seed =
      config.task->declared() && from.empty() ? config.task->own_model->seed : config.seed;
  std::shared_ptr<agent::FlamingoPolicy> policy(agent::FlamingoPolicy::create(fc, "", seed));
  std::string start = "fresh weights (seed " + std::to_string(seed) + ")";
  if (fs::exists(latest)) {
    policy->load(agent::SafetensorsFile::open(latest));
    start = "its own checkpoint " + latest.string() + " (optimizer state restarts)";
  } else if (!config.init_checkpoint.empty()) {
    policy->load(agent::SafetensorsFile::open(config.init_checkpoint));
    start = config.init_checkpoint;
  }
  std::vector<std::string> texts;
  for (const server::SubgoalSpec& sg : config.task->subgoals) texts.push_back(sg.text);
  const agent::ActionSpace actions(texts, policy->config().heads.num_actions);
  agent::AdamConfig ac;
  ac.lr = config.lr;
  agent::Adam adam(policy->params(), ac);
  agent::PpoConfig pc;
  pc.epochs = static_cast<int>(config.epochs);
  pc.minibatch_episodes = static_cast<int>(config.minibatch_episodes);
  agent::HrlPpo ppo(*policy, adam, pc, actions.mask());
  agent::AgentRng rng(agent::mix_seed(config.seed, 0x7265706f));
  const float reward_scale = agent::RolloutConfig{}.reward_scale;
  const float gamma = 0.99f, lambda = 0.99f;

  // Only episodes that end after the job starts: earlier ones came from older policies.
  std::int64_t since = now_ms();
  std::set<std::pair<std::string, std::string>> seen;
  std::uint64_t frames = 0, iteration = 0, next_version = config.next_policy_version;
  std::uint64_t skipped = 0, stale = 0;
  std::vector<agent::HrlEpisode> batch;
  const auto t0 = std::chrono::steady_clock::now();
  auto last_wait_report = t0 - std::chrono::seconds(10);
  {
    server::TrainProgressUpdate u;
    u.message = "learning from episodes reported after the job started, starting from " + start;
    sink.report(u);
  }
  while (frames < config.frames && !cancel.load()) {
    for (const server::ReportedEpisode& r :
         config.reported->finished_since(config.task->name, since, 256)) {
      since = std::max(since, r.finished_unix_ms);
      if (!seen.emplace(r.run_id, r.episode_id).second) continue;
      try {
        batch.push_back(to_hrl_episode(r, *policy, *tokenizer_, actions, reward_scale));
      } catch (const std::invalid_argument&) {
        ++skipped;
      } catch (const agent::CapacityExceeded&) {
        ++skipped;  // longer than the model reads: the update cannot use it either
      }
    }
    if (batch.size() < config.episodes_per_iteration) {
      if (std::chrono::steady_clock::now() - last_wait_report > std::chrono::seconds(5)) {
        last_wait_report = std::chrono::steady_clock::now();
        server::TrainProgressUpdate u;
        u.frames = frames;
        u.iteration = iteration;
        u.message = "waiting for reported episodes: " + std::to_string(batch.size()) + " of " +
                    std::to_string(config.episodes_per_iteration) + " for the next update";
        sink.report(u);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      continue;
    }
    // Many agents report faster than PPO updates: learn from the newest N (played by the
    // policies closest to the current one) and drop the older ones, which would otherwise
    // grow every update and make it ever more off-policy.
    if (batch.size() > config.episodes_per_iteration) {
      const std::size_t drop = batch.size() - config.episodes_per_iteration;
      stale += drop;
      batch.erase(batch.begin(), batch.begin() + static_cast<std::ptrdiff_t>(drop));
    }
    double ret = 0.0;
    for (agent::HrlEpisode& ep : batch) {
      agent::compute_advantages(ep, gamma, lambda);
      frames += static_cast<std::uint64_t>(ep.frames);
      ret += ep.raw_return;
    }
    const agent::UpdateStats st = ppo.update(batch, rng);
    ++iteration;
    server::TrainProgressUpdate u;
    u.frames = frames;
    u.iteration = iteration;
    u.train_return_mean = ret / static_cast<double>(batch.size());
    u.policy_loss = st.terms.policy;
    u.value_loss = st.terms.value;
    u.entropy = st.terms.entropy;
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    u.frames_per_second = secs > 0 ? static_cast<double>(frames) / secs : 0.0;
    char line[256];
    std::snprintf(line, sizeof line,
                  "[reported] iter %llu: %zu episodes, reported return %.3f | pol %.4f val %.4f "
                  "ent %.4f | %llu skipped, %llu older dropped",
                  static_cast<unsigned long long>(iteration), batch.size(), u.train_return_mean,
                  st.terms.policy, st.terms.value, st.terms.entropy,
                  static_cast<unsigned long long>(skipped), static_cast<unsigned long long>(stale));
    u.message = line;
    sink.report(u);
    batch.clear();
    std::map<std::string, std::string> md{{"level", config.level},
                                          {"frames", std::to_string(frames)},
                                          {"iterations", std::to_string(iteration)},
                                          {"source", "reported"}};
    save_atomically(*policy, latest, md);
    sink.checkpoint(latest.string());
    if (config.publish_during_training) {
      // Agents then act with the updated policy: the next reports are closer to on-policy.
      sink.publish(load_policy(latest.string(), next_version++));
    }
  }
  server::TrainResult result;
  if (iteration == 0) return result;  // nothing learned (cancelled while waiting)
  result.checkpoint = latest.string();
  if (config.publish_during_training) {
    result.publish_decision =
        "published each update as it trained (last v" + std::to_string(next_version - 1) + ")";
  } else if (!cancel.load()) {
    if (config.publish == server::PublishMode::kNever) {
      result.publish_decision = "not published (publish NEVER); checkpoint " + latest.string();
    } else {
      result.policy = load_policy(latest.string(), next_version);
      result.publish_decision =
          "published v" + std::to_string(next_version) +
          (config.publish == server::PublishMode::kAlways
               ? " (publish ALWAYS)"
               : ": a REPORTED job has no simulator to compare it with the served policy, so it "
                 "publishes unless told NEVER");
    }
  }
  return result;
}

HrlTrainingBackend::HrlTrainingBackend(std::shared_ptr<const agent::BpeTokenizer> tokenizer,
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
  if (config.lm_mode != server::LmMode::kRandomInit) {
    throw std::runtime_error(
        "lm_mode TUNE_ALL and FROZEN_ALL need pretrained GPT-2 weights, which a TrainRequest "
        "cannot name yet; use LM_MODE_RANDOM_INIT (or vlmhrl-train hrl --lm-checkpoint)");
  }
  if (config.checkpoint_dir.empty()) throw std::invalid_argument("hrl backend: no checkpoint_dir");
  if (config.source == server::ExperienceSource::kReported)
    return run_reported(config, sink, cancel);
  if (config.task && config.task->declared()) {
    throw std::runtime_error("task " + config.task->name +
                             " is declared by its robots: no simulator plays it here (source "
                             "REPORTED learns from their reports)");
  }
  // The trainer learns the level's own subgoal set; the job's task must be that set.
  const auto level = agent::make_level(config.level);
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
    trainer.policy().load(agent::SafetensorsFile::open(config.init_checkpoint));
  }
  Listener listener(config, sink, trainer, tokenizer_, options_.cache);
  const agent::EvalStats final_eval = trainer.run(&cancel, &listener, /*print=*/false);

  server::TrainResult result;
  const fs::path dir = config.checkpoint_dir;
  if (config.publish_during_training) {
    // The best evaluated policy is already serving (the final evaluation took part); the
    // job's checkpoint names it so a restarted server reloads that one. Nothing published
    // means no evaluation beat the starting policy.
    if (listener.published_any()) {
      result.checkpoint = (dir / "best.safetensors").string();
      result.publish_decision = "published each better evaluation as it trained (last v" +
                                std::to_string(listener.next_version() - 1) + ")";
    } else {
      result.publish_decision = "nothing published: no evaluation beat the job's first";
    }
    return result;
  }
  // The file the trainer's final checkpoint wrote, which a restarted server reloads.
  result.checkpoint = (dir / "policy.safetensors").string();
  if (cancel.load()) return result;
  decide_publication(config, trainer, final_eval, listener.next_version(), result);
  return result;
}

void HrlTrainingBackend::decide_publication(const server::TrainConfig& config,
                                            agent::HrlTrainer& trainer,
                                            const agent::EvalStats& final_eval,
                                            std::uint64_t version, server::TrainResult& result) {
  const std::string v = "v" + std::to_string(version);
  char ours[96];
  std::snprintf(ours, sizeof ours, "%.3f (success %.2f)", final_eval.return_mean,
                final_eval.success_rate);
  if (config.publish == server::PublishMode::kNever) {
    result.publish_decision = std::string("not published (publish NEVER): its evaluation ") + ours +
                              "; checkpoint " + result.checkpoint;
    return;
  }
  auto publish = [&](const std::string& why) {
    result.policy = load_policy(result.checkpoint, version);
    result.publish_decision = "published " + v + ": " + why;
  };
  if (config.publish == server::PublishMode::kAlways) {
    publish(std::string("publish ALWAYS; its evaluation ") + ours);
    return;
  }
  if (final_eval.episodes == 0) {
    publish("no evaluation to compare (eval_episodes 0)");
    return;
  }
  const server::PolicyPtr served = config.served_policy ? config.served_policy() : nullptr;
  const fs::path served_file = fs::path(config.checkpoint_dir) / "served-policy.eval.safetensors";
  if (!served || !served->save_weights(served_file.string())) {
    publish(std::string("its evaluation ") + ours + "; the served policy (" +
            (served ? served->describe() : std::string("none")) +
            ") has no weights to evaluate on the same episodes");
    return;
  }
  agent::EvalStats theirs;
  {
    std::unique_ptr<agent::FlamingoPolicy> other =
        agent::FlamingoPolicy::from_checkpoint(served_file);
    theirs = trainer.evaluate(*other, final_eval.episodes);
  }
  fs::remove(served_file);
  char words[256];
  std::snprintf(
      words, sizeof words,
      "its evaluation %s %s the served v%llu's %.3f (success %.2f) on the same %d episodes", ours,
      final_eval.return_mean > theirs.return_mean ? "beats" : "does not beat",
      static_cast<unsigned long long>(served->version()), theirs.return_mean, theirs.success_rate,
      final_eval.episodes);
  if (final_eval.return_mean > theirs.return_mean) {
    publish(words);
  } else {
    result.publish_decision =
        std::string("not published: ") + words + " (--publish always publishes anyway)";
  }
}

server::PolicyPtr HrlTrainingBackend::load_policy(const std::string& checkpoint,
                                                  std::uint64_t version) {
  std::shared_ptr<const agent::FlamingoPolicy> flamingo(
      agent::FlamingoPolicy::from_checkpoint(checkpoint));
  const std::string preset = flamingo->config().lm.n_embd == 768 ? "distilgpt2" : "small";
  return std::make_shared<FlamingoSubgoalPolicy>(flamingo, tokenizer_, version, preset,
                                                 "trained, " + checkpoint, options_.cache);
}

}  // namespace vlmhrl::server_app
