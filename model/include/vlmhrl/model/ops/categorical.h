// Categorical policy head: log-probabilities, log pi(a), entropy and their gradients
// (docs/design/backward.md §5.16), plus sampling. See ops.h for the conventions.
#pragma once

#include <cstdint>
#include <span>

#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// The one categorical head of the engine: the Flamingo policy, its PPO update, the skills and
// the baseline all read their log-probabilities, entropies, gradients and draws from here.
//
// logits [B,A] -> logp [B,A] = log_softmax(logits), with the log-sum-exp and the entropy in
// double (so a logit of -1e9, a masked action, has probability exactly 0 and adds nothing);
// logp_action [B] = logp[b, actions[b]] (skipped when empty); entropy [B] = -sum_k p_k logp_k
// (skipped when empty).
void categorical_forward(TensorView logp, TensorView logp_action, TensorView entropy,
                         TensorView logits, std::span<const int32_t> actions);
// dlogits += dlogp_action[b] (e_a - p) - dentropy[b] p (logp + H), in double per element;
// either upstream gradient may be empty.
void categorical_backward(TensorView dlogits, TensorView dlogp_action, TensorView dentropy,
                          TensorView logp, std::span<const int32_t> actions);
// Draws from one row of log-probabilities by the inverse CDF of one uniform u in [0, 1); an
// entry of probability 0 is never drawn. The Rng form draws u itself.
int32_t categorical_sample(const float* logp, int64_t num_actions, double u);
int32_t categorical_sample(const float* logp, int64_t num_actions, Rng& rng);
// First index of the largest value (of logits or log-probabilities).
int32_t categorical_argmax(const float* values, int64_t num_actions);

}  // namespace vlmhrl::model
