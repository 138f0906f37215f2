// Optimisation over a ParamStore: Adam/AdamW (PyTorch form, docs/design/skill-ppo.md §2.7) and
// global gradient-norm clipping. Frozen parameters are skipped by both.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <utility>

#include "vlmhrl/model/arena.h"
#include "vlmhrl/model/params.h"

namespace vlmhrl::model {

struct AdamConfig {
  float lr = 1e-4f;
  float beta1 = 0.9f;
  float beta2 = 0.999f;
  float eps = 1e-5f;
  float weight_decay = 0.0f;
  // true: AdamW (theta *= 1 - lr*wd before the update); false: Adam's L2 form (g += wd*theta).
  bool decoupled_weight_decay = false;
};

class Adam {
 public:
  // The store must be finalized. m and v are zero; step count 0.
  Adam(ParamStore& store, AdamConfig config);
  // One update of every trainable parameter from its gradient:
  //   m = b1 m + (1-b1) g;  v = b2 v + (1-b2) g^2
  //   theta -= lr * (m / (1-b1^t)) / (sqrt(v) / sqrt(1-b2^t) + eps)
  void step();
  // step() restricted to element ranges {offset, count} of the parameter layout, for a caller
  // that knows every other trainable element would not change (zero gradient and moments, no
  // weight decay): the sparse-row step of a token embedding. The same arithmetic as step().
  void step_ranges(std::span<const std::pair<size_t, int64_t>> ranges);
  int64_t steps() const { return t_; }
  AdamConfig& config() { return config_; }
  // Optimizer state in the parameter layout (for checkpoints).
  float* m() { return m_.data(); }
  float* v() { return v_.data(); }
  void set_steps(int64_t t) { t_ = t; }

 private:
  // The bias corrections of step t_.
  struct StepSizes {
    float step_size, bc2_sqrt;
  };
  StepSizes begin_step();
  void update(size_t offset, int64_t count, const StepSizes& s);

  ParamStore& store_;
  AdamConfig config_;
  FloatBuffer m_, v_;
  int64_t t_ = 0;
};

// A sum of squares over ranges of the parameter layout, in double, in 8 partial sums by
// position (the element at layout offset j goes to sum j mod 8) combined in a fixed order.
// Eight independent chains instead of one, so it is not bound by the latency of a double add;
// and any ranges visited in layout order that cover every nonzero give the same bits (adding
// an exact zero changes no partial sum), which the sparse-row optimizer relies on.
struct SquareSums {
  double part[8] = {};
  void add(const float* layout, size_t offset, int64_t n);
  double total() const;
};

// sqrt of the sum of squared gradients of all trainable parameters (SquareSums).
double grad_norm(ParamStore& store);
// Global clipping (docs/design/skill-ppo.md §2.7): if max_norm/(norm+1e-6) < 1, every trainable
// gradient is scaled by that factor. Returns the pre-clip norm.
double clip_grad_norm(ParamStore& store, double max_norm);

}  // namespace vlmhrl::model
