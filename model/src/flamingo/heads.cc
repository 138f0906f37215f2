// Actor and critic heads (docs/design/flamingo.md §3.7) and the masked categorical over subgoals
// (docs/design/backward.md §5.16).
#include <cmath>
#include <stdexcept>

#include "common.h"

namespace vlmhrl::model::flamingo {

void ActorCriticHeads::register_params(ParamStore& store, const std::string& prefix, int64_t d,
                                       const FlamingoHeadsConfig& config) {
  s_ = &store;
  d_ = d;
  cfg_ = config;
  const int64_t H = config.hidden, A = config.num_actions;
  a1w_ = store.add(prefix + "actor.0.weight", {H, d});
  a1b_ = store.add(prefix + "actor.0.bias", {H});
  a2w_ = store.add(prefix + "actor.2.weight", {A, H});
  a2b_ = store.add(prefix + "actor.2.bias", {A});
  c1w_ = store.add(prefix + "critic.0.weight", {H, d});
  c1b_ = store.add(prefix + "critic.0.bias", {H});
  c2w_ = store.add(prefix + "critic.2.weight", {1, H});
  c2b_ = store.add(prefix + "critic.2.bias", {1});
}

void ActorCriticHeads::init(Rng& rng) {
  for (const ParamStore::Id w : {a1w_, a2w_, c1w_, c2w_}) init_row_normalized(s_->value(w), rng);
  for (const ParamStore::Id b : {a1b_, a2b_, c1b_, c2b_}) init_constant(s_->value(b), 0.0f);
}

void ActorCriticHeads::forward(Pass& p, TensorView x, Arena& arena) const {
  check_arg(x.ndim == 2 && x.dim(1) == d_, "flamingo heads",
            "x must be [K," + std::to_string(d_) + "], got " + x.str());
  const int64_t K = x.dim(0), H = cfg_.hidden, A = cfg_.num_actions;
  p.x = x;
  p.ah = arena.alloc({K, H});
  linear_forward(p.ah, x, s_->value(a1w_), s_->value(a1b_));
  tanh_forward(p.ah, p.ah);
  p.logits = arena.alloc({K, A});
  linear_forward(p.logits, p.ah, s_->value(a2w_), s_->value(a2b_));
  p.ch = arena.alloc({K, H});
  linear_forward(p.ch, x, s_->value(c1w_), s_->value(c1b_));
  tanh_forward(p.ch, p.ch);
  p.value = arena.alloc({K, 1});
  linear_forward(p.value, p.ch, s_->value(c2w_), s_->value(c2b_));
}

void ActorCriticHeads::backward(const Pass& p, TensorView dlogits, TensorView dvalue, TensorView dx,
                                Arena& arena) const {
  const int64_t K = p.x.dim(0), H = cfg_.hidden;
  if (!dlogits.empty()) {
    TensorView dh = arena.alloc_zero({K, H});
    linear_backward(dh, s_->grad(a2w_), s_->grad(a2b_), dlogits.reshape({K, cfg_.num_actions}),
                    p.ah, s_->value(a2w_));
    TensorView dpre = arena.alloc_zero({K, H});
    tanh_backward(dpre, dh, p.ah);
    linear_backward(dx, s_->grad(a1w_), s_->grad(a1b_), dpre, p.x, s_->value(a1w_));
  }
  if (!dvalue.empty()) {
    TensorView dh = arena.alloc_zero({K, H});
    linear_backward(dh, s_->grad(c2w_), s_->grad(c2b_), dvalue.reshape({K, 1}), p.ch,
                    s_->value(c2w_));
    TensorView dpre = arena.alloc_zero({K, H});
    tanh_backward(dpre, dh, p.ch);
    linear_backward(dx, s_->grad(c1w_), s_->grad(c1b_), dpre, p.x, s_->value(c1w_));
  }
}

void apply_action_mask(TensorView logits, std::span<const uint8_t> mask) {
  if (mask.empty()) return;
  const int64_t K = logits.rows(), A = logits.cols();
  if (static_cast<int64_t>(mask.size()) != A)
    throw std::invalid_argument("flamingo action mask: " + std::to_string(mask.size()) +
                                " entries for " + std::to_string(A) + " actions");
  bool any = false;
  for (const uint8_t m : mask) any = any || m != 0;
  if (!any) throw std::invalid_argument("flamingo action mask: no action is allowed");
  for (int64_t k = 0; k < K; ++k)
    for (int64_t a = 0; a < A; ++a)
      if (!mask[a]) logits.data[k * A + a] = kMaskedLogit;
}

}  // namespace vlmhrl::model::flamingo
