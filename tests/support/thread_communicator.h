// P threads of one test process as a base::Communicator, so that data-parallel code runs in
// tests without MPI: each thread holds one rank; every collective meets at a barrier, and sums
// add the ranks' buffers in rank order as the MPI communicator does.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <vector>

#include "vlmhrl/base/communicator.h"

namespace vlmhrl::testing {

class ThreadGroup {
 public:
  explicit ThreadGroup(int size) : size_(size), posted_(static_cast<size_t>(size)) {}
  int size() const { return size_; }

  void barrier() {
    std::unique_lock<std::mutex> lock(mu_);
    const uint64_t gen = generation_;
    if (++arrived_ == size_) {
      arrived_ = 0;
      ++generation_;
      cv_.notify_all();
    } else {
      cv_.wait(lock, [&] { return generation_ != gen; });
    }
  }

  // Every rank's bytes, after all have posted theirs.
  std::vector<std::vector<uint8_t>> exchange(int rank, std::span<const uint8_t> mine) {
    posted_[static_cast<size_t>(rank)] = mine;
    barrier();
    std::vector<std::vector<uint8_t>> all;
    for (const auto& p : posted_) all.emplace_back(p.begin(), p.end());
    barrier();  // nobody reuses its buffer before every rank has read it
    return all;
  }

 private:
  int size_;
  std::mutex mu_;
  std::condition_variable cv_;
  int arrived_ = 0;
  uint64_t generation_ = 0;
  std::vector<std::span<const uint8_t>> posted_;
};

class ThreadCommunicator final : public base::Communicator {
 public:
  ThreadCommunicator(std::shared_ptr<ThreadGroup> group, int rank)
      : group_(std::move(group)), rank_(rank) {}
  int rank() const override { return rank_; }
  int size() const override { return group_->size(); }
  void sum(std::span<float> v) override { add(v); }
  void sum(std::span<double> v) override { add(v); }
  std::vector<std::vector<uint8_t>> all_gather(std::span<const uint8_t> mine) override {
    return group_->exchange(rank_, mine);
  }
  [[noreturn]] void abort(int) override { std::abort(); }
  std::string describe() const override { return std::to_string(size()) + " threads"; }

 private:
  template <class T>
  void add(std::span<T> v) {
    const auto* b = reinterpret_cast<const uint8_t*>(v.data());
    const auto all = group_->exchange(rank_, std::span<const uint8_t>(b, v.size_bytes()));
    for (size_t i = 0; i < v.size(); ++i) {
      T acc = reinterpret_cast<const T*>(all[0].data())[i];
      for (size_t q = 1; q < all.size(); ++q) acc += reinterpret_cast<const T*>(all[q].data())[i];
      v[i] = acc;
    }
  }

  std::shared_ptr<ThreadGroup> group_;
  int rank_;
};

}  // namespace vlmhrl::testing
