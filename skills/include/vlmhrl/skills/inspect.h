// One step of the skill network on inputs given as JSON, so that anyone can hold the network
// against a reference implementation (`vlmhrl-skills forward`, skills/README.md). Input:
//   "observations":    [[147 ints 0-255] x B]   the symbolic views, (x*7 + y)*3 + channel
//   "instruction_ids": [[word ids] x B]         or "instructions": ["text" x B], encoded with
//                                               the checkpoint's vocabulary (unknown words: 0)
//   "memory":          [[256 floats] x B]       optional, [h | c]; zeros when absent
//   "mask":            [B floats]               optional, ones when absent
//   "batch_statistics": bool                    optional; BatchNorm on the batch's statistics
//                                               (training mode) instead of the running ones
// Output: "logits" [[7] x B] (the actor's raw output), "log_probs" [[7] x B] (log-softmax),
// "value" [B], "memory" [[256] x B] (the new [h | c]). Throws std::invalid_argument naming
// the field for a malformed input.
#pragma once

#include <nlohmann/json.hpp>

#include "vlmhrl/skills/acmodel.h"
#include "vlmhrl/skills/vocab.h"

namespace vlmhrl::skills {

nlohmann::json forward_json(ACModel& net, const Vocab& vocab, const nlohmann::json& input);

}  // namespace vlmhrl::skills
