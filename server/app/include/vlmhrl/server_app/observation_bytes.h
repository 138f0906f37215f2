// What a Flamingo policy reads of a request's observations: a symbolic policy the 147-byte
// grids, an RGB policy decoded images of exactly its side (the wire contract: the server does
// not resize). Shared by the proposals (flamingo_policy.cc) and the REPORTED training jobs
// (hrl_backend.cc), so both accept and refuse the same observations.
#pragma once

#include <cstdint>
#include <string>

#include "vlmhrl/agent/model_api.h"
#include "vlmhrl/server/policy.h"
#include "vlmhrl/server/types.h"

namespace vlmhrl::server_app {

// GetServerInfo's ObservationSpec of a policy with this config.
server::ObservationSpec observation_spec(const agent::FlamingoConfig& config);

// The policy's bytes of `o` (config.image_bytes() of them, viewed, not copied); throws
// std::invalid_argument naming `where` and what the policy reads when it cannot read `o`.
const std::uint8_t* observation_bytes(const server::Observation& o,
                                      const agent::FlamingoConfig& config,
                                      const std::string& where);

}  // namespace vlmhrl::server_app
