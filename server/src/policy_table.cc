#include "vlmhrl/server/policy_table.h"

#include <cmath>
#include <stdexcept>

namespace vlmhrl::server {

PolicyPtr PolicyTable::get(const std::string& task_name) const {
  std::lock_guard lock(mu_);
  if (!task_name.empty()) {
    auto it = per_task_.find(task_name);
    if (it != per_task_.end()) return it->second;
    // A declared task is served by its own policy only (the default's actor has no outputs
    // for its subgoals).
    if (const auto task = registry_.find(task_name); task && task->declared()) return nullptr;
  }
  return default_;
}

void PolicyTable::validate(const SubgoalPolicy& policy, const TaskSpec& task) {
  auto spec = std::make_shared<const TaskSpec>(task);
  // The probe's first observation is of a kind the policy reads: an empty grid, or a black
  // image of the size it states.
  Observation first;
  const ObservationSpec reads = policy.observations();
  if (!reads.symbolic && reads.images) {
    first.kind = Observation::Kind::kImage;
    const std::uint32_t w = reads.image_width ? reads.image_width : 56;
    const std::uint32_t h = reads.image_height ? reads.image_height : 56;
    first.image.width = static_cast<int>(w);
    first.image.height = static_cast<int>(h);
    first.image.rgb.assign(static_cast<std::size_t>(w) * h * 3, 0);
  }
  std::vector<ProposalQuery> probe(2);
  for (std::size_t i = 0; i < probe.size(); ++i) {
    probe[i].task = spec;
    probe[i].history.goal = "probe";
    probe[i].history.initial_observation = first;
    probe[i].seed = 1 + i;
    probe[i].greedy = i == 1;
    probe[i].episode_key = "probe/" + std::to_string(i);
  }
  std::vector<Proposal> answers;
  try {
    answers = policy.propose_batch(probe);
  } catch (const std::exception& e) {
    throw std::invalid_argument("policy probe on task " + task.name + " threw: " + e.what());
  }
  const std::string where = "policy probe on task " + task.name + ": ";
  if (answers.size() != probe.size()) {
    throw std::invalid_argument(where + "answered " + std::to_string(answers.size()) +
                                " proposals for " + std::to_string(probe.size()) + " queries");
  }
  for (const Proposal& p : answers) {
    if (!p.rejected.empty()) {
      throw std::invalid_argument(where + "rejected the probe history: " + p.rejected);
    }
    if (p.subgoal_id >= task.subgoals.size()) {
      throw std::invalid_argument(where + "subgoal_id " + std::to_string(p.subgoal_id) +
                                  " out of range");
    }
    if (p.probs.size() != task.subgoals.size()) {
      throw std::invalid_argument(where + "probs has " + std::to_string(p.probs.size()) +
                                  " entries, expected " + std::to_string(task.subgoals.size()));
    }
    double sum = 0.0;
    for (float pr : p.probs) {
      if (!std::isfinite(pr) || pr < 0.0F) throw std::invalid_argument(where + "invalid prob");
      sum += pr;
    }
    if (std::abs(sum - 1.0) > 1e-3) {
      throw std::invalid_argument(where + "probs sum to " + std::to_string(sum));
    }
    if (!std::isfinite(p.value) || !std::isfinite(p.log_prob)) {
      throw std::invalid_argument(where + "non-finite value or log_prob");
    }
    if (p.policy_version != policy.version()) {
      throw std::invalid_argument(where + "answers carry version " +
                                  std::to_string(p.policy_version) + " but version() is " +
                                  std::to_string(policy.version()));
    }
  }
}

void PolicyTable::publish(const std::string& task_name, PolicyPtr policy) {
  if (!policy) throw std::invalid_argument("publish: null policy");
  // Load and validate outside the lock: serving goes on with the old policy meanwhile.
  if (task_name.empty()) {
    for (const auto& task : registry_.tasks()) {
      if (!task->declared()) validate(*policy, *task);
    }
  } else {
    auto task = registry_.find(task_name);
    if (!task) throw std::invalid_argument("publish: unknown task " + task_name);
    validate(*policy, *task);
  }
  std::function<void(const std::string&, std::uint64_t)> callback;
  std::uint64_t published = 0;
  {
    std::lock_guard lock(mu_);
    PolicyPtr& slot = task_name.empty() ? default_ : per_task_[task_name];
    const std::uint64_t current = slot ? slot->version() : 0;
    if (policy->version() <= current) {
      if (!slot) per_task_.erase(task_name);
      throw std::invalid_argument("publish: version " + std::to_string(policy->version()) +
                                  " does not exceed the serving version " +
                                  std::to_string(current));
    }
    slot = std::move(policy);  // the swap; holders of the old pointer keep it alive
    max_version_ = std::max(max_version_, slot->version());
    published = slot->version();
    callback = on_publish_;
  }
  if (callback) callback(task_name, published);
}

std::uint64_t PolicyTable::version(const std::string& task_name) const {
  PolicyPtr p = get(task_name);
  return p ? p->version() : 0;
}

std::uint64_t PolicyTable::max_version() const {
  std::lock_guard lock(mu_);
  return max_version_;
}

bool PolicyTable::ready() const {
  std::lock_guard lock(mu_);
  return default_ != nullptr || !per_task_.empty();
}

}  // namespace vlmhrl::server
