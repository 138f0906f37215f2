// Per-sample PPO loss terms (docs/design/skill-ppo.md §2.6, docs/design/backward.md §5.17). Vectors
// of N samples; the caller does the averaging by passing dloss = weight per sample. See ops.h for
// the conventions.
#pragma once

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// loss[i] = -min(ratio A, clip(ratio, 1-eps, 1+eps) A), ratio = exp(logp - logp_old).
void ppo_policy_loss_forward(TensorView loss, TensorView logp, TensorView logp_old, TensorView adv,
                             float clip_eps);
// dlogp[i] += dloss[i] * (-A ratio), or 0 when the clipped branch is active.
void ppo_policy_loss_backward(TensorView dlogp, TensorView dloss, TensorView logp,
                              TensorView logp_old, TensorView adv, float clip_eps);
// loss[i] = max((V-R)^2, (vc-R)^2), vc = V_old + clip(V - V_old, -eps, eps).
void ppo_value_loss_forward(TensorView loss, TensorView value, TensorView value_old, TensorView ret,
                            float clip_eps);
// dvalue[i] += dloss[i] * 2 (V - R) when the unclipped term is the max, else 0.
void ppo_value_loss_backward(TensorView dvalue, TensorView dloss, TensorView value,
                             TensorView value_old, TensorView ret, float clip_eps);

}  // namespace vlmhrl::model
