// The server's configuration: defaults, a JSON config file, then command-line flags.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "vlmhrl/server/types.h"

namespace vlmhrl::server {

struct ServerConfig {
  // Network.
  std::string listen = "127.0.0.1:50051";
  std::string metrics_listen = "127.0.0.1:9464";  // empty: no metrics endpoint
  std::uint64_t max_receive_message_bytes = 64ULL << 20;
  std::uint64_t max_send_message_bytes = 16ULL << 20;
  std::string admin_token;  // empty: Train and CancelTrainJob need no token
  // Listening on an address other than loopback without an admin token is refused unless
  // this is set (someone on the network could start or cancel jobs).
  bool insecure_no_auth = false;
  // TLS: the server's certificate chain and key (PEM files; both or neither) and, for mutual
  // TLS, the CA whose client certificates are required and verified.
  std::string tls_cert_file;
  std::string tls_key_file;
  std::string tls_client_ca_file;

  // Storage.
  std::string db_path = "vlmhrl.db";
  std::string checkpoint_dir = "checkpoints";

  // Serving.
  // "uniform-random" (baseline), "flamingo" (the high-level model; the binary must link the
  // Flamingo adapter, server/app/) or "none".
  std::string policy = "uniform-random";
  // For policy "flamingo": the size preset of a fresh (untrained) model, its seed, an optional
  // policy checkpoint to serve instead, the GPT-2 tokenizer assets ("" = the build's
  // model/assets/gpt2) and the per-episode cache of model state: what its entries may hold
  // together in MiB (0 turns it off; an abstract-history episode of 16 subgoals of the small
  // model holds about 2.3 MiB) and optionally how many entries (0: no bound on the count).
  std::string model_preset = "small";
  std::uint64_t model_seed = 1;
  std::string model_checkpoint;
  std::string assets_dir;
  std::uint32_t policy_cache_mib = 640;
  std::uint32_t policy_cache_episodes = 0;
  std::uint32_t max_queue_depth = 1024;
  std::uint32_t max_batch_size = 32;
  // 0: a proposal goes to the first free worker at once, and only proposals that queue while
  // every worker is busy share a batch. A positive delay waits that long for a batch to fill,
  // which pays only for a policy whose propose_batch vectorizes (the Flamingo adapter answers
  // one query after another; measured: 2 ms delay = +2 ms p50 on every proposal).
  std::uint32_t max_batch_delay_us = 0;
  std::uint32_t batch_workers = 2;
  // Threads of the engine's pool inside one model call. 1: each batch worker computes its
  // proposal alone, so the workers are the parallelism (a pool thread beside two workers on
  // two cores only contends with them); training jobs in the server use the same pool.
  std::uint32_t model_threads = 1;
  // The deadline of a proposal whose client set none; a client's own deadline is honoured.
  std::uint32_t default_deadline_ms = 10000;
  // The retry hint (grpc-retry-pushback-ms) of every RESOURCE_EXHAUSTED answer.
  std::uint32_t retry_pushback_ms = 1000;
  std::uint32_t episode_idle_timeout_s = 600;
  HistoryMode default_history_mode = HistoryMode::kFull;

  // Request validation limits.
  std::uint32_t max_history_subgoals = 512;
  std::uint32_t max_observations = 8192;  // all observations of one history
  std::uint32_t max_text_bytes = 1024;    // goal and subgoal texts
  std::uint64_t max_image_bytes = 8ULL << 20;
  std::uint32_t max_image_side = 4096;

  // Training: jobs run at once, and queued plus running jobs beyond which Train answers
  // RESOURCE_EXHAUSTED.
  std::uint32_t job_workers = 1;
  std::uint32_t max_train_jobs = 16;

  // Process.
  std::uint32_t shutdown_grace_ms = 5000;
  std::string log_level = "info";

  // Tasks and their subgoal sets; default: the three testing levels.
  std::vector<TaskSpec> tasks;
  // Files declaring more tasks ({"tasks": {...}}, read at start; docs/robots.md): a robot
  // team's own goals, subgoals, observations and history mode, each served by its own policy.
  std::vector<std::string> task_files;
};

// Defaults, without tasks: the generic server knows no environment; the vlmhrl-server binary
// adds the testing levels' (server_app::level_tasks()) when the config names none.
ServerConfig default_config();

// Applies the keys of a JSON object (same names as the fields; "tasks" maps a task name to
// a list of {"text", "skill"} or to a task declaration, docs/robots.md) over `config`. Throws
// std::invalid_argument naming the key on an unknown key or a value of the wrong type or range.
void apply_config_json(const std::string& json_text, ServerConfig& config);
void apply_config_file(const std::string& path, ServerConfig& config);

// The tasks of a task file; throws std::invalid_argument naming the file and the key.
std::vector<TaskSpec> load_task_file(const std::string& path);
// config.tasks followed by the tasks of config.task_files, in order (what the server serves).
std::vector<TaskSpec> resolved_tasks(const ServerConfig& config);

// The resolved configuration as pretty JSON, the admin token redacted.
std::string config_to_json(const ServerConfig& config);

// Throws std::invalid_argument naming the field when a value is out of range.
void validate_config(const ServerConfig& config);

// Whether a "host:port" listen address is a loopback (or unix socket) address.
bool is_loopback_address(const std::string& listen);

}  // namespace vlmhrl::server
