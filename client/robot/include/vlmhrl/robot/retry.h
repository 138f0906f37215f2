// The robots' retry policy: UNAVAILABLE, DEADLINE_EXCEEDED and RESOURCE_EXHAUSTED are
// transient (a restarting or overloaded server); anything else is an answer.
#pragma once

#include <grpcpp/support/status.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <thread>

namespace vlmhrl::robot {

bool retryable(const grpc::Status& status);

// Calls `call(&retry_after_ms)` until it succeeds, fails for good, or `retry_s` seconds have
// passed, counting the retries. Between tries it waits the server's retry hint when it sent
// one (RESOURCE_EXHAUSTED's grpc-retry-pushback-ms), else a backoff from 50 ms doubling to 1 s.
template <typename F>
grpc::Status with_retries(double retry_s, std::atomic<std::uint64_t>& retries, F call) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  int delay_ms = 50;
  for (;;) {
    int hint_ms = -1;
    grpc::Status s = call(&hint_ms);
    if (s.ok() || !retryable(s)) return s;
    if (std::chrono::duration<double>(Clock::now() - t0).count() > retry_s) return s;
    ++retries;
    std::this_thread::sleep_for(std::chrono::milliseconds(hint_ms > 0 ? hint_ms : delay_ms));
    delay_ms = std::min(delay_ms * 2, 1000);
  }
}

}  // namespace vlmhrl::robot
