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

namespace {

// One Adam step over n elements. The constants are locals and the arrays __restrict, so the
// loop vectorises (optim.cc is compiled with -fno-math-errno for the vector sqrt); the
// arithmetic per element is the scalar form's, operation for operation.
enum class Decay { kNone, kDecoupled, kL2 };
template <Decay D>
void adam_elements(float* __restrict w, const float* __restrict g, float* __restrict m,
                   float* __restrict v, int64_t n, const AdamConfig c, float step_size,
                   float bc2_sqrt) {
  const float b1 = c.beta1, a1 = 1.0f - c.beta1, b2 = c.beta2, a2 = 1.0f - c.beta2;
  const float eps = c.eps, wd = c.weight_decay, shrink = 1.0f - c.lr * c.weight_decay;
  for (int64_t i = 0; i < n; ++i) {
    float gi = g[i];
    if constexpr (D == Decay::kDecoupled) w[i] *= shrink;
    if constexpr (D == Decay::kL2) gi += wd * w[i];
    m[i] = b1 * m[i] + a1 * gi;
    v[i] = b2 * v[i] + a2 * gi * gi;
    const float denom = std::sqrt(v[i]) / bc2_sqrt + eps;
    w[i] -= step_size * m[i] / denom;
  }
}

}  // namespace

void Adam::update(size_t offset, int64_t count, const StepSizes& s) {
  const AdamConfig& c = config_;
  float* w = store_.data() + offset;
  const float* g = store_.grads() + offset;
  float* m = m_.data() + offset;
  float* v = v_.data() + offset;
  if (c.weight_decay == 0.0f)
    adam_elements<Decay::kNone>(w, g, m, v, count, c, s.step_size, s.bc2_sqrt);
  else if (c.decoupled_weight_decay)
    adam_elements<Decay::kDecoupled>(w, g, m, v, count, c, s.step_size, s.bc2_sqrt);
  else
    adam_elements<Decay::kL2>(w, g, m, v, count, c, s.step_size, s.bc2_sqrt);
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

void SquareSums::add(const float* layout, size_t offset, int64_t n) {
  const float* __restrict g = layout + offset;
  int64_t i = 0;
  for (; i < n && (offset + static_cast<size_t>(i)) % 8 != 0; ++i)
    part[(offset + static_cast<size_t>(i)) % 8] += static_cast<double>(g[i]) * g[i];
  double p[8];  // a local copy, so the loop keeps them in registers
  for (int k = 0; k < 8; ++k) p[k] = part[k];
  for (; i + 8 <= n; i += 8) {
    for (int k = 0; k < 8; ++k) p[k] += static_cast<double>(g[i + k]) * g[i + k];
  }
  for (int k = 0; k < 8; ++k) part[k] = p[k];
  for (; i < n; ++i)
    part[(offset + static_cast<size_t>(i)) % 8] += static_cast<double>(g[i]) * g[i];
}

double SquareSums::total() const {
  return ((part[0] + part[1]) + (part[2] + part[3])) + ((part[4] + part[5]) + (part[6] + part[7]));
}

double grad_norm(ParamStore& store) {
  SquareSums ss;
  for (const ParamInfo& p : store.infos()) {
    if (!p.frozen) ss.add(store.grads(), p.offset, p.numel);
  }
  return std::sqrt(ss.total());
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
