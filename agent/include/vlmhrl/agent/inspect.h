// The high-level policy on a history in the wire contract's JSON form (history_json.h), for
// holding the model against a reference implementation (`vlmhrl-model flamingo`,
// model/tools/README.md). The subgoal set is the request's task (a level's name or a custom
// list), else every actor output (the whole vocabulary). Output, one JSON object:
//   "history_mode": "abstract" | "full",  "tokens": T,  "images": M,
//   "subgoals":  [the text of each actor output, when the actor covers a known vocabulary],
//   "logits":    [A] the actor's raw outputs at the last decision (outside the set: -1e9),
//   "log_probs": [A] their log-softmax,  "value": the critic's value of the history.
// Throws std::invalid_argument naming the field for a malformed input, CapacityExceeded for
// a history beyond the model's capacity.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>

#include "vlmhrl/agent/history.h"
#include "vlmhrl/model/bpe_tokenizer.h"
#include "vlmhrl/model/flamingo/policy.h"

namespace vlmhrl::agent {

nlohmann::json flamingo_forward_json(std::shared_ptr<const model::FlamingoPolicy> policy,
                                     std::shared_ptr<const model::BpeTokenizer> tokenizer,
                                     const nlohmann::json& input,
                                     HistoryMode default_mode = HistoryMode::kAbstract);

}  // namespace vlmhrl::agent
