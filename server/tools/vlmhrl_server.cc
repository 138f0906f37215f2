// vlmhrl-server: serves subgoal proposals, experience reports and training jobs.
//   vlmhrl-server [--config FILE] [--listen HOST:PORT] [--db PATH] ... (see --help)
// Flags override the config file, which overrides the defaults; the resolved
// configuration is printed on stdout at start. SIGTERM/SIGINT stop it gracefully (exit 0).
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <pthread.h>
#include <CLI/CLI.hpp>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <optional>

#include "vlmhrl/server/config.h"
#include "vlmhrl/server/server.h"

namespace {

template <typename T>
void add(CLI::App& app, const std::string& name, std::optional<T>& slot, const std::string& help) {
  app.add_option_function<T>(
      name, [&slot](const T& v) { slot = v; }, help);
}

}  // namespace

int main(int argc, char** argv) {
  using vlmhrl::server::ServerConfig;
  CLI::App app{"vlmhrl-server: proposes subgoals for agents, stores their experience, trains"};
  std::string config_file;
  bool print_config = false;
  std::optional<std::string> listen, metrics_listen, db, checkpoint_dir, admin_token,
      admin_token_file, policy, log_level, history_mode;
  std::optional<std::uint64_t> max_receive, max_send;
  std::optional<std::uint32_t> queue_depth, batch_size, batch_delay, batch_workers, deadline, idle,
      job_workers, grace;
  app.add_option("--config", config_file, "JSON config file (keys as printed at start)");
  add(app, "--listen", listen, "gRPC address, host:port (default 127.0.0.1:50051)");
  add(app, "--metrics-listen", metrics_listen, "Prometheus address host:port; \"\" disables");
  add(app, "--db", db, "SQLite database path (default vlmhrl.db)");
  add(app, "--checkpoint-dir", checkpoint_dir, "where training jobs write checkpoints");
  add(app, "--admin-token", admin_token, "bearer token required by Train and CancelTrainJob");
  add(app, "--admin-token-file", admin_token_file, "read the admin token from this file");
  add(app, "--policy", policy, "initial policy: uniform-random (baseline) or none");
  add(app, "--default-history-mode", history_mode, "full or abstract");
  add(app, "--max-receive-bytes", max_receive, "largest request accepted (default 64 MiB)");
  add(app, "--max-send-bytes", max_send, "largest reply sent (default 16 MiB)");
  add(app, "--max-queue-depth", queue_depth, "proposals waiting before RESOURCE_EXHAUSTED");
  add(app, "--max-batch-size", batch_size, "most proposals per policy call");
  add(app, "--max-batch-delay-us", batch_delay, "longest wait to fill a batch, microseconds");
  add(app, "--batch-workers", batch_workers, "threads answering proposal batches (default 2)");
  add(app, "--default-deadline-ms", deadline, "deadline of a proposal that has none");
  add(app, "--episode-idle-timeout-s", idle, "idle time after which an episode is dropped");
  add(app, "--job-workers", job_workers, "training jobs run at once (default 1)");
  add(app, "--shutdown-grace-ms", grace, "how long a shutdown drains in-flight calls");
  add(app, "--log-level", log_level, "trace, debug, info, warn, error, critical or off");
  app.add_flag("--print-config", print_config, "print the resolved configuration and exit");
  CLI11_PARSE(app, argc, argv);

  ServerConfig c = vlmhrl::server::default_config();
  try {
    if (!config_file.empty()) vlmhrl::server::apply_config_file(config_file, c);
    if (listen) c.listen = *listen;
    if (metrics_listen) c.metrics_listen = *metrics_listen;
    if (db) c.db_path = *db;
    if (checkpoint_dir) c.checkpoint_dir = *checkpoint_dir;
    if (admin_token) c.admin_token = *admin_token;
    if (admin_token_file) {
      std::ifstream in(*admin_token_file);
      if (!in) throw std::invalid_argument("--admin-token-file: cannot read " + *admin_token_file);
      std::getline(in, c.admin_token);
    }
    if (policy) c.policy = *policy;
    if (history_mode) {
      vlmhrl::server::apply_config_json("{\"default_history_mode\":\"" + *history_mode + "\"}", c);
    }
    if (max_receive) c.max_receive_message_bytes = *max_receive;
    if (max_send) c.max_send_message_bytes = *max_send;
    if (queue_depth) c.max_queue_depth = *queue_depth;
    if (batch_size) c.max_batch_size = *batch_size;
    if (batch_delay) c.max_batch_delay_us = *batch_delay;
    if (batch_workers) c.batch_workers = *batch_workers;
    if (deadline) c.default_deadline_ms = *deadline;
    if (idle) c.episode_idle_timeout_s = *idle;
    if (job_workers) c.job_workers = *job_workers;
    if (grace) c.shutdown_grace_ms = *grace;
    if (log_level) c.log_level = *log_level;
    vlmhrl::server::validate_config(c);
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
    vlmhrl::server::Server server(c);
    server.start();
    int sig = 0;
    sigwait(&stop_signals, &sig);
    spdlog::info("received {}", sig == SIGTERM ? "SIGTERM" : "SIGINT");
    server.shutdown();
  } catch (const std::exception& e) {
    spdlog::critical("{}", e.what());
    return 1;
  }
  return 0;
}
