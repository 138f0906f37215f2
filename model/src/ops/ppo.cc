// Per-sample PPO clipped policy and value losses and their derivatives (docs/design/skill-ppo.md
// §2.6, docs/design/backward.md §5.17).
#include "vlmhrl/model/ops/ppo.h"

#include <algorithm>
#include <cmath>

namespace vlmhrl::model {

namespace {
int64_t check_vec(const char* op, std::initializer_list<std::pair<const char*, TensorView>> vs) {
  int64_t n = -1;
  for (const auto& [name, v] : vs) {
    check_present(op, name, v);
    if (n < 0) n = v.numel();
    check_numel(op, name, v, n);
  }
  return n;
}
}  // namespace

void ppo_policy_loss_forward(TensorView loss, TensorView logp, TensorView logp_old, TensorView adv,
                             float clip_eps) {
  const int64_t n =
      check_vec("ppo_policy_loss_forward",
                {{"loss", loss}, {"logp", logp}, {"logp_old", logp_old}, {"adv", adv}});
  for (int64_t i = 0; i < n; ++i) {
    const float ratio = std::exp(logp.data[i] - logp_old.data[i]);
    const float a = adv.data[i];
    const float clipped = std::clamp(ratio, 1.0f - clip_eps, 1.0f + clip_eps);
    loss.data[i] = -std::min(ratio * a, clipped * a);
  }
}

void ppo_policy_loss_backward(TensorView dlogp, TensorView dloss, TensorView logp,
                              TensorView logp_old, TensorView adv, float clip_eps) {
  if (dlogp.empty()) return;
  const int64_t n = check_vec(
      "ppo_policy_loss_backward",
      {{"dlogp", dlogp}, {"dloss", dloss}, {"logp", logp}, {"logp_old", logp_old}, {"adv", adv}});
  for (int64_t i = 0; i < n; ++i) {
    const float ratio = std::exp(logp.data[i] - logp_old.data[i]);
    const float a = adv.data[i];
    const bool clipped =
        (a > 0.0f && ratio > 1.0f + clip_eps) || (a < 0.0f && ratio < 1.0f - clip_eps);
    if (!clipped) dlogp.data[i] += dloss.data[i] * (-a * ratio);
  }
}

void ppo_value_loss_forward(TensorView loss, TensorView value, TensorView value_old, TensorView ret,
                            float clip_eps) {
  const int64_t n =
      check_vec("ppo_value_loss_forward",
                {{"loss", loss}, {"value", value}, {"value_old", value_old}, {"ret", ret}});
  for (int64_t i = 0; i < n; ++i) {
    const float v = value.data[i], vo = value_old.data[i], r = ret.data[i];
    const float vc = vo + std::clamp(v - vo, -clip_eps, clip_eps);
    loss.data[i] = std::max((v - r) * (v - r), (vc - r) * (vc - r));
  }
}

void ppo_value_loss_backward(TensorView dvalue, TensorView dloss, TensorView value,
                             TensorView value_old, TensorView ret, float clip_eps) {
  if (dvalue.empty()) return;
  const int64_t n = check_vec("ppo_value_loss_backward", {{"dvalue", dvalue},
                                                          {"dloss", dloss},
                                                          {"value", value},
                                                          {"value_old", value_old},
                                                          {"ret", ret}});
  for (int64_t i = 0; i < n; ++i) {
    const float v = value.data[i], vo = value_old.data[i], r = ret.data[i];
    const float vc = vo + std::clamp(v - vo, -clip_eps, clip_eps);
    if ((v - r) * (v - r) >= (vc - r) * (vc - r)) dvalue.data[i] += dloss.data[i] * 2.0f * (v - r);
  }
}

}  // namespace vlmhrl::model
