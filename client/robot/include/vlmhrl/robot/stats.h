// Latency summaries of the robots' calls.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

namespace vlmhrl::robot {

// The p-quantile (0 <= p <= 1) of v by the lower rank floor(p n); 0 for no samples.
inline double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t i =
      std::min(v.size() - 1, static_cast<std::size_t>(p * static_cast<double>(v.size())));
  return v[i];
}

}  // namespace vlmhrl::robot
