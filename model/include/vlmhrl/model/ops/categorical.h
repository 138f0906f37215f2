// Categorical policy head: log-probabilities, log pi(a), entropy and their gradients
// (docs/design/backward.md §5.16), plus sampling. See ops.h for the conventions.
#pragma once

#include <cstdint>
#include <span>

#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// logits [B,A] -> logp [B,A] = log_softmax(logits); logp_action [B] = logp[b, actions[b]]
// (skipped when empty); entropy [B] = -sum_k p_k logp_k (skipped when empty).
void categorical_forward(TensorView logp, TensorView logp_action, TensorView entropy,
                         TensorView logits, std::span<const int32_t> actions);
// dlogits += dlogp_action[b] (e_a - p) - dentropy[b] p (logp + H); either upstream gradient
// may be empty.
void categorical_backward(TensorView dlogits, TensorView dlogp_action, TensorView dentropy,
                          TensorView logp, std::span<const int32_t> actions);
// Draws from one row of log-probabilities (inverse CDF with one uniform double).
int32_t categorical_sample(const float* logp, int64_t num_actions, Rng& rng);
// First index of the largest value.
int32_t categorical_argmax(const float* logp, int64_t num_actions);

}  // namespace vlmhrl::model
