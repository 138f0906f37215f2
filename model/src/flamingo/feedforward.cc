// FeedForward (docs/design/flamingo.md §3.1): FF(x) = W2 GELU_erf(W1 LN(x)), bias-free Linears.
#include "common.h"

namespace vlmhrl::model::flamingo {

void FeedForward::register_params(ParamStore& store, const std::string& prefix, int64_t d,
                                  int mult) {
  s_ = &store;
  d_ = d;
  hidden_ = d * mult;
  ln_ = detail::add_layernorm(store, prefix + ".norm", d);
  w1_ = store.add(prefix + ".w1.weight", {hidden_, d});
  w2_ = store.add(prefix + ".w2.weight", {d, hidden_});
}

void FeedForward::init(Rng& rng) {
  detail::init_layernorm(*s_, ln_);
  detail::init_linear(*s_, w1_, rng);
  detail::init_linear(*s_, w2_, rng);
}

TensorView FeedForward::forward(Pass& p, TensorView x, Arena& arena) const {
  const int64_t R = x.rows();
  check_arg(x.cols() == d_, "flamingo feedforward",
            "x must have " + std::to_string(d_) + " columns, got " + x.str());
  p.x = x;
  p.ln = arena.alloc({R, d_});
  p.mean = arena.alloc({R});
  p.rstd = arena.alloc({R});
  layernorm_forward(p.ln, p.mean, p.rstd, x.reshape({R, d_}), s_->value(ln_.w), s_->value(ln_.b));
  p.h = arena.alloc({R, hidden_});
  linear_forward(p.h, p.ln, s_->value(w1_), {});
  p.g = arena.alloc({R, hidden_});
  p.erf = arena.alloc({R, hidden_});
  gelu_forward(p.g, p.h, GeluKind::kErf, p.erf);
  TensorView out = arena.alloc({R, d_});
  linear_forward(out, p.g, s_->value(w2_), {});
  return out;
}

void FeedForward::backward(const Pass& p, TensorView dout, TensorView dx, Arena& arena) const {
  const int64_t R = p.ln.rows();
  // dg and dh [R, hidden] are the largest gradients of a resampler step: written, not zeroed
  // and accumulated, and dh overwrites dg in place.
  TensorView dg = arena.alloc({R, hidden_});
  linear_backward_input_set(dg, dout.reshape({R, d_}), s_->value(w2_));
  linear_backward({}, s_->grad(w2_), {}, dout.reshape({R, d_}), p.g, s_->value(w2_));
  TensorView dh = dg;
  gelu_backward_set(dh, dg, p.h, GeluKind::kErf, p.erf);
  TensorView dln = arena.alloc_zero({R, d_});
  linear_backward(dln, s_->grad(w1_), {}, dh, p.ln, s_->value(w1_));
  layernorm_backward(dx.empty() ? TensorView{} : dx.reshape({R, d_}), s_->grad(ln_.w),
                     s_->grad(ln_.b), dln, p.x.reshape({R, d_}), s_->value(ln_.w), p.mean, p.rstd);
}

}  // namespace vlmhrl::model::flamingo
