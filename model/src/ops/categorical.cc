// Categorical head: log-softmax, log pi(a), entropy, their gradients (docs/design/backward.md
// §5.16), and sampling.
#include "vlmhrl/model/ops/categorical.h"

#include <cmath>
#include <string>

#include "vlmhrl/model/ops/softmax.h"

namespace vlmhrl::model {

namespace {
void check_actions(const char* op, std::span<const int32_t> actions, int64_t B, int64_t A) {
  if (!(static_cast<int64_t>(actions.size()) == B))
    fail_arg(op, "actions must hold B = " + std::to_string(B) + " entries, got " +
                     std::to_string(actions.size()));
  for (size_t b = 0; b < actions.size(); ++b) {
    if (!(actions[b] >= 0 && actions[b] < A))
      fail_arg(op, "action " + std::to_string(actions[b]) + " of row " + std::to_string(b) +
                       " is outside [0," + std::to_string(A) + ")");
  }
}
}  // namespace

void categorical_forward(TensorView logp, TensorView logp_action, TensorView entropy,
                         TensorView logits, std::span<const int32_t> actions) {
  const char* op = "categorical_forward";
  check_shape(op, "logits", logits, {-1, -1});
  const int64_t B = logits.shape[0], A = logits.shape[1];
  check_same_shape(op, "logp", logp, "logits", logits);
  log_softmax_forward(logp, logits);
  if (!logp_action.empty()) {
    check_numel(op, "logp_action", logp_action, B);
    check_actions(op, actions, B, A);
    for (int64_t b = 0; b < B; ++b) logp_action.data[b] = logp.data[b * A + actions[b]];
  }
  if (!entropy.empty()) {
    check_numel(op, "entropy", entropy, B);
    for (int64_t b = 0; b < B; ++b) {
      float h = 0.0f;
      for (int64_t k = 0; k < A; ++k) {
        const float l = logp.data[b * A + k];
        h -= std::exp(l) * l;
      }
      entropy.data[b] = h;
    }
  }
}

// dz_k += c_lp (delta_ak - p_k) - c_H p_k (l_k + H).
void categorical_backward(TensorView dlogits, TensorView dlogp_action, TensorView dentropy,
                          TensorView logp, std::span<const int32_t> actions) {
  if (dlogits.empty()) return;
  const char* op = "categorical_backward";
  check_shape(op, "logp", logp, {-1, -1});
  const int64_t B = logp.shape[0], A = logp.shape[1];
  check_same_shape(op, "dlogits", dlogits, "logp", logp);
  if (!dlogp_action.empty()) {
    check_numel(op, "dlogp_action", dlogp_action, B);
    check_actions(op, actions, B, A);
  }
  if (!dentropy.empty()) check_numel(op, "dentropy", dentropy, B);
  for (int64_t b = 0; b < B; ++b) {
    const float* l = logp.data + b * A;
    float* dz = dlogits.data + b * A;
    if (!dlogp_action.empty()) {
      const float c = dlogp_action.data[b];
      for (int64_t k = 0; k < A; ++k) dz[k] -= c * std::exp(l[k]);
      dz[actions[b]] += c;
    }
    if (!dentropy.empty()) {
      float h = 0.0f;
      for (int64_t k = 0; k < A; ++k) h -= std::exp(l[k]) * l[k];
      const float c = dentropy.data[b];
      for (int64_t k = 0; k < A; ++k) dz[k] -= c * std::exp(l[k]) * (l[k] + h);
    }
  }
}

int32_t categorical_sample(const float* logp, int64_t num_actions, Rng& rng) {
  const double u = rng.uniform_double();
  double total = 0.0;
  for (int64_t k = 0; k < num_actions; ++k) total += std::exp(static_cast<double>(logp[k]));
  double acc = 0.0;
  int32_t last_positive = 0;
  for (int64_t k = 0; k < num_actions; ++k) {
    const double p = std::exp(static_cast<double>(logp[k])) / total;
    if (p > 0.0) last_positive = static_cast<int32_t>(k);
    acc += p;
    if (u < acc) return static_cast<int32_t>(k);
  }
  return last_positive;  // u within rounding of 1
}

int32_t categorical_argmax(const float* logp, int64_t num_actions) {
  int64_t best = 0;
  for (int64_t k = 1; k < num_actions; ++k) {
    if (logp[k] > logp[best]) best = k;
  }
  return static_cast<int32_t>(best);
}

}  // namespace vlmhrl::model
