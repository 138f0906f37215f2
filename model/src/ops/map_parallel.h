// The loop of every elementwise op: f(i) for i in [0, n), split across threads.
#pragma once

#include <cstdint>

#include "vlmhrl/model/threads.h"

namespace vlmhrl::model::detail {

// Elementwise ops may run in place (out aliasing an input), which the compiler's run-time
// overlap check would send down its scalar path; each index only reads and writes itself, so
// there is no dependence between iterations to respect (ivdep) and the loop stays vectorized.
template <class F>
void map_parallel(int64_t n, int64_t grain, F f) {
  parallel_for(n, grain, [&](int64_t b, int64_t e) {
#pragma GCC ivdep
    for (int64_t i = b; i < e; ++i) f(i);
  });
}

}  // namespace vlmhrl::model::detail
