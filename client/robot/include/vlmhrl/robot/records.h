// The wire form of what a simulated robot sees and does: its observations (the symbolic views,
// or those views rendered as camera images) and the record of each subgoal it ran
// (agent::run_subgoal), as ProposeSubgoal and ReportSubgoalResult carry them.
#pragma once

#include <cstdint>
#include <string>

#include "vlmhrl/agent/env_api.h"
#include "vlmhrl/agent/skill_executor.h"
#include "vlmhrl/v1/subgoal.pb.h"

namespace vlmhrl::robot {

// A 147-byte symbolic view and the agent's heading.
v1::Observation symbolic_observation(const uint8_t* bytes, int direction);

// How a simulated robot sends what it sees: the symbolic view, or the view rendered as a
// side x side RGB image (agent::render_view) encoded as PNG or as raw RGB bytes, as a robot
// with a camera sends its frames.
struct ObservationFormat {
  enum class Kind { kSymbolic, kPng, kRawRgb };
  Kind kind = Kind::kSymbolic;
  int side = 56;
  // "symbolic", "png" or "raw"; throws std::invalid_argument naming them otherwise.
  static ObservationFormat parse(const std::string& name, int side);
};

// A 147-byte symbolic view in `format`, with the agent's heading.
v1::Observation observation(const uint8_t* bytes, int direction, const ObservationFormat& format);

v1::SubgoalStatus subgoal_status(agent::SubgoalOutcome outcome);

// The record of subgoal `seq` (`subgoal`, run from env step `start_step` to `end_step`): its
// text as run, the skill, every post-action observation (with the heading `direction`), the
// status and the last reward. The proposal's fields (version, log-probability, value) are
// the caller's.
v1::SubgoalRecord subgoal_record(std::uint32_t seq, const agent::Subgoal& subgoal,
                                 const agent::SubgoalRun& run, int start_step, int end_step,
                                 int direction, const ObservationFormat& format = {});

}  // namespace vlmhrl::robot
