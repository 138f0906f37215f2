// The gRPC service implementations (private to the server library).
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "vlmhrl/server/batcher.h"
#include "vlmhrl/server/config.h"
#include "vlmhrl/server/convert.h"
#include "vlmhrl/server/job_manager.h"
#include "vlmhrl/server/metrics.h"
#include "vlmhrl/server/policy_table.h"
#include "vlmhrl/server/skill_runner.h"
#include "vlmhrl/server/store.h"
#include "vlmhrl/server/task_registry.h"
#include "vlmhrl/v1/subgoal.grpc.pb.h"

namespace vlmhrl::server {

const char* status_code_name(grpc::StatusCode code);

// Episodes seen (proposal or report) within the idle timeout; the future per-episode
// cache hangs off this.
class EpisodeTracker {
 public:
  explicit EpisodeTracker(std::chrono::seconds idle) : idle_(idle) {}
  std::size_t touch(const std::string& key);
  std::size_t size() const;

 private:
  using Clock = std::chrono::steady_clock;
  std::chrono::seconds idle_;
  mutable std::mutex mu_;
  std::map<std::string, Clock::time_point> last_seen_;
  Clock::time_point last_prune_{};
};

// Everything the handlers share.
struct ServiceState {
  const ServerConfig& config;
  const TaskRegistry& registry;
  ValidationLimits limits;
  PolicyTable& policies;
  Store& store;
  JobManager& jobs;
  ProposalBatcher& batcher;
  Metrics& metrics;
  EpisodeTracker& episodes;
  std::shared_ptr<const SkillRunner> skills;
  std::string version;
  std::string source_revision;
};

using SubgoalServiceBase =
    v1::SubgoalService::WithCallbackMethod_ProposeSubgoal<v1::SubgoalService::Service>;

class SubgoalServiceImpl final : public SubgoalServiceBase {
 public:
  explicit SubgoalServiceImpl(ServiceState& s) : s_(s) {}
  grpc::ServerUnaryReactor* ProposeSubgoal(grpc::CallbackServerContext* context,
                                           const v1::ProposeSubgoalRequest* request,
                                           v1::ProposeSubgoalResponse* response) override;
  grpc::Status ReportSubgoalResult(grpc::ServerContext* context,
                                   const v1::ReportSubgoalResultRequest* request,
                                   v1::ReportSubgoalResultResponse* response) override;
  grpc::Status RunSkill(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::RunSkillResponse, v1::RunSkillRequest>* stream) override;
  grpc::Status GetServerInfo(grpc::ServerContext* context, const v1::GetServerInfoRequest* request,
                             v1::ServerInfo* response) override;

 private:
  ServiceState& s_;
};

class TrainingServiceImpl final : public v1::TrainingService::Service {
 public:
  explicit TrainingServiceImpl(ServiceState& s) : s_(s) {}
  grpc::Status Train(grpc::ServerContext* context, const v1::TrainRequest* request,
                     v1::TrainJob* response) override;
  grpc::Status GetTrainJob(grpc::ServerContext* context, const v1::GetTrainJobRequest* request,
                           v1::TrainJob* response) override;
  grpc::Status ListTrainJobs(grpc::ServerContext* context, const v1::ListTrainJobsRequest* request,
                             v1::ListTrainJobsResponse* response) override;
  grpc::Status WatchTrainJob(grpc::ServerContext* context, const v1::WatchTrainJobRequest* request,
                             grpc::ServerWriter<v1::TrainProgress>* writer) override;
  grpc::Status CancelTrainJob(grpc::ServerContext* context,
                              const v1::CancelTrainJobRequest* request,
                              v1::TrainJob* response) override;

 private:
  void check_admin(const grpc::ServerContext& context) const;
  ServiceState& s_;
};

}  // namespace vlmhrl::server
