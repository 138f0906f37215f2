// The vlmhrl gRPC server: SubgoalService, TrainingService, grpc.health.v1 and reflection,
// assembled from a ServerConfig and the components linked in (policy, training backends,
// skill library).
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>

#include "vlmhrl/server/config.h"
#include "vlmhrl/server/policy.h"
#include "vlmhrl/server/skill_runner.h"
#include "vlmhrl/server/training.h"

namespace vlmhrl::server {

class JobManager;
class Metrics;
class PolicyTable;
class Store;

// What the binary (or a test) links in. A null policy means config.policy decides.
struct ServerComponents {
  PolicyPtr policy;
  // When `policy` is null and config.policy is neither "uniform-random" nor "none": builds
  // the initial default policy, which must carry `version` (above every version the
  // database has seen, so versions are never reused across restarts).
  std::function<PolicyPtr(std::uint64_t version)> make_policy;
  // Builds the fresh policy of a declared task (TaskSpec::own_model), which must carry
  // `version`; required when the configuration declares a task. A trained policy of the task
  // that a finished job published replaces it at start.
  std::function<PolicyPtr(const TaskSpec& task, std::uint64_t version)> make_task_policy;
  // What make_policy builds, as a string that differs whenever the weights may (a checkpoint's
  // digest, a fresh model's preset and seed). A restart with the same identity serves the
  // same version as before; empty: a fresh version at every start.
  std::string initial_policy_identity;
  std::map<TrainTarget, std::shared_ptr<TrainingBackend>> backends;
  // Why a target without a backend cannot be trained here; Train answers FAILED_PRECONDITION
  // with it (instead of the generic "no training backend is linked").
  std::map<TrainTarget, std::string> unavailable;
  // RunSkill's library; finished SKILL jobs offer it their weights (SkillRunner::install).
  std::shared_ptr<SkillRunner> skills;
  // The text a chosen subgoal runs as in this episode (e.g. a DropNextTo subgoal naming the
  // carried object), for answers whose policy gave none (Proposal::text empty). The generic
  // server knows no environment: without it the reply carries the subgoal set's text.
  SubgoalTextResolver subgoal_text;
};

// The readiness service name of grpc.health.v1 ("" is liveness).
inline constexpr const char* kReadinessService = "vlmhrl.v1.SubgoalService";

class Server {
 public:
  // Opens the database and builds every component; throws std::invalid_argument or
  // std::runtime_error naming what is wrong.
  explicit Server(ServerConfig config, ServerComponents components = {});
  ~Server();  // shutdown() if still running
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // Binds and starts serving; throws std::runtime_error when the address cannot be bound.
  void start();
  // The bound port (after start()), also when the config asked for port 0.
  int port() const;
  int metrics_port() const;

  // Graceful stop: readiness and liveness NOT_SERVING, no new calls, in-flight calls
  // drained for up to shutdown_grace_ms, running jobs interrupted at a checkpoint (they
  // resume at the next start), the database closed last. Idempotent.
  void shutdown();

  const ServerConfig& config() const;
  PolicyTable& policies();
  JobManager& jobs();
  Store& store();
  Metrics& metrics();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vlmhrl::server
