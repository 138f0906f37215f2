#include "vlmhrl/client/client.h"

#include <fstream>
#include <sstream>
#include <stdexcept>

#include <thread>

#include "grpc/health/v1/health.grpc.pb.h"

namespace vlmhrl::client {

const char* health_name(Health h) {
  switch (h) {
    case Health::kServing:
      return "SERVING";
    case Health::kNotServing:
      return "NOT_SERVING";
    case Health::kServiceUnknown:
      return "SERVICE_UNKNOWN";
    case Health::kUnknown:
      break;
  }
  return "UNKNOWN";
}

std::optional<v1::CapacityExceeded> capacity_exceeded(const grpc::Status& status) {
  if (status.error_code() != grpc::StatusCode::OUT_OF_RANGE) return std::nullopt;
  v1::ErrorStatus details;
  if (!details.ParseFromString(status.error_details())) return std::nullopt;
  for (const google::protobuf::Any& any : details.details()) {
    v1::CapacityExceeded c;
    if (any.UnpackTo(&c)) return c;
  }
  return std::nullopt;
}

struct Client::Stubs {
  std::unique_ptr<v1::SubgoalService::Stub> subgoal;
  std::unique_ptr<v1::TrainingService::Stub> training;
  std::unique_ptr<grpc::health::v1::Health::Stub> health;
};

namespace {
std::string read_pem(const std::string& flag, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::invalid_argument(flag + ": cannot read " + path);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

std::shared_ptr<grpc::Channel> make_channel(const ClientOptions& o) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(o.max_receive_message_bytes);
  args.SetMaxSendMessageSize(o.max_send_message_bytes);
  return grpc::CreateCustomChannel(o.target, channel_credentials(o), args);
}
}  // namespace

std::shared_ptr<grpc::ChannelCredentials> channel_credentials(const ClientOptions& o) {
  if (!o.tls) {
    if (!o.ca_file.empty() || !o.cert_file.empty() || !o.key_file.empty()) {
      throw std::invalid_argument("--ca, --cert and --key need --tls");
    }
    return grpc::InsecureChannelCredentials();
  }
  if (o.cert_file.empty() != o.key_file.empty()) {
    throw std::invalid_argument("--cert and --key go together (a client certificate and its key)");
  }
  grpc::SslCredentialsOptions ssl;
  if (!o.ca_file.empty()) ssl.pem_root_certs = read_pem("--ca", o.ca_file);
  if (!o.cert_file.empty()) {
    ssl.pem_cert_chain = read_pem("--cert", o.cert_file);
    ssl.pem_private_key = read_pem("--key", o.key_file);
  }
  return grpc::SslCredentials(ssl);
}

Client::Client(ClientOptions options) : Client(options, make_channel(options)) {}

Client::Client(ClientOptions options, std::shared_ptr<grpc::Channel> channel)
    : options_(std::move(options)),
      channel_(std::move(channel)),
      stubs_(std::make_unique<Stubs>()) {
  stubs_->subgoal = v1::SubgoalService::NewStub(channel_);
  stubs_->training = v1::TrainingService::NewStub(channel_);
  stubs_->health = grpc::health::v1::Health::NewStub(channel_);
}

Client::~Client() = default;

void Client::prepare(grpc::ClientContext& ctx, bool admin) const {
  ctx.set_deadline(std::chrono::system_clock::now() + options_.timeout);
  if (admin && !options_.admin_token.empty()) {
    ctx.AddMetadata("authorization", "Bearer " + options_.admin_token);
  }
}

namespace {
// The server's grpc-retry-pushback-ms, or -1.
int retry_pushback(const grpc::ClientContext& ctx) {
  const auto& trailers = ctx.GetServerTrailingMetadata();
  const auto it = trailers.find("grpc-retry-pushback-ms");
  if (it == trailers.end()) return -1;
  try {
    return std::stoi(std::string(it->second.data(), it->second.size()));
  } catch (const std::exception&) {
    return -1;
  }
}
}  // namespace

grpc::Status Client::propose(const v1::ProposeSubgoalRequest& request,
                             v1::ProposeSubgoalResponse* response, int* retry_after_ms) {
  grpc::ClientContext ctx;
  prepare(ctx, false);
  const grpc::Status st = stubs_->subgoal->ProposeSubgoal(&ctx, request, response);
  if (retry_after_ms) *retry_after_ms = retry_pushback(ctx);
  return st;
}

grpc::Status Client::report(const v1::ReportSubgoalResultRequest& request,
                            v1::ReportSubgoalResultResponse* response, int* retry_after_ms) {
  grpc::ClientContext ctx;
  prepare(ctx, false);
  const grpc::Status st = stubs_->subgoal->ReportSubgoalResult(&ctx, request, response);
  if (retry_after_ms) *retry_after_ms = retry_pushback(ctx);
  return st;
}

grpc::Status Client::info(v1::ServerInfo* info) {
  grpc::ClientContext ctx;
  prepare(ctx, false);
  return stubs_->subgoal->GetServerInfo(&ctx, v1::GetServerInfoRequest(), info);
}

grpc::Status Client::train(const v1::TrainRequest& request, v1::TrainJob* job) {
  grpc::ClientContext ctx;
  prepare(ctx, true);
  return stubs_->training->Train(&ctx, request, job);
}

grpc::Status Client::get_job(const std::string& id, v1::TrainJob* job) {
  grpc::ClientContext ctx;
  prepare(ctx, false);
  v1::GetTrainJobRequest req;
  req.set_job_id(id);
  return stubs_->training->GetTrainJob(&ctx, req, job);
}

grpc::Status Client::list_jobs(const v1::ListTrainJobsRequest& request,
                               v1::ListTrainJobsResponse* response) {
  grpc::ClientContext ctx;
  prepare(ctx, false);
  return stubs_->training->ListTrainJobs(&ctx, request, response);
}

grpc::Status Client::cancel(const std::string& id, v1::TrainJob* job) {
  grpc::ClientContext ctx;
  prepare(ctx, true);
  v1::CancelTrainJobRequest req;
  req.set_job_id(id);
  return stubs_->training->CancelTrainJob(&ctx, req, job);
}

grpc::Status Client::watch(const std::string& id,
                           const std::function<void(const v1::TrainProgress&)>& on_progress,
                           const std::atomic<bool>* detach, bool* detached) {
  grpc::ClientContext ctx;
  v1::WatchTrainJobRequest req;
  req.set_job_id(id);
  std::atomic<bool> done{false};
  std::atomic<bool> cancelled{false};
  std::thread watchdog;
  if (detach != nullptr) {
    watchdog = std::thread([&] {
      while (!done.load()) {
        if (detach->load()) {
          cancelled = true;
          ctx.TryCancel();
          return;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    });
  }
  auto reader = stubs_->training->WatchTrainJob(&ctx, req);
  v1::TrainProgress p;
  while (reader->Read(&p)) on_progress(p);
  grpc::Status status = reader->Finish();
  done = true;
  if (watchdog.joinable()) watchdog.join();
  if (detached != nullptr) *detached = cancelled.load();
  return status;
}

grpc::Status Client::health(const std::string& service, Health* health) {
  grpc::ClientContext ctx;
  prepare(ctx, false);
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  grpc::health::v1::HealthCheckResponse resp;
  grpc::Status status = stubs_->health->Check(&ctx, req, &resp);
  *health = status.ok() ? static_cast<Health>(resp.status()) : Health::kUnknown;
  return status;
}

}  // namespace vlmhrl::client
