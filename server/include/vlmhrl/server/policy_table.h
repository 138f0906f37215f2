// The policies the server serves: a default policy for every task plus optional per-task
// policies (published by HIGH_LEVEL jobs). Publishing is load -> validate -> swap: a new
// policy is probed on every task it will serve before it replaces the old one, and
// requests that already hold a snapshot (a PolicyPtr) finish on it.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "vlmhrl/server/policy.h"
#include "vlmhrl/server/task_registry.h"

namespace vlmhrl::server {

class PolicyTable {
 public:
  explicit PolicyTable(const TaskRegistry& registry) : registry_(registry) {}

  // The policy serving `task_name` ("" or a custom list: the default; a declared task: only
  // its own), or null.
  PolicyPtr get(const std::string& task_name) const;

  // Validates then swaps in `policy` for `task_name` ("" = default, probed on every task but
  // the declared ones). Throws
  // std::invalid_argument when the policy is null, its version does not exceed the slot's
  // current version, or it fails the probe (wrong sizes, non-finite or unnormalised probs,
  // wrong version stamp, an exception).
  void publish(const std::string& task_name, PolicyPtr policy);

  // Checks a policy on a probe history of `task` without publishing it.
  static void validate(const SubgoalPolicy& policy, const TaskSpec& task);

  // The version serving a task (0 when none).
  std::uint64_t version(const std::string& task_name) const;
  // The highest version ever published here.
  std::uint64_t max_version() const;
  // Whether any policy is loaded.
  bool ready() const;

  // Called after every swap with (task_name, version); set before serving starts.
  void on_publish(std::function<void(const std::string&, std::uint64_t)> callback) {
    on_publish_ = std::move(callback);
  }

 private:
  const TaskRegistry& registry_;
  mutable std::mutex mu_;
  PolicyPtr default_;
  std::map<std::string, PolicyPtr> per_task_;
  std::uint64_t max_version_ = 0;
  std::function<void(const std::string&, std::uint64_t)> on_publish_;
};

}  // namespace vlmhrl::server
