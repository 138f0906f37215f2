#include "vlmhrl/server/batcher.h"

#include <map>

namespace vlmhrl::server {

ProposalBatcher::ProposalBatcher(Options options,
                                 std::function<PolicyPtr(const std::string&)> resolve,
                                 std::function<void(std::size_t)> on_depth,
                                 std::function<void(std::size_t)> on_batch)
    : options_(options),
      resolve_(std::move(resolve)),
      on_depth_(std::move(on_depth)),
      on_batch_(std::move(on_batch)) {
  if (options_.workers == 0) options_.workers = 1;
  if (options_.max_batch_size == 0) options_.max_batch_size = 1;
  for (std::uint32_t i = 0; i < options_.workers; ++i) workers_.emplace_back([this] { work(); });
}

ProposalBatcher::~ProposalBatcher() {
  stop();
}

bool ProposalBatcher::submit(Item item) {
  std::size_t depth = 0;
  {
    std::lock_guard lock(mu_);
    if (stopping_ || queue_.size() >= options_.max_queue_depth) return false;
    item.enqueued = Clock::now();
    queue_.push_back(std::move(item));
    depth = queue_.size();
  }
  cv_.notify_all();
  if (on_depth_) on_depth_(depth);
  return true;
}

std::size_t ProposalBatcher::depth() const {
  std::lock_guard lock(mu_);
  return queue_.size();
}

void ProposalBatcher::stop() {
  {
    std::lock_guard lock(mu_);
    if (stopping_ && workers_.empty()) return;
    stopping_ = true;
  }
  cv_.notify_all();
  for (auto& t : workers_) {
    if (t.joinable()) t.join();
  }
  workers_.clear();
}

void ProposalBatcher::work() {
  std::vector<Item> batch;
  for (;;) {
    std::size_t depth = 0;
    {
      std::unique_lock lock(mu_);
      cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping and drained
      // Wait for the batch to fill, at most until the oldest item's delay is spent.
      const Clock::time_point flush_at = queue_.front().enqueued + options_.max_batch_delay;
      cv_.wait_until(lock, flush_at, [&] {
        return stopping_ || queue_.size() >= options_.max_batch_size || queue_.empty();
      });
      if (queue_.empty()) continue;  // another worker took them
      const std::size_t n = std::min<std::size_t>(queue_.size(), options_.max_batch_size);
      batch.clear();
      for (std::size_t i = 0; i < n; ++i) {
        batch.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
      depth = queue_.size();
    }
    if (on_depth_) on_depth_(depth);
    answer(batch);
  }
}

void ProposalBatcher::answer(std::vector<Item>& batch) {
  const Clock::time_point now = Clock::now();
  // Group by the policy snapshot serving each item; each group is one propose_batch call.
  std::map<const SubgoalPolicy*, std::pair<PolicyPtr, std::vector<Item*>>> groups;
  for (Item& item : batch) {
    if (item.deadline <= now) {
      item.done({Outcome::kDeadlineExceeded,
                 {},
                 "deadline exceeded while queued",
                 std::move(item.query)});
      continue;
    }
    PolicyPtr policy = resolve_(item.task_name);
    if (!policy) {
      const std::string what = item.task_name.empty() ? "custom task" : "task " + item.task_name;
      item.done({Outcome::kNoPolicy, {}, "no policy loaded for " + what, std::move(item.query)});
      continue;
    }
    auto& g = groups[policy.get()];
    g.first = std::move(policy);
    g.second.push_back(&item);
  }
  for (auto& [key, group] : groups) {
    auto& [policy, items] = group;
    std::vector<ProposalQuery> queries;
    queries.reserve(items.size());
    for (Item* item : items) queries.push_back(std::move(item->query));
    if (on_batch_) on_batch_(queries.size());
    std::vector<Proposal> answers;
    std::string error;
    try {
      answers = policy->propose_batch(queries);
      if (answers.size() != queries.size()) {
        error = "policy answered " + std::to_string(answers.size()) + " of " +
                std::to_string(queries.size()) + " queries";
      }
    } catch (const std::exception& e) {
      error = std::string("policy failed: ") + e.what();
    } catch (...) {
      error = "policy failed with a non-standard exception";
    }
    for (std::size_t i = 0; i < items.size(); ++i) {
      Result r;
      r.query = std::move(queries[i]);
      if (!error.empty()) {
        r.outcome = Outcome::kPolicyError;
        r.error = error;
      } else {
        r.proposal = std::move(answers[i]);
        if (!r.proposal.rejected.empty()) {
          r.outcome = Outcome::kRejected;
          r.error = r.proposal.rejected;
        }
      }
      items[i]->done(std::move(r));
    }
  }
}

}  // namespace vlmhrl::server
