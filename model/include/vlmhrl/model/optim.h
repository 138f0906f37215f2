// Optimisation over a ParamStore: Adam/AdamW (PyTorch form, docs/design/skill-ppo.md §2.7) and
// global gradient-norm clipping. Frozen parameters are skipped by both.
#pragma once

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

// sqrt of the sum of squared gradients of all trainable parameters (accumulated in double).
double grad_norm(ParamStore& store);
// Global clipping (docs/design/skill-ppo.md §2.7): if max_norm/(norm+1e-6) < 1, every trainable
// gradient is scaled by that factor. Returns the pre-clip norm.
double clip_grad_norm(ParamStore& store, double max_norm);

}  // namespace vlmhrl::model
