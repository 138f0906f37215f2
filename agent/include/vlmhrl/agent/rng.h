// The agent's seeded generator (the engine's xoshiro256**, model::Rng) with a state that can
// be saved in checkpoints. Draws from the policy go through ActionSpace (action_space.h) to the
// engine's categorical sampler. The same seed gives the same
// draws on any machine and standard library.
#pragma once

#include <array>
#include <cstdint>

#include "vlmhrl/model/rng.h"

namespace vlmhrl::agent {

class AgentRng {
 public:
  explicit AgentRng(uint64_t seed = 0) : gen_(seed) {}
  void seed_with(uint64_t seed) { gen_.seed(seed); }
  uint64_t next_u64() { return gen_.next_u64(); }
  // Uniform double in [0, 1) from the top 53 bits.
  double uniform() { return gen_.uniform_double(); }
  // Uniform integer in [0, n), unbiased (rejection); n > 0.
  uint64_t below(uint64_t n) { return gen_.below(n); }
  std::array<uint64_t, 4> state() const { return gen_.state(); }
  void set_state(const std::array<uint64_t, 4>& s) { gen_.set_state(s); }

 private:
  model::Rng gen_;
};

// A 64-bit mix of two values (splitmix64 finaliser), for deriving seeds.
uint64_t mix_seed(uint64_t a, uint64_t b);

}  // namespace vlmhrl::agent
