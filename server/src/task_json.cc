#include "task_json.h"

#include <set>
#include <stdexcept>

namespace vlmhrl::server {
namespace {

using nlohmann::json;

[[noreturn]] void bad(const std::string& where, const std::string& what) {
  throw std::invalid_argument(where + ": " + what);
}

std::string string_at(const json& v, const std::string& where) {
  if (!v.is_string()) bad(where, "expected a string");
  return v.get<std::string>();
}

std::uint64_t uint_at(const json& v, const std::string& where) {
  if (!v.is_number_unsigned() && !(v.is_number_integer() && v.get<std::int64_t>() >= 0)) {
    bad(where, "expected a non-negative integer");
  }
  return v.get<std::uint64_t>();
}

std::vector<SubgoalSpec> subgoals_from_json(const json& list, const std::string& where) {
  if (!list.is_array()) bad(where, "expected a list of {\"text\": ..., \"skill\": ...}");
  std::vector<SubgoalSpec> out;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const json& e = list[i];
    const std::string at = where + "[" + std::to_string(i) + "]";
    if (!e.is_object() || !e.contains("text") || !e.contains("skill") || e.size() != 2) {
      bad(at, "expected {\"text\": ..., \"skill\": ...}");
    }
    out.push_back({string_at(e["text"], at + ".text"), string_at(e["skill"], at + ".skill")});
  }
  return out;
}

HistoryMode mode_from_json(const json& v, const std::string& where) {
  const std::string m = string_at(v, where);
  if (m == "abstract") return HistoryMode::kAbstract;
  if (m == "full") return HistoryMode::kFull;
  bad(where, "\"" + m + "\" is not \"abstract\" or \"full\"");
}

TaskSpec declaration_from_json(const std::string& name, const json& d, const std::string& where) {
  static const std::set<std::string> keys{"subgoals",     "goals",      "history_mode",
                                          "observations", "image_size", "model_preset",
                                          "model_seed"};
  for (const auto& [key, v] : d.items()) {
    if (!keys.contains(key)) bad(where + "." + key, "unknown key of a task declaration");
  }
  for (const char* required : {"subgoals", "history_mode", "observations"}) {
    if (!d.contains(required)) bad(where + "." + required, "required in a task declaration");
  }
  TaskSpec t;
  t.name = name;
  t.subgoals = subgoals_from_json(d["subgoals"], where + ".subgoals");
  if (d.contains("goals")) {
    const json& g = d["goals"];
    if (!g.is_array()) bad(where + ".goals", "expected a list of goal texts");
    for (std::size_t i = 0; i < g.size(); ++i) {
      t.goals.push_back(string_at(g[i], where + ".goals[" + std::to_string(i) + "]"));
    }
  }
  t.history_mode = mode_from_json(d["history_mode"], where + ".history_mode");
  TaskModelSpec m;
  const std::string obs = string_at(d["observations"], where + ".observations");
  if (obs != "symbolic" && obs != "rgb") {
    bad(where + ".observations", "\"" + obs + "\" is not \"symbolic\" or \"rgb\"");
  }
  m.rgb = obs == "rgb";
  if (d.contains("image_size")) {
    if (!m.rgb) bad(where + ".image_size", "only for \"observations\": \"rgb\"");
    const std::uint64_t side = uint_at(d["image_size"], where + ".image_size");
    if (side == 0 || side % 7 != 0 || side > 224) {
      bad(where + ".image_size", std::to_string(side) + " is not a multiple of 7 in [7, 224]");
    }
    m.image_size = static_cast<std::uint32_t>(side);
  }
  if (d.contains("model_preset")) {
    m.preset = string_at(d["model_preset"], where + ".model_preset");
    if (m.preset != "small" && m.preset != "distilgpt2") {
      bad(where + ".model_preset", "\"" + m.preset + "\" is not \"small\" or \"distilgpt2\"");
    }
  }
  if (d.contains("model_seed")) m.seed = uint_at(d["model_seed"], where + ".model_seed");
  t.own_model = m;
  return t;
}

}  // namespace

std::vector<TaskSpec> tasks_from_json(const json& tasks, const std::string& where) {
  if (!tasks.is_object()) {
    bad(where, "expected an object of task name -> subgoal list or task declaration");
  }
  std::vector<TaskSpec> out;
  for (const auto& [name, v] : tasks.items()) {
    const std::string at = where + "." + name;
    if (v.is_object()) {
      out.push_back(declaration_from_json(name, v, at));
    } else {
      TaskSpec t;
      t.name = name;
      t.subgoals = subgoals_from_json(v, at);
      out.push_back(std::move(t));
    }
  }
  return out;
}

json tasks_to_json(const std::vector<TaskSpec>& tasks) {
  json out = json::object();
  for (const TaskSpec& t : tasks) {
    json list = json::array();
    for (const SubgoalSpec& s : t.subgoals) list.push_back({{"text", s.text}, {"skill", s.skill}});
    if (!t.declared()) {
      out[t.name] = list;
      continue;
    }
    const TaskModelSpec& m = *t.own_model;
    json d = {{"subgoals", list},
              {"goals", t.goals},
              {"history_mode", t.history_mode == HistoryMode::kFull ? "full" : "abstract"},
              {"observations", m.rgb ? "rgb" : "symbolic"},
              {"model_preset", m.preset},
              {"model_seed", m.seed}};
    if (m.rgb) d["image_size"] = m.image_size;
    out[t.name] = d;
  }
  return out;
}

}  // namespace vlmhrl::server
