#include "vlmhrl/agent/rng.h"

#include <stdexcept>

namespace vlmhrl::agent {
namespace {

uint64_t splitmix(uint64_t& x) {
  uint64_t z = (x += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

uint64_t rotl(uint64_t x, int k) {
  return (x << k) | (x >> (64 - k));
}

}  // namespace

void AgentRng::seed_with(uint64_t seed) {
  for (auto& w : s_) w = splitmix(seed);
}

uint64_t AgentRng::next_u64() {
  const uint64_t result = rotl(s_[1] * 5, 7) * 9;
  const uint64_t t = s_[1] << 17;
  s_[2] ^= s_[0];
  s_[3] ^= s_[1];
  s_[1] ^= s_[2];
  s_[0] ^= s_[3];
  s_[2] ^= t;
  s_[3] = rotl(s_[3], 45);
  return result;
}

double AgentRng::uniform() {
  return static_cast<double>(next_u64() >> 11) * 0x1.0p-53;
}

uint64_t AgentRng::below(uint64_t n) {
  if (n == 0) throw std::invalid_argument("AgentRng::below: n must be positive");
  const uint64_t limit = UINT64_MAX - UINT64_MAX % n;
  uint64_t x;
  do {
    x = next_u64();
  } while (x >= limit);
  return x % n;
}

uint64_t mix_seed(uint64_t a, uint64_t b) {
  uint64_t x = a * 0x9E3779B97F4A7C15ull + b;
  return splitmix(x);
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
