// Histories in the wire contract's JSON form (the protobuf JSON mapping of vlmhrl.v1.History,
// or of a whole ProposeSubgoalRequest around one), read without the wire library, for the
// tools that hold the model against a reference (`vlmhrl-model flamingo`). Field names may be
// lowerCamelCase or as declared; bytes are base64; enums are names or numbers. Only symbolic
// observations are read: a camera image is refused.
#pragma once

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "vlmhrl/agent/high_level_agent.h"

namespace vlmhrl::agent {

struct JsonHistory {
  EpisodeRecord episode;
  std::optional<HistoryMode> mode;      // the request's history_mode, when set
  std::string task_name;                // the request's task.name, when set
  std::vector<std::string> custom_set;  // the request's task.custom subgoals, when set
};

// Throws std::invalid_argument naming the field for a malformed input.
JsonHistory history_from_json(const nlohmann::json& input);

// RFC 4648 base64 (padding optional); throws std::invalid_argument on other characters.
std::vector<uint8_t> decode_base64(const std::string& text);

}  // namespace vlmhrl::agent
