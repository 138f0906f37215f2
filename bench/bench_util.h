// Small helpers the benchmarks share: the process CPU clock (the development machines are
// shared, so CPU time per call is reported next to wall time) and comma-list flags.
#pragma once

#include <algorithm>
#include <ctime>
#include <string>
#include <vector>

namespace vlmhrl::bench {

// CPU seconds used by the whole process (all threads).
inline double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// "a,b,,c" -> {"a", "b", "c"}.
inline std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  size_t i = 0;
  while (i <= s.size()) {
    const size_t j = std::min(s.find(',', i), s.size());
    if (j > i) out.push_back(s.substr(i, j - i));
    i = j + 1;
  }
  return out;
}

}  // namespace vlmhrl::bench
