// Our own seeded random numbers: the project's xoshiro256** (base/random.h), with our own
// distributions (uniform from the top 24/53 bits, Box-Muller normals), so a seed gives the
// same stream on any machine and standard library. Also the PyTorch-style initialisers.
#pragma once

#include <array>
#include <cstdint>

#include "vlmhrl/base/random.h"
#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

using base::splitmix64;

class Rng {
 public:
  explicit Rng(uint64_t seed = 0);
  void seed(uint64_t seed);
  uint64_t next_u64();
  // Uniform float in [0, 1) with 24 random bits; double in [0, 1) with 53 bits.
  float uniform();
  double uniform_double();
  float uniform(float lo, float hi);
  // Uniform integer in [0, n), unbiased (rejection).
  uint64_t below(uint64_t n);
  // Standard normal (Box-Muller in double; the second value of each pair is kept).
  float normal();
  float normal(float mean, float std) { return mean + std * normal(); }
  // The generator's words, for checkpoints (the spare normal is not part of it: restoring
  // drops it, so save between whole pairs when normals are drawn).
  std::array<uint64_t, 4> state() const { return gen_.state(); }
  void set_state(const std::array<uint64_t, 4>& s) {
    gen_.set_state(s);
    has_spare_ = false;
  }

 private:
  base::Xoshiro256 gen_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

// Initialisers (fill the whole view).
void init_constant(TensorView t, float value);
void init_uniform(TensorView t, Rng& rng, float lo, float hi);
void init_normal(TensorView t, Rng& rng, float mean, float std);
// PyTorch's default for Linear, Conv2d, GRU and LSTM: U(-1/sqrt(fan_in), +1/sqrt(fan_in)).
void init_fan_in_uniform(TensorView t, Rng& rng, int64_t fan_in);
// BabyAI (docs/design/skill-network.md §1.5): N(0,1) then each row (output unit) divided by its L2
// norm. t is a weight of shape [out, in] (nn.Linear layout).
void init_row_normalized(TensorView t, Rng& rng);

}  // namespace vlmhrl::model
