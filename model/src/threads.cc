#include "vlmhrl/model/threads.h"

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstdlib>
#include <mutex>
#include <thread>
#include <vector>

namespace vlmhrl::model {

namespace {

thread_local bool tl_in_parallel = false;

// Workers wait on a generation counter: spin briefly (a job usually follows the previous
// one within microseconds in a forward pass), then sleep on the condition variable.
class Pool {
 public:
  static Pool& get() {
    static Pool pool;
    return pool;
  }

  int threads() const { return threads_; }

  void set_threads(int n) {
    std::lock_guard<std::mutex> use(use_mu_);
    stop_workers();
    threads_ = std::max(1, n);
    start_workers();
  }

  void run(int64_t n, int64_t min_chunk, const void* ctx, detail::RangeFn fn) {
    if (n <= 0) return;
    const int64_t chunk_min = std::max<int64_t>(1, min_chunk);
    const int64_t chunks = std::min<int64_t>(threads_, (n + chunk_min - 1) / chunk_min);
    if (chunks <= 1 || tl_in_parallel) {
      fn(ctx, 0, n);
      return;
    }
    std::unique_lock<std::mutex> use(use_mu_, std::try_to_lock);
    if (!use.owns_lock()) {  // another thread drives the pool: do the work here
      fn(ctx, 0, n);
      return;
    }
    job_ctx_ = ctx;
    job_fn_ = fn;
    job_n_ = n;
    job_chunks_ = chunks;
    pending_.store(threads_ - 1, std::memory_order_relaxed);  // every worker acks
    {
      std::lock_guard<std::mutex> lk(mu_);
      generation_.fetch_add(1, std::memory_order_release);
    }
    cv_.notify_all();
    tl_in_parallel = true;
    run_chunk(0);
    tl_in_parallel = false;
    while (pending_.load(std::memory_order_acquire) != 0) std::this_thread::yield();
  }

 private:
  Pool() {
    int n = static_cast<int>(std::min(2u, std::max(1u, std::thread::hardware_concurrency())));
    if (const char* env = std::getenv("VLMHRL_THREADS")) {
      const int v = std::atoi(env);
      if (v > 0) n = v;
    }
    threads_ = n;
    start_workers();
  }
  ~Pool() { stop_workers(); }

  void run_chunk(int64_t c) const {
    const int64_t b = job_n_ * c / job_chunks_;
    const int64_t e = job_n_ * (c + 1) / job_chunks_;
    if (e > b) job_fn_(job_ctx_, b, e);
  }

  // start: the generation when the worker was created (a job may be posted before the new
  // thread first runs, so the worker must not read its starting point itself).
  void worker(int index, uint64_t start) {
    tl_in_parallel = true;
    uint64_t seen = start;
    for (;;) {
      uint64_t g = seen;
      for (int spin = 0; spin < 20000; ++spin) {
        g = generation_.load(std::memory_order_acquire);
        if (g != seen || stop_.load(std::memory_order_relaxed)) break;
      }
      if (g == seen && !stop_.load(std::memory_order_relaxed)) {
        std::unique_lock<std::mutex> lk(mu_);
        cv_.wait(lk, [&] {
          return generation_.load(std::memory_order_acquire) != seen ||
                 stop_.load(std::memory_order_relaxed);
        });
        g = generation_.load(std::memory_order_acquire);
      }
      if (stop_.load(std::memory_order_relaxed)) return;
      seen = g;
      if (index < job_chunks_) run_chunk(index);
      pending_.fetch_sub(1, std::memory_order_acq_rel);
    }
  }

  void start_workers() {
    stop_.store(false);
    const uint64_t g = generation_.load();
    for (int i = 1; i < threads_; ++i) workers_.emplace_back([this, i, g] { worker(i, g); });
  }

  void stop_workers() {
    {
      std::lock_guard<std::mutex> lk(mu_);
      stop_.store(true);
    }
    cv_.notify_all();
    for (std::thread& t : workers_) t.join();
    workers_.clear();
  }

  int threads_ = 1;
  std::vector<std::thread> workers_;
  std::mutex use_mu_;  // one driver at a time
  std::mutex mu_;
  std::condition_variable cv_;
  std::atomic<uint64_t> generation_{0};
  std::atomic<int> pending_{0};
  std::atomic<bool> stop_{false};
  const void* job_ctx_ = nullptr;
  detail::RangeFn job_fn_ = nullptr;
  int64_t job_n_ = 0;
  int64_t job_chunks_ = 0;
};

}  // namespace

void set_num_threads(int n) {
  Pool::get().set_threads(n);
}
int num_threads() {
  return Pool::get().threads();
}

namespace detail {
void parallel_for_impl(int64_t n, int64_t min_chunk, const void* ctx, RangeFn fn) {
  Pool::get().run(n, min_chunk, ctx, fn);
}
}  // namespace detail

}  // namespace vlmhrl::model
