// Categorical head: log-softmax, log pi(a), entropy, their gradients (docs/design/backward.md
// §5.16), and sampling.
#include "vlmhrl/model/ops/categorical.h"

#include <algorithm>
#include <cmath>
#include <string>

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
  if (!logp_action.empty()) {
    check_numel(op, "logp_action", logp_action, B);
    check_actions(op, actions, B, A);
  }
  if (!entropy.empty()) check_numel(op, "entropy", entropy, B);
  for (int64_t b = 0; b < B; ++b) {
    const float* z = logits.data + b * A;
    float* l = logp.data + b * A;
    float mx = z[0];
    for (int64_t k = 1; k < A; ++k) mx = std::max(mx, z[k]);
    double s = 0.0;
    for (int64_t k = 0; k < A; ++k) s += std::exp(static_cast<double>(z[k] - mx));
    const double lse = mx + std::log(s);
    double h = 0.0;
    for (int64_t k = 0; k < A; ++k) {
      l[k] = static_cast<float>(z[k] - lse);
      const double p = std::exp(static_cast<double>(l[k]));
      if (p > 0.0) h -= p * l[k];
    }
    if (!logp_action.empty()) logp_action.data[b] = l[actions[b]];
    if (!entropy.empty()) entropy.data[b] = static_cast<float>(h);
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
    const double c_lp = dlogp_action.empty() ? 0.0 : dlogp_action.data[b];
    const double c_h = dentropy.empty() ? 0.0 : dentropy.data[b];
    double h = 0.0;
    if (c_h != 0.0) {
      for (int64_t k = 0; k < A; ++k) {
        const double p = std::exp(static_cast<double>(l[k]));
        if (p > 0.0) h -= p * l[k];
      }
    }
    for (int64_t k = 0; k < A; ++k) {
      const double p = std::exp(static_cast<double>(l[k]));
      double d = 0.0;
      if (c_lp != 0.0) d += c_lp * ((k == actions[b] ? 1.0 : 0.0) - p);
      if (c_h != 0.0 && p > 0.0) d -= c_h * p * (l[k] + h);
      dz[k] += static_cast<float>(d);
    }
  }
}

int32_t categorical_sample(const float* logp, int64_t num_actions, double u) {
  double total = 0.0;
  for (int64_t k = 0; k < num_actions; ++k) total += std::exp(static_cast<double>(logp[k]));
  u *= total;  // the row's probabilities need not sum to 1 exactly
  double acc = 0.0;
  int32_t last_positive = 0;
  for (int64_t k = 0; k < num_actions; ++k) {
    const double p = std::exp(static_cast<double>(logp[k]));
    if (!(p > 0.0)) continue;
    last_positive = static_cast<int32_t>(k);
    acc += p;
    if (u < acc) return last_positive;
  }
  return last_positive;  // u within rounding of the total
}

int32_t categorical_sample(const float* logp, int64_t num_actions, Rng& rng) {
  return categorical_sample(logp, num_actions, rng.uniform_double());
}

int32_t categorical_argmax(const float* values, int64_t num_actions) {
  int64_t best = 0;
  for (int64_t k = 1; k < num_actions; ++k) {
    if (values[k] > values[best]) best = k;
  }
  return static_cast<int32_t>(best);
}

}  // namespace vlmhrl::model
