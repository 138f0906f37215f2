// A small synchronous client of a vlmhrl server: SubgoalService, TrainingService and
// grpc.health.v1, with explicit deadlines, message size limits and the admin token.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "vlmhrl/v1/subgoal.grpc.pb.h"
#include "vlmhrl/wire/names.h"

namespace vlmhrl::client {

struct ClientOptions {
  std::string target = "127.0.0.1:50051";
  std::string admin_token;                    // sent as "authorization: Bearer <token>"
  std::chrono::milliseconds timeout{10'000};  // deadline of each unary call
  int max_receive_message_bytes = 64 << 20;
  int max_send_message_bytes = 64 << 20;
  // TLS: verify the server against `ca_file` (PEM; empty: the system's roots) and, for a server
  // that requires client certificates, present `cert_file` and `key_file`.
  bool tls = false;
  std::string ca_file, cert_file, key_file;
};

// The channel credentials of `options` (insecure unless options.tls); throws
// std::invalid_argument naming a file that cannot be read.
std::shared_ptr<grpc::ChannelCredentials> channel_credentials(const ClientOptions& options);

// grpc.health.v1 serving states.
enum class Health { kUnknown = 0, kServing = 1, kNotServing = 2, kServiceUnknown = 3 };
const char* health_name(Health h);

using wire::status_code_name;

// The CapacityExceeded detail of an OUT_OF_RANGE ProposeSubgoal answer (what ran out, what the
// history holds, what the model reads); nullopt for any other status.
std::optional<v1::CapacityExceeded> capacity_exceeded(const grpc::Status& status);

class Client {
 public:
  explicit Client(ClientOptions options);
  Client(ClientOptions options, std::shared_ptr<grpc::Channel> channel);
  ~Client();

  // `retry_after_ms`, when given, receives the server's retry hint of a RESOURCE_EXHAUSTED
  // answer (trailing metadata grpc-retry-pushback-ms), or -1 when it sent none.
  grpc::Status propose(const v1::ProposeSubgoalRequest& request,
                       v1::ProposeSubgoalResponse* response, int* retry_after_ms = nullptr);
  grpc::Status report(const v1::ReportSubgoalResultRequest& request,
                      v1::ReportSubgoalResultResponse* response, int* retry_after_ms = nullptr);
  grpc::Status info(v1::ServerInfo* info);
  grpc::Status train(const v1::TrainRequest& request, v1::TrainJob* job);
  grpc::Status get_job(const std::string& id, v1::TrainJob* job);
  grpc::Status list_jobs(const v1::ListTrainJobsRequest& request,
                         v1::ListTrainJobsResponse* response);
  grpc::Status cancel(const std::string& id, v1::TrainJob* job);
  // Streams a job's progress to `on_progress` until the server ends the stream (after a
  // terminal state) or `detach` becomes true (then the call is cancelled client-side and
  // *detached is set). No deadline: a job may run for hours.
  grpc::Status watch(const std::string& id,
                     const std::function<void(const v1::TrainProgress&)>& on_progress,
                     const std::atomic<bool>* detach, bool* detached);
  // grpc.health.v1 Check of `service` ("" = liveness).
  grpc::Status health(const std::string& service, Health* health);

  const ClientOptions& options() const { return options_; }

 private:
  void prepare(grpc::ClientContext& ctx, bool admin) const;
  struct Stubs;
  ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<Stubs> stubs_;
};

}  // namespace vlmhrl::client
