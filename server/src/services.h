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
#include "vlmhrl/wire/names.h"

namespace vlmhrl::server {

using wire::status_code_name;

// Live episodes: seen (proposal or report) within the idle timeout and not yet ended by their
// final report. touch() and end() return the count.
class EpisodeTracker {
 public:
  explicit EpisodeTracker(std::chrono::seconds idle) : idle_(idle) {}
  std::size_t touch(const std::string& key);
  std::size_t end(const std::string& key);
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
  SubgoalTextResolver subgoal_text;
  std::string version;
  std::string source_revision;
};

// Every method reads its request bytes itself (wire.h): the unary calls as streamed unary,
// WatchTrainJob as split streaming, ProposeSubgoal as a raw callback (it completes when the
// batcher answers) and RunSkill as a raw bidi stream (registered in the constructor).
using SubgoalServiceBase = v1::SubgoalService::WithRawCallbackMethod_ProposeSubgoal<
    v1::SubgoalService::WithStreamedUnaryMethod_ReportSubgoalResult<
        v1::SubgoalService::WithStreamedUnaryMethod_GetServerInfo<v1::SubgoalService::Service>>>;

class SubgoalServiceImpl final : public SubgoalServiceBase {
 public:
  explicit SubgoalServiceImpl(ServiceState& s);
  grpc::ServerUnaryReactor* ProposeSubgoal(grpc::CallbackServerContext* context,
                                           const grpc::ByteBuffer* request,
                                           grpc::ByteBuffer* response) override;
  grpc::Status StreamedReportSubgoalResult(
      grpc::ServerContext* context,
      grpc::ServerUnaryStreamer<v1::ReportSubgoalResultRequest, v1::ReportSubgoalResultResponse>*
          stream) override;
  grpc::Status StreamedGetServerInfo(
      grpc::ServerContext* context,
      grpc::ServerUnaryStreamer<v1::GetServerInfoRequest, v1::ServerInfo>* stream) override;

 private:
  grpc::Status report(const v1::ReportSubgoalResultRequest& req,
                      v1::ReportSubgoalResultResponse* resp);
  void server_info(v1::ServerInfo* info) const;
  // What GetServerInfo says of the model behind `policy` (null: none) read in `mode`.
  void model_info(const PolicyPtr& policy, HistoryMode mode, v1::ModelInfo* m) const;
  grpc::Status run_skill(grpc::ServerContext* context,
                         grpc::ServerReaderWriter<grpc::ByteBuffer, grpc::ByteBuffer>* stream);
  ServiceState& s_;
};

using TrainingServiceBase = v1::TrainingService::WithStreamedUnaryMethod_Train<
    v1::TrainingService::WithStreamedUnaryMethod_GetTrainJob<
        v1::TrainingService::WithStreamedUnaryMethod_ListTrainJobs<
            v1::TrainingService::WithSplitStreamingMethod_WatchTrainJob<
                v1::TrainingService::WithStreamedUnaryMethod_CancelTrainJob<
                    v1::TrainingService::Service>>>>>;

class TrainingServiceImpl final : public TrainingServiceBase {
 public:
  explicit TrainingServiceImpl(ServiceState& s) : s_(s) {}
  grpc::Status StreamedTrain(
      grpc::ServerContext* context,
      grpc::ServerUnaryStreamer<v1::TrainRequest, v1::TrainJob>* stream) override;
  grpc::Status StreamedGetTrainJob(
      grpc::ServerContext* context,
      grpc::ServerUnaryStreamer<v1::GetTrainJobRequest, v1::TrainJob>* stream) override;
  grpc::Status StreamedListTrainJobs(
      grpc::ServerContext* context,
      grpc::ServerUnaryStreamer<v1::ListTrainJobsRequest, v1::ListTrainJobsResponse>* stream)
      override;
  grpc::Status StreamedWatchTrainJob(
      grpc::ServerContext* context,
      grpc::ServerSplitStreamer<v1::WatchTrainJobRequest, v1::TrainProgress>* stream) override;
  grpc::Status StreamedCancelTrainJob(
      grpc::ServerContext* context,
      grpc::ServerUnaryStreamer<v1::CancelTrainJobRequest, v1::TrainJob>* stream) override;

 private:
  void check_admin(const grpc::ServerContext& context) const;
  ServiceState& s_;
};

}  // namespace vlmhrl::server
