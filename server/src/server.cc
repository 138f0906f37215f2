#include "vlmhrl/server/server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include <fstream>
#include <sstream>
#include <stdexcept>

#include "services.h"
#include "vlmhrl/server/uniform_random_policy.h"

#ifndef VLMHRL_VERSION
#define VLMHRL_VERSION "0.0.0"
#endif
#ifndef VLMHRL_SOURCE_REVISION
#define VLMHRL_SOURCE_REVISION "unknown"
#endif

namespace vlmhrl::server {
namespace {

// The version of a policy the server builds at start. Versions are never reused, so a new
// policy gets one above every version the database has seen; the same policy as at the last
// start (same identity) keeps the version it had, so a restart alone never makes reports look
// stale. An empty identity: a fresh version.
std::uint64_t version_of_identity(Store& store, const std::string& identity) {
  const std::uint64_t fresh = store.get_counter("max_policy_version") + 1;
  if (identity.empty()) return fresh;
  const std::string key = "initial_policy_version:" + identity;
  const std::uint64_t known = store.get_counter(key);
  if (known != 0) return known;
  store.set_counter(key, fresh);
  return fresh;
}

std::uint64_t initial_policy_version(Store& store, const ServerConfig& config,
                                     const ServerComponents& components) {
  std::string identity = components.initial_policy_identity;
  if (!components.policy && config.policy == "uniform-random") identity = "uniform-random";
  return version_of_identity(store, components.policy ? "" : identity);
}

// What a declared task's fresh policy is built from: a change gives it a new version.
std::string declared_identity(const TaskSpec& t) {
  const TaskModelSpec& m = *t.own_model;
  std::string id = "task " + t.name + " preset=" + m.preset + " seed=" + std::to_string(m.seed) +
                   (m.rgb ? " rgb=" + std::to_string(m.image_size) : " symbolic") + " subgoals=";
  for (const SubgoalSpec& s : t.subgoals) id += s.text + '\x1f';
  return id;
}

std::string read_pem(const char* field, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::invalid_argument(std::string("config.") + field + ": cannot read " + path);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

// TLS when configured (mutual TLS with a client CA), else plaintext.
std::shared_ptr<grpc::ServerCredentials> server_credentials(const ServerConfig& c) {
  if (c.tls_cert_file.empty()) {
    if (!c.admin_token.empty() && !is_loopback_address(c.listen)) {
      spdlog::warn(
          "listen {}: the admin token travels in plaintext; serve TLS with "
          "--tls-cert and --tls-key",
          c.listen);
    }
    return grpc::InsecureServerCredentials();
  }
  grpc::SslServerCredentialsOptions ssl(
      c.tls_client_ca_file.empty() ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                                   : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  ssl.pem_key_cert_pairs.push_back(
      {read_pem("tls_key_file", c.tls_key_file), read_pem("tls_cert_file", c.tls_cert_file)});
  if (!c.tls_client_ca_file.empty()) {
    ssl.pem_root_certs = read_pem("tls_client_ca_file", c.tls_client_ca_file);
  }
  return grpc::SslServerCredentials(ssl);
}

}  // namespace

struct Server::Impl {
  ServerConfig config;
  ServerComponents components;
  TaskRegistry registry;
  Metrics metrics;
  Store store;
  PolicyTable policies;
  JobManager jobs;
  EpisodeTracker episodes;
  ProposalBatcher batcher;
  ServiceState state;
  SubgoalServiceImpl subgoal_service;
  TrainingServiceImpl training_service;
  std::unique_ptr<grpc::Server> server;
  int port = 0;
  bool started = false;
  bool stopped = false;

  Impl(ServerConfig c, ServerComponents comp)
      : config((validate_config(c), std::move(c))),
        components(std::move(comp)),
        registry(resolved_tasks(config)),
        metrics(config.metrics_listen),
        store(config.db_path),
        policies(registry),
        jobs({config.job_workers, config.max_train_jobs, config.checkpoint_dir,
              config.default_history_mode, ValidationLimits::from(config)},
             store, policies, registry, &metrics),
        episodes(std::chrono::seconds(config.episode_idle_timeout_s)),
        batcher(
            {config.max_queue_depth, config.max_batch_size,
             std::chrono::microseconds(config.max_batch_delay_us), config.batch_workers},
            [this](const std::string& task) { return policies.get(task); },
            [this](std::size_t d) { metrics.set_queue_depth(d); },
            [this](std::size_t n) { metrics.set_batch_size(n); }),
        state{config,
              registry,
              ValidationLimits::from(config),
              policies,
              store,
              jobs,
              batcher,
              metrics,
              episodes,
              components.skills,
              components.subgoal_text,
              VLMHRL_VERSION,
              VLMHRL_SOURCE_REVISION},
        subgoal_service(state),
        training_service(state) {}
};

Server::Server(ServerConfig config, ServerComponents components)
    : impl_(std::make_unique<Impl>(std::move(config), std::move(components))) {
  Impl& m = *impl_;
  spdlog::set_level(spdlog::level::from_str(m.config.log_level));
  m.policies.on_publish([this](const std::string& task, std::uint64_t version) {
    impl_->metrics.set_policy_version(task, version);
    if (impl_->server && !impl_->stopped) {
      impl_->server->GetHealthCheckService()->SetServingStatus(kReadinessService, true);
    }
  });
  const std::uint64_t version = initial_policy_version(m.store, m.config, m.components);
  PolicyPtr initial = m.components.policy;
  if (!initial && m.config.policy == "uniform-random") {
    initial = std::make_shared<UniformRandomPolicy>(version);
  }
  if (!initial && m.config.policy != "uniform-random" && m.config.policy != "none" &&
      m.components.make_policy) {
    initial = m.components.make_policy(version);
  }
  if (!initial && m.config.policy == "flamingo") {
    throw std::invalid_argument(
        "config.policy: \"flamingo\" needs the Flamingo adapter (server/app/), which this "
        "program does not link (ServerComponents::make_policy)");
  }
  const auto serve = [&m](const std::string& task, const PolicyPtr& policy) {
    m.policies.publish(task, policy);
    m.store.set_counter("max_policy_version",
                        std::max(m.store.get_counter("max_policy_version"), policy->version()));
  };
  if (initial) serve("", initial);
  for (const auto& task : m.registry.tasks()) {
    if (!task->declared()) continue;
    if (!m.components.make_task_policy) {
      throw std::invalid_argument("tasks." + task->name +
                                  ": a declared task is served by a model of its own, which this "
                                  "program does not link (ServerComponents::make_task_policy)");
    }
    serve(task->name, m.components.make_task_policy(
                          *task, version_of_identity(m.store, declared_identity(*task))));
  }
  for (const auto& [target, backend] : m.components.backends) {
    m.jobs.register_backend(target, backend);
  }
  for (const auto& [target, reason] : m.components.unavailable) {
    m.jobs.set_unavailable_reason(target, reason);
  }
  if (m.components.skills) {
    m.jobs.set_skill_installer(
        [skills = m.components.skills](const std::string& skill, const std::string& checkpoint) {
          return skills->install(skill, checkpoint);
        });
  }
  m.metrics.set_reports_total(m.store.count_reports());
}

Server::~Server() {
  shutdown();
}

void Server::start() {
  Impl& m = *impl_;
  if (m.started) return;
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  // No SO_REUSEPORT: a second server on the same port must fail, not share the traffic.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.AddListeningPort(m.config.listen, server_credentials(m.config), &m.port);
  builder.SetMaxReceiveMessageSize(static_cast<int>(m.config.max_receive_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(m.config.max_send_message_bytes));
  builder.RegisterService(&m.subgoal_service);
  builder.RegisterService(&m.training_service);
  m.server = builder.BuildAndStart();
  if (!m.server || m.port == 0) {
    m.server.reset();
    throw std::runtime_error("listen " + m.config.listen +
                             ": cannot bind (address in use, or not an address of this host)");
  }
  grpc::HealthCheckServiceInterface* health = m.server->GetHealthCheckService();
  health->SetServingStatus("", true);
  health->SetServingStatus(kReadinessService, m.policies.ready());
  health->SetServingStatus("vlmhrl.v1.TrainingService", true);
  m.jobs.start();
  m.started = true;
  spdlog::info("listening on {} (port {}, {}); policy: {}; metrics: {}", m.config.listen, m.port,
               m.config.tls_cert_file.empty()        ? "plaintext"
               : m.config.tls_client_ca_file.empty() ? "TLS"
                                                     : "mutual TLS",
               m.policies.ready() ? m.policies.get("")->describe() : "none",
               m.config.metrics_listen.empty() ? "off" : m.config.metrics_listen);
}

int Server::port() const {
  return impl_->port;
}
int Server::metrics_port() const {
  return impl_->metrics.port();
}

void Server::shutdown() {
  Impl& m = *impl_;
  if (m.stopped) return;
  m.stopped = true;
  if (m.server) {
    spdlog::info("shutting down: draining for up to {} ms", m.config.shutdown_grace_ms);
    m.server->GetHealthCheckService()->SetServingStatus(false);
    m.jobs.request_stop();  // ends watch streams, asks running jobs to checkpoint
    m.server->Shutdown(std::chrono::system_clock::now() +
                       std::chrono::milliseconds(m.config.shutdown_grace_ms));
  }
  m.batcher.stop();
  m.jobs.shutdown();
  if (m.server) m.server->Wait();
  spdlog::info("stopped");
}

const ServerConfig& Server::config() const {
  return impl_->config;
}
PolicyTable& Server::policies() {
  return impl_->policies;
}
JobManager& Server::jobs() {
  return impl_->jobs;
}
Store& Server::store() {
  return impl_->store;
}
Metrics& Server::metrics() {
  return impl_->metrics;
}

}  // namespace vlmhrl::server
