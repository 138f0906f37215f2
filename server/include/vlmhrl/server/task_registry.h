// Which tasks the server knows and their subgoal sets (from the config file; env/ will
// provide them later), plus the subgoal vocabulary custom subgoal lists draw from.
#pragma once

#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "vlmhrl/server/types.h"

namespace vlmhrl::server {

class TaskRegistry {
 public:
  // Throws std::invalid_argument on an empty or duplicate name, an empty subgoal set, one
  // text mapped to two different skills, or a declared task with a repeated subgoal or goal.
  // Declared tasks' subgoals stay out of the vocabulary (skill_of, has_skill).
  explicit TaskRegistry(const std::vector<TaskSpec>& tasks);

  // The named task, or null.
  std::shared_ptr<const TaskSpec> find(const std::string& name) const;
  // The skill that serves a vocabulary text, or nullopt when the text is not in it.
  std::optional<std::string> skill_of(const std::string& text) const;
  bool has_skill(const std::string& skill) const;
  // Tasks in name order.
  std::vector<std::shared_ptr<const TaskSpec>> tasks() const;

 private:
  std::map<std::string, std::shared_ptr<const TaskSpec>> tasks_;
  std::map<std::string, std::string> vocabulary_;  // text -> skill
};

}  // namespace vlmhrl::server
