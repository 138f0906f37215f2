// The engine's small thread pool. Matrix products and batch-parallel loops split their work
// into contiguous chunks, one per thread. Ops compute each output element the same way
// whatever the split (reductions use fixed chunkings, not the thread count), so a run is
// bitwise reproducible; set_num_threads(1) is the single-thread mode (no pool threads).
#pragma once

#include <cstdint>
#include <type_traits>
#include <utility>

namespace vlmhrl::model {

// 1 = single-thread mode. Defaults to min(2, hardware threads), or VLMHRL_THREADS if set.
void set_num_threads(int n);
int num_threads();

namespace detail {
using RangeFn = void (*)(const void* ctx, int64_t begin, int64_t end);
void parallel_for_impl(int64_t n, int64_t min_chunk, const void* ctx, RangeFn fn);
}  // namespace detail

// Calls fn(begin, end) on disjoint contiguous chunks covering [0, n), at most num_threads()
// chunks of at least min_chunk items each, and returns when all are done. Never allocates.
// A nested call, or a call while another thread uses the pool, runs inline on the caller.
template <class F>
void parallel_for(int64_t n, int64_t min_chunk, const F& fn) {
  detail::parallel_for_impl(n, min_chunk, &fn, [](const void* ctx, int64_t b, int64_t e) {
    (*static_cast<const F*>(ctx))(b, e);
  });
}

}  // namespace vlmhrl::model
