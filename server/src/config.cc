#include "vlmhrl/server/config.h"

#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "task_json.h"
#include "vlmhrl/server/task_registry.h"

namespace vlmhrl::server {
namespace {

using nlohmann::json;

template <typename T>
void read_uint(const json& v, const std::string& key, T& out) {
  if (!v.is_number_unsigned() && !(v.is_number_integer() && v.get<std::int64_t>() >= 0)) {
    throw std::invalid_argument("config." + key + ": expected a non-negative integer");
  }
  const auto x = v.get<std::uint64_t>();
  if (x > std::numeric_limits<T>::max()) {
    throw std::invalid_argument("config." + key + ": " + std::to_string(x) + " is too large");
  }
  out = static_cast<T>(x);
}

void read_string(const json& v, const std::string& key, std::string& out) {
  if (!v.is_string()) throw std::invalid_argument("config." + key + ": expected a string");
  out = v.get<std::string>();
}

std::string mode_name(HistoryMode m) {
  return m == HistoryMode::kAbstract ? "abstract" : "full";
}

}  // namespace

ServerConfig default_config() {
  return ServerConfig{};
}

void apply_config_json(const std::string& json_text, ServerConfig& c) {
  json j;
  try {
    j = json::parse(json_text);
  } catch (const json::exception& e) {
    throw std::invalid_argument(std::string("config: not valid JSON: ") + e.what());
  }
  if (!j.is_object()) throw std::invalid_argument("config: expected a JSON object");
  for (const auto& [key, v] : j.items()) {
    if (key == "listen") {
      read_string(v, key, c.listen);
    } else if (key == "metrics_listen") {
      read_string(v, key, c.metrics_listen);
    } else if (key == "max_receive_message_bytes") {
      read_uint(v, key, c.max_receive_message_bytes);
    } else if (key == "max_send_message_bytes") {
      read_uint(v, key, c.max_send_message_bytes);
    } else if (key == "admin_token") {
      read_string(v, key, c.admin_token);
    } else if (key == "insecure_no_auth") {
      if (!v.is_boolean()) throw std::invalid_argument("config.insecure_no_auth: expected a bool");
      c.insecure_no_auth = v.get<bool>();
    } else if (key == "tls_cert_file") {
      read_string(v, key, c.tls_cert_file);
    } else if (key == "tls_key_file") {
      read_string(v, key, c.tls_key_file);
    } else if (key == "tls_client_ca_file") {
      read_string(v, key, c.tls_client_ca_file);
    } else if (key == "db_path") {
      read_string(v, key, c.db_path);
    } else if (key == "checkpoint_dir") {
      read_string(v, key, c.checkpoint_dir);
    } else if (key == "policy") {
      read_string(v, key, c.policy);
    } else if (key == "model_preset") {
      read_string(v, key, c.model_preset);
    } else if (key == "model_seed") {
      read_uint(v, key, c.model_seed);
    } else if (key == "model_checkpoint") {
      read_string(v, key, c.model_checkpoint);
    } else if (key == "assets_dir") {
      read_string(v, key, c.assets_dir);
    } else if (key == "policy_cache_mib") {
      read_uint(v, key, c.policy_cache_mib);
    } else if (key == "policy_cache_episodes") {
      read_uint(v, key, c.policy_cache_episodes);
    } else if (key == "max_queue_depth") {
      read_uint(v, key, c.max_queue_depth);
    } else if (key == "max_batch_size") {
      read_uint(v, key, c.max_batch_size);
    } else if (key == "max_batch_delay_us") {
      read_uint(v, key, c.max_batch_delay_us);
    } else if (key == "batch_workers") {
      read_uint(v, key, c.batch_workers);
    } else if (key == "model_threads") {
      read_uint(v, key, c.model_threads);
    } else if (key == "default_deadline_ms") {
      read_uint(v, key, c.default_deadline_ms);
    } else if (key == "retry_pushback_ms") {
      read_uint(v, key, c.retry_pushback_ms);
    } else if (key == "episode_idle_timeout_s") {
      read_uint(v, key, c.episode_idle_timeout_s);
    } else if (key == "default_history_mode") {
      std::string m;
      read_string(v, key, m);
      if (m == "full") {
        c.default_history_mode = HistoryMode::kFull;
      } else if (m == "abstract") {
        c.default_history_mode = HistoryMode::kAbstract;
      } else {
        throw std::invalid_argument("config.default_history_mode: \"" + m +
                                    "\" is not \"full\" or \"abstract\"");
      }
    } else if (key == "max_history_subgoals") {
      read_uint(v, key, c.max_history_subgoals);
    } else if (key == "max_observations") {
      read_uint(v, key, c.max_observations);
    } else if (key == "max_text_bytes") {
      read_uint(v, key, c.max_text_bytes);
    } else if (key == "max_image_bytes") {
      read_uint(v, key, c.max_image_bytes);
    } else if (key == "max_image_side") {
      read_uint(v, key, c.max_image_side);
    } else if (key == "job_workers") {
      read_uint(v, key, c.job_workers);
    } else if (key == "max_train_jobs") {
      read_uint(v, key, c.max_train_jobs);
    } else if (key == "shutdown_grace_ms") {
      read_uint(v, key, c.shutdown_grace_ms);
    } else if (key == "log_level") {
      read_string(v, key, c.log_level);
    } else if (key == "tasks") {
      c.tasks = tasks_from_json(v, "config.tasks");
    } else if (key == "task_files") {
      if (!v.is_array()) throw std::invalid_argument("config.task_files: expected a list of paths");
      c.task_files.clear();
      for (std::size_t i = 0; i < v.size(); ++i) {
        c.task_files.emplace_back();
        read_string(v[i], key + "[" + std::to_string(i) + "]", c.task_files.back());
      }
    } else {
      throw std::invalid_argument("config: unknown key \"" + key + "\"");
    }
  }
}

std::vector<TaskSpec> load_task_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument("task file " + path + ": cannot read it");
  json j;
  try {
    j = json::parse(in);
  } catch (const json::exception& e) {
    throw std::invalid_argument("task file " + path + ": not valid JSON: " + e.what());
  }
  if (!j.is_object() || !j.contains("tasks") || j.size() != 1) {
    throw std::invalid_argument("task file " + path + ": expected {\"tasks\": {...}}");
  }
  return tasks_from_json(j["tasks"], path + ": tasks");
}

std::vector<TaskSpec> resolved_tasks(const ServerConfig& config) {
  std::vector<TaskSpec> all = config.tasks;
  for (const std::string& f : config.task_files) {
    for (TaskSpec& t : load_task_file(f)) all.push_back(std::move(t));
  }
  return all;
}

void apply_config_file(const std::string& path, ServerConfig& config) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument("config file " + path + ": cannot be read");
  std::stringstream ss;
  ss << in.rdbuf();
  apply_config_json(ss.str(), config);
}

std::string config_to_json(const ServerConfig& c) {
  json j;
  j["listen"] = c.listen;
  j["metrics_listen"] = c.metrics_listen;
  j["max_receive_message_bytes"] = c.max_receive_message_bytes;
  j["max_send_message_bytes"] = c.max_send_message_bytes;
  j["admin_token"] = c.admin_token.empty() ? "" : "<redacted>";
  j["insecure_no_auth"] = c.insecure_no_auth;
  j["tls_cert_file"] = c.tls_cert_file;
  j["tls_key_file"] = c.tls_key_file;
  j["tls_client_ca_file"] = c.tls_client_ca_file;
  j["db_path"] = c.db_path;
  j["checkpoint_dir"] = c.checkpoint_dir;
  j["policy"] = c.policy;
  j["model_preset"] = c.model_preset;
  j["model_seed"] = c.model_seed;
  j["model_checkpoint"] = c.model_checkpoint;
  j["assets_dir"] = c.assets_dir;
  j["policy_cache_mib"] = c.policy_cache_mib;
  j["policy_cache_episodes"] = c.policy_cache_episodes;
  j["max_queue_depth"] = c.max_queue_depth;
  j["max_batch_size"] = c.max_batch_size;
  j["max_batch_delay_us"] = c.max_batch_delay_us;
  j["batch_workers"] = c.batch_workers;
  j["model_threads"] = c.model_threads;
  j["default_deadline_ms"] = c.default_deadline_ms;
  j["retry_pushback_ms"] = c.retry_pushback_ms;
  j["episode_idle_timeout_s"] = c.episode_idle_timeout_s;
  j["default_history_mode"] = mode_name(c.default_history_mode);
  j["max_history_subgoals"] = c.max_history_subgoals;
  j["max_observations"] = c.max_observations;
  j["max_text_bytes"] = c.max_text_bytes;
  j["max_image_bytes"] = c.max_image_bytes;
  j["max_image_side"] = c.max_image_side;
  j["job_workers"] = c.job_workers;
  j["max_train_jobs"] = c.max_train_jobs;
  j["shutdown_grace_ms"] = c.shutdown_grace_ms;
  j["log_level"] = c.log_level;
  j["tasks"] = tasks_to_json(c.tasks);
  j["task_files"] = c.task_files;
  return j.dump(2);
}

bool is_loopback_address(const std::string& listen) {
  if (listen.rfind("unix:", 0) == 0) return true;
  std::string host;
  if (!listen.empty() && listen.front() == '[') {
    host = listen.substr(1, listen.find(']') == std::string::npos ? 0 : listen.find(']') - 1);
  } else {
    const auto colon = listen.rfind(':');
    host = colon == std::string::npos ? listen : listen.substr(0, colon);
  }
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

void validate_config(const ServerConfig& c) {
  auto require = [](bool ok, const std::string& msg) {
    if (!ok) throw std::invalid_argument("config." + msg);
  };
  require(!c.listen.empty(), "listen: must not be empty");
  require(c.tls_cert_file.empty() == c.tls_key_file.empty(),
          "tls_cert_file, tls_key_file: give both (the certificate and its key) or neither");
  require(c.tls_client_ca_file.empty() || !c.tls_cert_file.empty(),
          "tls_client_ca_file: client certificates need TLS (tls_cert_file and tls_key_file)");
  require(is_loopback_address(c.listen) || !c.admin_token.empty() || c.insecure_no_auth,
          "listen: " + c.listen +
              " is reachable from other hosts but no admin token is set, so anyone could "
              "start or cancel training jobs: set admin_token (--admin-token-file, or the "
              "VLMHRL_ADMIN_TOKEN environment variable), or accept that with insecure_no_auth "
              "(--insecure-no-auth)");
  require(c.policy == "uniform-random" || c.policy == "flamingo" || c.policy == "none",
          "policy: \"" + c.policy + "\" is not \"uniform-random\", \"flamingo\" or \"none\"");
  require(c.model_preset == "small" || c.model_preset == "distilgpt2",
          "model_preset: \"" + c.model_preset + "\" is not \"small\" or \"distilgpt2\"");
  require(c.max_receive_message_bytes >= 1024 && c.max_receive_message_bytes <= (1ULL << 31) - 1,
          "max_receive_message_bytes: must be in [1024, 2^31-1]");
  require(c.max_send_message_bytes >= 1024 && c.max_send_message_bytes <= (1ULL << 31) - 1,
          "max_send_message_bytes: must be in [1024, 2^31-1]");
  require(c.max_queue_depth >= 1, "max_queue_depth: must be at least 1");
  require(c.max_batch_size >= 1, "max_batch_size: must be at least 1");
  require(c.batch_workers >= 1 && c.batch_workers <= 256, "batch_workers: must be in [1, 256]");
  require(c.job_workers >= 1 && c.job_workers <= 64, "job_workers: must be in [1, 64]");
  require(c.model_threads >= 1 && c.model_threads <= 256, "model_threads: must be in [1, 256]");
  require(c.default_deadline_ms >= 1, "default_deadline_ms: must be at least 1");
  require(c.retry_pushback_ms >= 1, "retry_pushback_ms: must be at least 1");
  require(c.max_train_jobs >= c.job_workers,
          "max_train_jobs: must be at least job_workers (" + std::to_string(c.job_workers) + ")");
  require(c.max_history_subgoals >= 1, "max_history_subgoals: must be at least 1");
  require(c.max_text_bytes >= 16, "max_text_bytes: must be at least 16");
  require(c.max_image_side >= 1, "max_image_side: must be at least 1");
  require(c.log_level == "trace" || c.log_level == "debug" || c.log_level == "info" ||
              c.log_level == "warn" || c.log_level == "error" || c.log_level == "critical" ||
              c.log_level == "off",
          "log_level: \"" + c.log_level + "\" is not a spdlog level");
  TaskRegistry check(resolved_tasks(c));  // throws on inconsistent task sets
  (void)check;
}

}  // namespace vlmhrl::server
