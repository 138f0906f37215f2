#include "vlmhrl/agent/host.h"

#include <fstream>

namespace vlmhrl::agent {

std::string cpu_model() {
  std::ifstream f("/proc/cpuinfo");
  std::string line, model = "unknown", flags;
  while (std::getline(f, line)) {
    if (line.starts_with("model name") && model == "unknown") {
      model = line.substr(line.find(':') + 2);
    }
    if (line.starts_with("flags") && flags.empty()) flags = line + " ";
  }
  const bool avx512 = flags.find(" avx512f ") != std::string::npos;
  const bool avx2 = flags.find(" avx2 ") != std::string::npos;
  return model + (avx512 ? " (AVX-512)" : avx2 ? " (AVX2, no AVX-512)" : " (no AVX2)");
}

}  // namespace vlmhrl::agent
