// The names of the wire contract's codes and states, in one place for the server's logs and
// the clients' output.
#pragma once

#include <grpcpp/support/status.h>

#include <string>

#include "vlmhrl/v1/subgoal.pb.h"

namespace vlmhrl::wire {

// "OK", "UNAVAILABLE", "DEADLINE_EXCEEDED", ... as gRPC spells the codes ("CODE_<n>" beyond).
std::string status_code_name(grpc::StatusCode code);

// "QUEUED", "RUNNING", ... (the enum's names without "JOB_STATE_"; "UNSPECIFIED" beyond).
std::string job_state_name(v1::JobState state);

// SUCCEEDED, FAILED or CANCELLED: the job will not change again.
bool is_terminal(v1::JobState state);

}  // namespace vlmhrl::wire
