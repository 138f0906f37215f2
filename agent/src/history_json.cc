#include "vlmhrl/agent/history_json.h"

#include <stdexcept>

#include "vlmhrl/agent/skill_executor.h"

namespace vlmhrl::agent {

namespace {

using nlohmann::json;

[[noreturn]] void bad(const std::string& field, const std::string& why) {
  throw std::invalid_argument("history JSON: " + field + ": " + why);
}

// The field under its lowerCamelCase name or its declared snake_case one; null when absent.
const json* field(const json& object, const char* camel, const char* snake) {
  if (!object.is_object()) return nullptr;
  if (auto it = object.find(camel); it != object.end()) return &*it;
  if (auto it = object.find(snake); it != object.end()) return &*it;
  return nullptr;
}

// An enum value given by name ("SUBGOAL_STATUS_SUCCESS") or number.
int enum_value(const json& v, const std::string& where, const std::vector<std::string>& names) {
  if (v.is_number_integer()) return v.get<int>();
  if (v.is_string()) {
    for (std::size_t i = 0; i < names.size(); ++i)
      if (v.get<std::string>() == names[i]) return static_cast<int>(i);
  }
  bad(where, "unknown value " + v.dump());
}

std::vector<uint8_t> observation(const json& o, const std::string& where) {
  if (field(o, "image", "image")) bad(where, "a camera image; the model reads symbolic views");
  const json* symbolic = field(o, "symbolic", "symbolic");
  const json* grid = symbolic ? field(*symbolic, "grid", "grid") : nullptr;
  if (!grid || !grid->is_string()) bad(where, "expected symbolic.grid (base64)");
  std::vector<uint8_t> bytes = decode_base64(grid->get<std::string>());
  if (bytes.size() != kObservationBytes)
    bad(where, "symbolic.grid has " + std::to_string(bytes.size()) + " bytes, expected 147");
  return bytes;
}

}  // namespace

std::vector<uint8_t> decode_base64(const std::string& text) {
  auto sextet = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+' || c == '-') return 62;  // standard and URL-safe alphabets
    if (c == '/' || c == '_') return 63;
    return -1;
  };
  std::vector<uint8_t> out;
  unsigned bits = 0;
  int have = 0;
  for (char c : text) {
    if (c == '=') break;
    const int v = sextet(c);
    if (v < 0)
      throw std::invalid_argument("base64: unexpected character '" + std::string(1, c) + "'");
    bits = (bits << 6) | static_cast<unsigned>(v);
    have += 6;
    if (have >= 8) {
      have -= 8;
      out.push_back(static_cast<uint8_t>((bits >> have) & 0xFF));
    }
  }
  return out;
}

JsonHistory history_from_json(const json& input) {
  if (!input.is_object()) bad("input", "expected a JSON object");
  JsonHistory out;
  const json* history = field(input, "history", "history");
  const json& h = history ? *history : input;  // a ProposeSubgoalRequest or a bare History
  if (const json* mode = field(input, "historyMode", "history_mode")) {
    const int m =
        enum_value(*mode, "history_mode",
                   {"HISTORY_MODE_UNSPECIFIED", "HISTORY_MODE_FULL", "HISTORY_MODE_ABSTRACT"});
    if (m == 1) out.mode = HistoryMode::kFull;
    if (m == 2) out.mode = HistoryMode::kAbstract;
  }
  if (const json* task = field(input, "task", "task")) {
    if (const json* name = field(*task, "name", "name")) out.task_name = name->get<std::string>();
    if (const json* custom = field(*task, "custom", "custom")) {
      const json* list = field(*custom, "subgoals", "subgoals");
      if (!list || !list->is_array()) bad("task.custom.subgoals", "expected a list of texts");
      for (const json& t : *list) out.custom_set.push_back(t.get<std::string>());
    }
  }
  const json* goal = field(h, "goal", "goal");
  if (!goal || !goal->is_string()) bad("history.goal", "missing");
  out.episode.goal = goal->get<std::string>();
  const json* initial = field(h, "initialObservation", "initial_observation");
  if (!initial) bad("history.initial_observation", "missing");
  out.episode.initial_observation = observation(*initial, "history.initial_observation");
  if (const json* subgoals = field(h, "subgoals", "subgoals")) {
    if (!subgoals->is_array()) bad("history.subgoals", "expected a list");
    for (std::size_t i = 0; i < subgoals->size(); ++i) {
      const json& r = (*subgoals)[i];
      const std::string where = "history.subgoals[" + std::to_string(i) + "]";
      FinishedSubgoal s;
      const json* text = field(r, "subgoalText", "subgoal_text");
      if (!text || !text->is_string()) bad(where + ".subgoal_text", "missing");
      s.text = text->get<std::string>();
      const json* status = field(r, "status", "status");
      if (!status) bad(where + ".status", "missing");
      const int st = enum_value(*status, where + ".status",
                                {"SUBGOAL_STATUS_UNSPECIFIED", "SUBGOAL_STATUS_IN_PROGRESS",
                                 "SUBGOAL_STATUS_SUCCESS", "SUBGOAL_STATUS_FAILURE"});
      if (st < 1 || st > 3) bad(where + ".status", "must be set");
      s.outcome = st == 2   ? SubgoalOutcome::kSuccess
                  : st == 3 ? SubgoalOutcome::kFailure
                            : SubgoalOutcome::kInProgress;
      const json* obs = field(r, "observations", "observations");
      if (!obs || !obs->is_array() || obs->empty()) bad(where + ".observations", "none");
      for (std::size_t k = 0; k < obs->size(); ++k) {
        const auto bytes =
            observation((*obs)[k], where + ".observations[" + std::to_string(k) + "]");
        s.observations.insert(s.observations.end(), bytes.begin(), bytes.end());
      }
      out.episode.subgoals.push_back(std::move(s));
    }
  }
  return out;
}

}  // namespace vlmhrl::agent
