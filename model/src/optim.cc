// Adam/AdamW (PyTorch form) and global gradient-norm clipping over a ParamStore
// (docs/design/skill-ppo.md §2.7).
#include "vlmhrl/model/optim.h"

#include <cmath>
#include <stdexcept>

namespace vlmhrl::model {

Adam::Adam(ParamStore& store, AdamConfig config) : store_(store), config_(config) {
  if (!store.finalized()) throw std::logic_error("Adam: the ParamStore is not finalized");
  m_ = FloatBuffer(store.size());
  v_ = FloatBuffer(store.size());
}

Adam::StepSizes Adam::begin_step() {
  ++t_;
  const AdamConfig& c = config_;
  const double bc1 = 1.0 - std::pow(static_cast<double>(c.beta1), static_cast<double>(t_));
  const double bc2 = 1.0 - std::pow(static_cast<double>(c.beta2), static_cast<double>(t_));
  return {static_cast<float>(c.lr / bc1), static_cast<float>(std::sqrt(bc2))};
}

void Adam::update(size_t offset, int64_t count, const StepSizes& s) {
  const AdamConfig& c = config_;
  float* w = store_.data() + offset;
  const float* g = store_.grads() + offset;
  float* m = m_.data() + offset;
  float* v = v_.data() + offset;
  for (int64_t i = 0; i < count; ++i) {
    float gi = g[i];
    if (c.weight_decay != 0.0f) {
      if (c.decoupled_weight_decay) {
        w[i] *= 1.0f - c.lr * c.weight_decay;
      } else {
        gi += c.weight_decay * w[i];
      }
    }
    m[i] = c.beta1 * m[i] + (1.0f - c.beta1) * gi;
    v[i] = c.beta2 * v[i] + (1.0f - c.beta2) * gi * gi;
    const float denom = std::sqrt(v[i]) / s.bc2_sqrt + c.eps;
    w[i] -= s.step_size * m[i] / denom;
  }
}

void Adam::step() {
  const StepSizes s = begin_step();
  for (const ParamInfo& p : store_.infos()) {
    if (!p.frozen) update(p.offset, p.numel, s);
  }
}

void Adam::step_ranges(std::span<const std::pair<size_t, int64_t>> ranges) {
  if (config_.weight_decay != 0.0f)
    throw std::invalid_argument("Adam::step_ranges: weight decay changes every element");
  const StepSizes s = begin_step();
  for (const auto& [offset, count] : ranges) update(offset, count, s);
}

double grad_norm(ParamStore& store) {
  double ss = 0.0;
  for (const ParamInfo& p : store.infos()) {
    if (p.frozen) continue;
    const float* g = store.grads() + p.offset;
    for (int64_t i = 0; i < p.numel; ++i) ss += static_cast<double>(g[i]) * g[i];
  }
  return std::sqrt(ss);
}

double clip_grad_norm(ParamStore& store, double max_norm) {
  const double norm = grad_norm(store);
  const double scale = max_norm / (norm + 1e-6);
  if (scale < 1.0) {
    const auto s = static_cast<float>(scale);
    for (const ParamInfo& p : store.infos()) {
      if (p.frozen) continue;
      float* g = store.grads() + p.offset;
      for (int64_t i = 0; i < p.numel; ++i) g[i] *= s;
    }
  }
  return norm;
}

}  // namespace vlmhrl::model
