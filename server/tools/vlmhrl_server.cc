// vlmhrl-server: serves subgoal proposals, experience reports and training jobs.
//   vlmhrl-server [--config FILE] [--listen HOST:PORT] [--db PATH] ... (see --help)
// Flags override the config file, which overrides the defaults; the resolved
// configuration is printed on stdout at start. SIGTERM/SIGINT stop it gracefully (exit 0).
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <pthread.h>
#include <CLI/CLI.hpp>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <vector>

#include "vlmhrl/server/config.h"
#include "vlmhrl/server/server.h"
#include "vlmhrl/server/startup.h"
#ifdef VLMHRL_HAVE_SERVER_APP
#include "vlmhrl/agent/digest.h"
#include "vlmhrl/model/threads.h"
#include "vlmhrl/server_app/flamingo_policy.h"
#include "vlmhrl/server_app/hrl_backend.h"
#include "vlmhrl/server_app/level_tasks.h"
#include "vlmhrl/server_app/skill_backend.h"
#include "vlmhrl/server_app/skill_library_runner.h"
#include "vlmhrl/server_app/subgoal_text.h"
#include "vlmhrl/server_app/task_policy.h"
#endif

namespace {

template <typename T>
void add(CLI::App& app, const std::string& name, std::optional<T>& slot, const std::string& help) {
  app.add_option_function<T>(
      name, [&slot](const T& v) { slot = v; }, help);
}

// The model-backed components: the Flamingo policy (when config.policy is "flamingo"), the
// training backends (HIGH_LEVEL; SKILL and BASELINE with skills/), the skill library for
// RunSkill, or nothing when this binary was built without agent/.
vlmhrl::server::ServerComponents make_components(const vlmhrl::server::ServerConfig& c,
                                                 const std::string& skills,
                                                 const std::string& skills_dir) {
  vlmhrl::server::ServerComponents comp;
#ifdef VLMHRL_HAVE_SERVER_APP
  namespace app = vlmhrl::server_app;
  comp.subgoal_text = app::subgoal_text_in_episode;
  auto tokenizer = app::load_tokenizer(c.assets_dir);
  app::EpisodeCacheOptions cache;
  cache.max_bytes = std::size_t{c.policy_cache_mib} << 20;
  cache.max_episodes = c.policy_cache_episodes;
  cache.idle_timeout = std::chrono::seconds(c.episode_idle_timeout_s);
  if (c.policy == "flamingo") {
    comp.initial_policy_identity =
        c.model_checkpoint.empty()
            ? "flamingo untrained preset=" + c.model_preset +
                  " seed=" + std::to_string(c.model_seed)
            : "flamingo checkpoint sha256=" + vlmhrl::agent::sha256_file(c.model_checkpoint);
    comp.make_policy = [c, tokenizer, cache](std::uint64_t version) -> vlmhrl::server::PolicyPtr {
      if (!c.model_checkpoint.empty()) {
        std::shared_ptr<const vlmhrl::model::FlamingoPolicy> m(
            vlmhrl::model::FlamingoPolicy::from_checkpoint(c.model_checkpoint));
        return std::make_shared<app::FlamingoSubgoalPolicy>(m, tokenizer, version, c.model_preset,
                                                            c.model_checkpoint, cache);
      }
      return std::make_shared<app::FlamingoSubgoalPolicy>(
          app::make_untrained_flamingo(c.model_preset, c.model_seed), tokenizer, version,
          c.model_preset, "untrained, seed " + std::to_string(c.model_seed), cache);
    };
  }
  comp.make_task_policy = [tokenizer, cache](const vlmhrl::server::TaskSpec& task,
                                             std::uint64_t version) {
    return app::make_task_policy(task, version, tokenizer, cache);
  };
  app::HrlBackendOptions hrl;
  hrl.skills = skills;
  hrl.skills_dir = skills_dir;
  hrl.assets_dir = c.assets_dir;
  hrl.cache = cache;
  comp.backends[vlmhrl::server::TrainTarget::kHighLevel] =
      std::make_shared<app::HrlTrainingBackend>(tokenizer, hrl);
#ifdef VLMHRL_HAVE_SKILLS
  // RunSkill serves the trained skills of --skills-dir, plus those finished SKILL jobs
  // installed into <checkpoint-dir>/skills (kept across restarts).
  try {
    const std::filesystem::path dir = skills_dir.empty()
                                          ? vlmhrl::skills::SkillLibrary::default_dir()
                                          : std::filesystem::path(skills_dir);
    app::SkillInstallOptions install;
    install.install_dir = std::filesystem::path(c.checkpoint_dir) / "skills";
    auto runner =
        std::make_shared<app::SkillLibraryRunner>(vlmhrl::skills::SkillLibrary::load(dir), install);
    if (runner->skills().empty()) {
      spdlog::info(
          "no trained skills in {} or {}: RunSkill serves none until a SKILL job "
          "installs one",
          dir.string(), install.install_dir.string());
    }
    comp.skills = std::move(runner);
  } catch (const std::exception& e) {
    spdlog::warn("skills not loaded: {}", e.what());
  }
  comp.backends[vlmhrl::server::TrainTarget::kSkill] =
      std::make_shared<app::SkillTrainingBackend>(vlmhrl::server::TrainTarget::kSkill);
  comp.backends[vlmhrl::server::TrainTarget::kBaseline] =
      std::make_shared<app::SkillTrainingBackend>(vlmhrl::server::TrainTarget::kBaseline);
#else
  comp.unavailable[vlmhrl::server::TrainTarget::kSkill] =
      "this server was built without skills/ (no skill-training backend)";
  comp.unavailable[vlmhrl::server::TrainTarget::kBaseline] =
      "this server was built without skills/ (no baseline-training backend)";
#endif
#else
  (void)skills;
  (void)skills_dir;
  if (c.policy == "flamingo") {
    throw std::invalid_argument("--policy flamingo: this build has no agent/ module");
  }
#endif
  return comp;
}

}  // namespace

int main(int argc, char** argv) {
  using vlmhrl::server::ServerConfig;
  CLI::App app{"vlmhrl-server: proposes subgoals for agents, stores their experience, trains"};
  std::string config_file;
  bool print_config = false;
  std::optional<std::string> listen, metrics_listen, db, checkpoint_dir, admin_token,
      admin_token_file, policy, log_level, history_mode, tls_cert, tls_key, tls_client_ca;
  std::optional<std::uint64_t> max_receive, max_send;
  std::optional<std::uint32_t> queue_depth, batch_size, batch_delay, batch_workers, deadline, idle,
      job_workers, grace, max_jobs, pushback, model_threads;
  app.add_option("--config", config_file, "JSON config file (keys as printed at start)");
  add(app, "--listen", listen, "gRPC address, host:port (default 127.0.0.1:50051)");
  add(app, "--metrics-listen", metrics_listen, "Prometheus address host:port; \"\" disables");
  add(app, "--db", db, "SQLite database path (default vlmhrl.db)");
  add(app, "--checkpoint-dir", checkpoint_dir, "where training jobs write checkpoints");
  add(app, "--admin-token", admin_token, "bearer token required by Train and CancelTrainJob");
  add(app, "--admin-token-file", admin_token_file,
      "read the admin token from this file (env VLMHRL_ADMIN_TOKEN_FILE; or the token itself "
      "in VLMHRL_ADMIN_TOKEN)");
  bool insecure_no_auth = false;
  app.add_flag("--insecure-no-auth", insecure_no_auth,
               "allow a non-loopback listen address without an admin token");
  add(app, "--tls-cert", tls_cert, "PEM certificate chain: serve TLS (with --tls-key)");
  add(app, "--tls-key", tls_key, "PEM private key of --tls-cert");
  add(app, "--tls-client-ca", tls_client_ca,
      "PEM CA: require client certificates it signed (mutual TLS)");
  add(app, "--policy", policy,
      "initial policy: flamingo (the high-level model), uniform-random (baseline) or none");
  std::optional<std::string> model_preset, model_checkpoint, assets_dir;
  std::optional<std::uint64_t> model_seed;
  std::optional<std::uint32_t> cache_episodes, cache_mib;
  std::string skills = "oracle", skills_dir;
  add(app, "--model-preset", model_preset, "flamingo model size: small (default) or distilgpt2");
  add(app, "--model-seed", model_seed, "seed of the untrained flamingo model (default 1)");
  add(app, "--model-checkpoint", model_checkpoint, "serve this policy.safetensors instead");
  add(app, "--assets-dir", assets_dir, "GPT-2 tokenizer files (default: the build's)");
  add(app, "--policy-cache-mib", cache_mib,
      "MiB the per-episode cache may hold (0 = off; default 640, about 2.3 MiB per "
      "16-subgoal abstract episode of small)");
  add(app, "--policy-cache-episodes", cache_episodes,
      "most episodes the cache keeps (default 0: bounded by --policy-cache-mib alone)");
  app.add_option("--skills", skills,
                 "skills of simulated training: oracle (privileged expert) or pretrained")
      ->capture_default_str();
  app.add_option("--skills-dir", skills_dir, "pretrained skill checkpoints");
  add(app, "--default-history-mode", history_mode, "full or abstract");
  add(app, "--max-receive-bytes", max_receive, "largest request accepted (default 64 MiB)");
  add(app, "--max-send-bytes", max_send, "largest reply sent (default 16 MiB)");
  add(app, "--max-queue-depth", queue_depth, "proposals waiting before RESOURCE_EXHAUSTED");
  add(app, "--max-batch-size", batch_size, "most proposals per policy call");
  add(app, "--max-batch-delay-us", batch_delay,
      "longest wait to fill a batch, microseconds (default 0)");
  add(app, "--batch-workers", batch_workers, "threads answering proposal batches (default 2)");
  add(app, "--model-threads", model_threads,
      "engine threads inside one model call (default 1: the batch workers are the parallelism)");
  add(app, "--default-deadline-ms", deadline,
      "deadline of a proposal whose client set none (a client's own is honoured)");
  add(app, "--episode-idle-timeout-s", idle, "idle time after which an episode is dropped");
  add(app, "--job-workers", job_workers, "training jobs run at once (default 1)");
  add(app, "--max-train-jobs", max_jobs,
      "queued plus running jobs before Train answers RESOURCE_EXHAUSTED (default 16)");
  add(app, "--retry-pushback-ms", pushback,
      "retry hint of RESOURCE_EXHAUSTED answers, milliseconds (default 1000)");
  add(app, "--shutdown-grace-ms", grace, "how long a shutdown drains in-flight calls");
  add(app, "--log-level", log_level, "trace, debug, info, warn, error, critical or off");
  std::vector<std::string> task_files;
  app.add_option("--task-file", task_files,
                 "a task file declaring robots' own tasks ({\"tasks\": {...}}, docs/robots.md); "
                 "repeatable, added to the config's task_files");
  std::optional<std::string> address_file;
  add(app, "--address-file", address_file,
      "once listening, write the address a local client dials (host:port) to this file; "
      "removed at exit (env VLMHRL_ADDRESS_FILE)");
  app.add_flag("--print-config", print_config, "print the resolved configuration and exit");
  CLI11_PARSE(app, argc, argv);

  ServerConfig c = vlmhrl::server::default_config();
#ifdef VLMHRL_HAVE_SERVER_APP
  c.policy = "flamingo";  // this binary serves the high-level model unless told otherwise
#endif
  try {
    if (!config_file.empty()) vlmhrl::server::apply_config_file(config_file, c);
#ifdef VLMHRL_HAVE_SERVER_APP
    if (c.tasks.empty()) c.tasks = vlmhrl::server_app::level_tasks();
#endif
    if (listen) c.listen = *listen;
    if (metrics_listen) c.metrics_listen = *metrics_listen;
    if (db) c.db_path = *db;
    if (checkpoint_dir) c.checkpoint_dir = *checkpoint_dir;
    // The token: a flag, else a file (flag or environment), else the environment.
    const char* env_token = std::getenv("VLMHRL_ADMIN_TOKEN");
    const char* env_token_file = std::getenv("VLMHRL_ADMIN_TOKEN_FILE");
    if (!admin_token_file && env_token_file && *env_token_file) admin_token_file = env_token_file;
    if (admin_token) {
      c.admin_token = *admin_token;
    } else if (admin_token_file) {
      std::ifstream in(*admin_token_file);
      if (!in) throw std::invalid_argument("--admin-token-file: cannot read " + *admin_token_file);
      std::getline(in, c.admin_token);
      if (c.admin_token.empty()) {
        throw std::invalid_argument("--admin-token-file: " + *admin_token_file + " is empty");
      }
    } else if (env_token && *env_token) {
      c.admin_token = env_token;
    }
    if (insecure_no_auth) c.insecure_no_auth = true;
    if (tls_cert) c.tls_cert_file = *tls_cert;
    if (tls_key) c.tls_key_file = *tls_key;
    if (tls_client_ca) c.tls_client_ca_file = *tls_client_ca;
    if (policy) c.policy = *policy;
    if (model_preset) c.model_preset = *model_preset;
    if (model_seed) c.model_seed = *model_seed;
    if (model_checkpoint) c.model_checkpoint = *model_checkpoint;
    if (assets_dir) c.assets_dir = *assets_dir;
    if (cache_episodes) c.policy_cache_episodes = *cache_episodes;
    if (cache_mib) c.policy_cache_mib = *cache_mib;
    if (history_mode) {
      vlmhrl::server::apply_config_json("{\"default_history_mode\":\"" + *history_mode + "\"}", c);
    }
    if (max_receive) c.max_receive_message_bytes = *max_receive;
    if (max_send) c.max_send_message_bytes = *max_send;
    if (queue_depth) c.max_queue_depth = *queue_depth;
    if (batch_size) c.max_batch_size = *batch_size;
    if (batch_delay) c.max_batch_delay_us = *batch_delay;
    if (batch_workers) c.batch_workers = *batch_workers;
    if (model_threads) c.model_threads = *model_threads;
    if (deadline) c.default_deadline_ms = *deadline;
    if (idle) c.episode_idle_timeout_s = *idle;
    if (job_workers) c.job_workers = *job_workers;
    if (max_jobs) c.max_train_jobs = *max_jobs;
    if (pushback) c.retry_pushback_ms = *pushback;
    if (grace) c.shutdown_grace_ms = *grace;
    if (log_level) c.log_level = *log_level;
    c.task_files.insert(c.task_files.end(), task_files.begin(), task_files.end());
    vlmhrl::server::validate_config(c);
    if (!address_file) {
      if (const char* env = std::getenv("VLMHRL_ADDRESS_FILE"); env && *env) address_file = env;
    }
  } catch (const std::exception& e) {
    std::cerr << "vlmhrl-server: " << e.what() << "\n";
    return 2;
  }

  std::cout << vlmhrl::server::config_to_json(c) << std::endl;
  if (print_config) return 0;

  auto logger = spdlog::stderr_color_mt("vlmhrl");
  logger->set_pattern("%Y-%m-%dT%H:%M:%S.%e%z level=%l thread=%t %v");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::from_str(c.log_level));

  // Block the stop signals in every thread; this one waits for them.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  try {
#ifdef VLMHRL_HAVE_SERVER_APP
    vlmhrl::model::set_num_threads(static_cast<int>(c.model_threads));
#endif
    if (!c.db_path.empty() && c.db_path != ":memory:") {
      const std::filesystem::path db_dir = std::filesystem::path(c.db_path).parent_path();
      vlmhrl::server::check_writable_dir(db_dir.empty() ? "." : db_dir,
                                         "the database folder (--db)");
    }
    vlmhrl::server::check_writable_dir(c.checkpoint_dir,
                                       "the checkpoint folder (--checkpoint-dir)");
    vlmhrl::server::Server server(c, make_components(c, skills, skills_dir));
    server.start();
    if (address_file) vlmhrl::server::write_address_file(*address_file, c.listen, server.port());
    int sig = 0;
    sigwait(&stop_signals, &sig);
    spdlog::info("received {}", sig == SIGTERM ? "SIGTERM" : "SIGINT");
    server.shutdown();
  } catch (const std::exception& e) {
    spdlog::critical("{}", e.what());
    if (address_file) std::filesystem::remove(*address_file);
    return 1;
  }
  if (address_file) std::filesystem::remove(*address_file);
  return 0;
}
