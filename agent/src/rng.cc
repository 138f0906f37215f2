#include "vlmhrl/agent/rng.h"

namespace vlmhrl::agent {

uint64_t mix_seed(uint64_t a, uint64_t b) {
  uint64_t x = a * 0x9E3779B97F4A7C15ull + b;
  return model::splitmix64(x);
}

}  // namespace vlmhrl::agent
