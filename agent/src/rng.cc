#include "vlmhrl/agent/rng.h"

#include <stdexcept>

namespace vlmhrl::agent {

uint64_t mix_seed(uint64_t a, uint64_t b) {
  uint64_t x = a * 0x9E3779B97F4A7C15ull + b;
  return model::splitmix64(x);
}

int sample_index(std::span<const float> p, AgentRng& rng) {
  if (p.empty()) throw std::invalid_argument("sample_index: no probabilities");
  double total = 0.0;
  for (float v : p)
    if (v > 0.0f) total += v;
  const double u = rng.uniform() * total;
  double acc = 0.0;
  int last = -1;
  for (size_t i = 0; i < p.size(); ++i) {
    if (p[i] <= 0.0f) continue;
    acc += p[i];
    last = static_cast<int>(i);
    if (u < acc) return last;
  }
  if (last < 0) throw std::invalid_argument("sample_index: every probability is zero");
  return last;
}

int argmax_index(std::span<const float> p) {
  int best = 0;
  for (size_t i = 1; i < p.size(); ++i)
    if (p[i] > p[best]) best = static_cast<int>(i);
  return best;
}

}  // namespace vlmhrl::agent
