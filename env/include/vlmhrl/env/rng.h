// Seeded random numbers whose streams are defined by our code only (the project's
// xoshiro256**, base/random.h; uniform integers by rejection), so a seed gives the same
// episode on every machine and standard library.
#pragma once

#include <cstdint>

#include "vlmhrl/base/random.h"

namespace vlmhrl::env {

using base::splitmix64;

class Rng {
 public:
  explicit Rng(uint64_t seed = 0) { seed_with(seed); }

  void seed_with(uint64_t seed) { gen_.reseed(seed); }

  // xoshiro256**: next 64 random bits.
  uint64_t next() { return gen_.next(); }

  // Uniform in [0, n) for n >= 1, exact (rejects the biased tail of the 64-bit range).
  uint64_t below(uint64_t n) {
    if (n <= 1) return 0;
    const uint64_t threshold = (0 - n) % n;  // 2^64 mod n
    for (;;) {
      uint64_t r = next();
      if (r >= threshold) return r % n;
    }
  }

  // Uniform integer in [lo, hi) (hi > lo); returns lo when the range is empty.
  int range(int lo, int hi) {
    if (hi <= lo) return lo;
    return lo + static_cast<int>(below(static_cast<uint64_t>(static_cast<int64_t>(hi) - lo)));
  }

  bool coin() { return (next() >> 63) != 0; }

  bool operator==(const Rng&) const = default;

 private:
  base::Xoshiro256 gen_;
};

}  // namespace vlmhrl::env
