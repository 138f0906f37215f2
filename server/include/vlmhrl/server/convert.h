// Translation between the wire contract (vlmhrl.v1 protobuf) and the policy seam's plain
// structs, with every request check in one place. Each check that fails throws RpcError
// whose code is the status the RPC answers and whose message names the offending field.
#pragma once

#include <grpcpp/support/status.h>

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

#include "vlmhrl/server/config.h"
#include "vlmhrl/server/policy.h"
#include "vlmhrl/server/task_registry.h"
#include "vlmhrl/server/training.h"
#include "vlmhrl/v1/subgoal.pb.h"

namespace vlmhrl::server {

class RpcError : public std::runtime_error {
 public:
  RpcError(grpc::StatusCode code, const std::string& message)
      : std::runtime_error(message), code_(code) {}
  grpc::StatusCode code() const { return code_; }
  grpc::Status status() const { return {code_, what()}; }

 private:
  grpc::StatusCode code_;
};

[[noreturn]] void throw_invalid(const std::string& message);
[[noreturn]] void throw_not_found(const std::string& message);
[[noreturn]] void throw_precondition(const std::string& message);

// Request size limits applied by validation (from ServerConfig).
struct ValidationLimits {
  std::uint32_t max_history_subgoals = 512;
  std::uint32_t max_observations = 8192;
  std::uint32_t max_text_bytes = 1024;
  std::uint64_t max_image_bytes = 8ULL << 20;
  std::uint32_t max_image_side = 4096;
  std::uint32_t max_custom_subgoals = 256;
  static ValidationLimits from(const ServerConfig& config);
};

// 1 to 128 printable ASCII characters.
void validate_id(const std::string& field, const std::string& value);

// The subgoal set a Task names: NOT_FOUND for an unknown name, INVALID_ARGUMENT for an
// unset task or a custom list that is empty, too long, repeats a text or leaves the
// vocabulary.
std::shared_ptr<const TaskSpec> resolve_task(const std::string& field, const v1::Task& task,
                                             const TaskRegistry& registry,
                                             const ValidationLimits& limits);

// Checks an observation (symbolic: exactly 147 bytes, channels in range; image: known
// encoding, size limits, decodable) and decodes it.
Observation observation_from_proto(const std::string& field, const v1::Observation& obs,
                                   const ValidationLimits& limits);

// Checks a subgoal record against its task and its position in the episode.
SubgoalRecord record_from_proto(const std::string& field, const v1::SubgoalRecord& record,
                                const TaskSpec& task, std::uint32_t expected_seq,
                                const ValidationLimits& limits);

HistoryMode history_mode_from_proto(const std::string& field, int mode, HistoryMode fallback);
v1::HistoryMode history_mode_to_proto(HistoryMode mode);
// The history mode of a request on `task`: a declared task's own (a request naming the other
// is INVALID_ARGUMENT), else the request's or `fallback`.
HistoryMode task_history_mode(const std::string& field, int mode, const TaskSpec& task,
                              HistoryMode fallback);
// INVALID_ARGUMENT naming the task's goals when `goal` is not one of them (none declared: any).
void check_goal(const std::string& field, const std::string& goal, const TaskSpec& task);

// A ProposeSubgoalRequest checked and translated; seed 0 is replaced by derive_seed.
ProposalQuery proposal_query_from_proto(const v1::ProposeSubgoalRequest& request,
                                        const TaskRegistry& registry,
                                        const ValidationLimits& limits, HistoryMode default_mode);

// The seed a request with seed 0 uses: a hash of (run_id, episode_id, subgoal_seq).
std::uint64_t derive_seed(const std::string& run_id, const std::string& episode_id,
                          std::uint32_t subgoal_seq);

// Fills a response (the subgoal's text and skill: the policy's, else the subgoal set's); checks the
// policy's answer against the query first (INTERNAL when a policy breaks its contract: bad id,
// wrong probs size, non-finite numbers).
void proposal_to_proto(const ProposalQuery& query, const Proposal& proposal,
                       std::uint32_t subgoal_seq, v1::ProposeSubgoalResponse* response);

// The checked parts of a ReportSubgoalResultRequest. For subgoal_seq 0 the task comes from
// request.start; otherwise `episode_task` is the task the episode started with (the
// caller looks it up and answers NOT_FOUND for an unknown episode first).
struct ValidatedReport {
  std::shared_ptr<const TaskSpec> task;
  SubgoalRecord record;
  HistoryMode history_mode = HistoryMode::kFull;
};
ValidatedReport validate_report(const v1::ReportSubgoalResultRequest& request,
                                std::shared_ptr<const TaskSpec> episode_task,
                                const TaskRegistry& registry, const ValidationLimits& limits,
                                HistoryMode default_mode);

// Checks a TrainRequest, fills its defaults in place and returns the backend's config.
TrainConfig train_config_from_proto(v1::TrainRequest& request, const TaskRegistry& registry,
                                    HistoryMode default_mode);

const char* target_name(TrainTarget target);

}  // namespace vlmhrl::server
