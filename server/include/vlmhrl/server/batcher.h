// Micro-batching of proposals: requests from many episodes wait at most max_batch_delay
// for others, then a worker (one per core) answers up to max_batch_size of them with one
// propose_batch call on the policy snapshot current at that moment. The queue is bounded:
// submit() refuses when it is full, and the caller answers RESOURCE_EXHAUSTED.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "vlmhrl/server/policy.h"

namespace vlmhrl::server {

class ProposalBatcher {
 public:
  using Clock = std::chrono::steady_clock;

  enum class Outcome { kOk, kNoPolicy, kDeadlineExceeded, kPolicyError, kRejected };
  struct Result {
    Outcome outcome = Outcome::kOk;
    Proposal proposal;
    std::string error;
    ProposalQuery query;  // the item's query, handed back to check the answer against
  };

  struct Item {
    ProposalQuery query;
    std::string task_name;  // which policy slot serves it
    Clock::time_point deadline;
    std::function<void(Result)> done;  // called exactly once, from a worker thread
    Clock::time_point enqueued{};
  };

  struct Options {
    std::uint32_t max_queue_depth = 1024;
    std::uint32_t max_batch_size = 32;
    std::chrono::microseconds max_batch_delay{2000};
    std::uint32_t workers = 2;
  };

  // `resolve` returns the policy serving a task slot (or null).
  ProposalBatcher(Options options, std::function<PolicyPtr(const std::string&)> resolve,
                  std::function<void(std::size_t)> on_depth = {},
                  std::function<void(std::size_t)> on_batch = {});
  ~ProposalBatcher();
  ProposalBatcher(const ProposalBatcher&) = delete;
  ProposalBatcher& operator=(const ProposalBatcher&) = delete;

  // Queues an item; false (and `item.done` not called) when the queue is full or stopping.
  bool submit(Item item);
  std::size_t depth() const;
  // Answers everything queued, then stops the workers.
  void stop();

 private:
  void work();
  void answer(std::vector<Item>& batch);

  Options options_;
  std::function<PolicyPtr(const std::string&)> resolve_;
  std::function<void(std::size_t)> on_depth_;  // queue depth after each change
  std::function<void(std::size_t)> on_batch_;  // size of each policy call
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Item> queue_;
  bool stopping_ = false;
  std::vector<std::thread> workers_;
};

}  // namespace vlmhrl::server
