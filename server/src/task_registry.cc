#include "vlmhrl/server/task_registry.h"

#include <set>
#include <stdexcept>

namespace vlmhrl::server {

TaskRegistry::TaskRegistry(const std::vector<TaskSpec>& tasks) {
  for (const TaskSpec& t : tasks) {
    if (t.name.empty()) throw std::invalid_argument("tasks: a task has an empty name");
    if (t.subgoals.empty()) {
      throw std::invalid_argument("tasks." + t.name + ": empty subgoal set");
    }
    std::set<std::string> texts;
    for (const SubgoalSpec& s : t.subgoals) {
      if (s.text.empty() || s.skill.empty()) {
        throw std::invalid_argument("tasks." + t.name + ": a subgoal has an empty text or skill");
      }
      if (!t.declared()) continue;
      // A declared task's subgoal is its actor output: a repeated text would be two outputs
      // no proposal could tell apart.
      if (!texts.insert(s.text).second) {
        throw std::invalid_argument("tasks." + t.name + ": subgoal \"" + s.text + "\" repeats");
      }
    }
    std::set<std::string> goals;
    for (const std::string& g : t.goals) {
      if (g.empty() || !goals.insert(g).second) {
        throw std::invalid_argument("tasks." + t.name + ": goal \"" + g + "\" is empty or repeats");
      }
    }
    if (t.declared() && !t.history_mode) {
      throw std::invalid_argument("tasks." + t.name + ": a declared task names its history mode");
    }
    // A declared task's subgoals are the robot's, not the server's vocabulary.
    for (std::size_t i = 0; !t.declared() && i < t.subgoals.size(); ++i) {
      const SubgoalSpec& s = t.subgoals[i];
      auto [it, inserted] = vocabulary_.emplace(s.text, s.skill);
      if (!inserted && it->second != s.skill) {
        throw std::invalid_argument("tasks." + t.name + ": subgoal \"" + s.text +
                                    "\" maps to skill " + s.skill + " here and " + it->second +
                                    " elsewhere");
      }
    }
    if (!tasks_.emplace(t.name, std::make_shared<const TaskSpec>(t)).second) {
      throw std::invalid_argument("tasks: duplicate task " + t.name);
    }
  }
}

std::shared_ptr<const TaskSpec> TaskRegistry::find(const std::string& name) const {
  auto it = tasks_.find(name);
  return it == tasks_.end() ? nullptr : it->second;
}

std::optional<std::string> TaskRegistry::skill_of(const std::string& text) const {
  auto it = vocabulary_.find(text);
  if (it == vocabulary_.end()) return std::nullopt;
  return it->second;
}

bool TaskRegistry::has_skill(const std::string& skill) const {
  for (const auto& [text, s] : vocabulary_) {
    if (s == skill) return true;
  }
  return false;
}

std::vector<std::shared_ptr<const TaskSpec>> TaskRegistry::tasks() const {
  std::vector<std::shared_ptr<const TaskSpec>> out;
  for (const auto& [name, t] : tasks_) out.push_back(t);
  return out;
}

}  // namespace vlmhrl::server
