// Masked cross-attention text -> media (docs/design/flamingo.md §3.3, docs/design/backward.md §5.6)
// and the gated block (docs/design/flamingo.md §3.4, docs/design/backward.md §5.11).
#include <cmath>
#include <stdexcept>

#include "common.h"

namespace vlmhrl::model::flamingo {

void media_key_ranges_from(std::span<const uint8_t> media_locations, int64_t tau0,
                           int64_t num_media, int64_t latents_per_media, MediaMode mode,
                           std::vector<int32_t>& key_begin, std::vector<int32_t>& key_end) {
  const size_t T = media_locations.size();
  key_begin.resize(T);
  key_end.resize(T);
  int64_t tau = tau0;
  for (size_t t = 0; t < T; ++t) {
    if (media_locations[t]) ++tau;
    if (tau > num_media)
      throw std::invalid_argument("flamingo media mask: token " + std::to_string(t) + " has seen " +
                                  std::to_string(tau) + " images but only " +
                                  std::to_string(num_media) + " were given");
    if (tau == 0) {
      key_begin[t] = key_end[t] = 0;  // text before the first image attends to nothing
    } else {
      key_end[t] = static_cast<int32_t>(tau * latents_per_media);
      key_begin[t] = mode == MediaMode::kOnlyImmediate
                         ? static_cast<int32_t>((tau - 1) * latents_per_media)
                         : 0;
    }
  }
}

// ---- MaskedCrossAttention ------------------------------------------------------------------

void MaskedCrossAttention::register_params(ParamStore& store, const std::string& prefix, int64_t d,
                                           int heads, int dim_head) {
  s_ = &store;
  d_ = d;
  heads_ = heads;
  inner_ = static_cast<int64_t>(heads) * dim_head;
  norm_ = detail::add_layernorm(store, prefix + ".norm", d);
  to_q_ = store.add(prefix + ".to_q.weight", {inner_, d});
  to_kv_ = store.add(prefix + ".to_kv.weight", {2 * inner_, d});
  to_out_ = store.add(prefix + ".to_out.weight", {d, inner_});
}

void MaskedCrossAttention::init(Rng& rng) {
  detail::init_layernorm(*s_, norm_);
  detail::init_linear(*s_, to_q_, rng);
  detail::init_linear(*s_, to_kv_, rng);
  detail::init_linear(*s_, to_out_, rng);
}

void MaskedCrossAttention::media_kv(TensorView kv, TensorView media) const {
  linear_forward(kv, media, s_->value(to_kv_), {});
}

TensorView MaskedCrossAttention::forward(Pass& p, TensorView x, TensorView media,
                                         std::span<const int32_t> key_begin,
                                         std::span<const int32_t> key_end, Arena& arena) const {
  check_arg(x.ndim == 2 && x.dim(1) == d_, "flamingo cross-attention",
            "x must be [T," + std::to_string(d_) + "], got " + x.str());
  const int64_t T = x.dim(0);
  p.x = x;
  p.key_begin = key_begin;
  p.key_end = key_end;
  p.no_media = media.empty() || media.rows() == 0;
  if (p.no_media) {
    for (int64_t t = 0; t < T; ++t)
      check_arg(key_end[t] == 0, "flamingo cross-attention", "a token attends to missing media");
    return arena.alloc_zero({T, d_});
  }
  const int64_t Tk = media.rows();
  p.media = media.reshape({Tk, d_});
  p.ln = arena.alloc({T, d_});
  p.mean = arena.alloc({T});
  p.rstd = arena.alloc({T});
  layernorm_forward(p.ln, p.mean, p.rstd, x, s_->value(norm_.w), s_->value(norm_.b));
  p.q = arena.alloc({T, inner_});
  linear_forward(p.q, p.ln, s_->value(to_q_), {});
  p.kv = arena.alloc({Tk, 2 * inner_});
  media_kv(p.kv, p.media);
  p.att = arena.alloc({heads_, T, Tk});
  p.o = arena.alloc({T, inner_});
  cross_attention_forward(p.o, p.att, p.q, p.kv, heads_, key_begin, key_end);
  TensorView out = arena.alloc({T, d_});
  linear_forward(out, p.o, s_->value(to_out_), {});
  return out;
}

TensorView MaskedCrossAttention::forward_kv(TensorView x, TensorView kv,
                                            std::span<const int32_t> key_begin,
                                            std::span<const int32_t> key_end, Arena& arena) const {
  const int64_t T = x.dim(0);
  if (kv.empty() || kv.rows() == 0) return arena.alloc_zero({T, d_});
  const int64_t Tk = kv.rows();
  TensorView ln = arena.alloc({T, d_}), mean = arena.alloc({T}), rstd = arena.alloc({T});
  layernorm_forward(ln, mean, rstd, x, s_->value(norm_.w), s_->value(norm_.b));
  TensorView q = arena.alloc({T, inner_});
  linear_forward(q, ln, s_->value(to_q_), {});
  TensorView att = arena.alloc({heads_, T, Tk});
  TensorView o = arena.alloc({T, inner_});
  cross_attention_forward(o, att, q, kv, heads_, key_begin, key_end);
  TensorView out = arena.alloc({T, d_});
  linear_forward(out, o, s_->value(to_out_), {});
  return out;
}

void MaskedCrossAttention::backward(const Pass& p, TensorView dout, TensorView dx,
                                    TensorView dmedia, Arena& arena) const {
  if (p.no_media) return;
  const int64_t T = p.x.dim(0), Tk = p.media.dim(0);
  TensorView dO = arena.alloc_zero({T, inner_});
  linear_backward(dO, s_->grad(to_out_), {}, dout, p.o, s_->value(to_out_));
  TensorView dq = arena.alloc_zero({T, inner_});
  TensorView dkv = arena.alloc_zero({Tk, 2 * inner_});
  cross_attention_backward(dq, dkv, dO, p.q, p.kv, p.att, heads_, p.key_begin, p.key_end);
  linear_backward(dmedia.empty() ? TensorView{} : dmedia.reshape({Tk, d_}), s_->grad(to_kv_), {},
                  dkv, p.media, s_->value(to_kv_));
  TensorView dln = arena.alloc_zero({T, d_});
  linear_backward(dln, s_->grad(to_q_), {}, dq, p.ln, s_->value(to_q_));
  layernorm_backward(dx, s_->grad(norm_.w), s_->grad(norm_.b), dln, p.x, s_->value(norm_.w), p.mean,
                     p.rstd);
}

// ---- GatedCrossAttentionBlock --------------------------------------------------------------

void GatedCrossAttentionBlock::register_params(ParamStore& store, const std::string& prefix,
                                               int64_t d, const FlamingoCrossAttnConfig& config) {
  s_ = &store;
  d_ = d;
  attn_.register_params(store, prefix + ".attn", d, config.heads, config.dim_head);
  attn_gate_ = store.add(prefix + ".attn_gate", {1});
  ff_.register_params(store, prefix + ".ff", d, config.ff_mult);
  ff_gate_ = store.add(prefix + ".ff_gate", {1});
}

void GatedCrossAttentionBlock::init(Rng& rng) {
  attn_.init(rng);
  ff_.init(rng);
  init_constant(s_->value(attn_gate_), 0.0f);
  init_constant(s_->value(ff_gate_), 0.0f);
}

TensorView GatedCrossAttentionBlock::forward(Pass& p, TensorView x, TensorView media,
                                             std::span<const int32_t> key_begin,
                                             std::span<const int32_t> key_end, Arena& arena) const {
  const int64_t T = x.dim(0);
  p.x = x;
  p.a = attn_.forward(p.attn, x, media, key_begin, key_end, arena);
  p.y = arena.alloc({T, d_});
  gated_residual_forward(p.y, x, p.a, s_->value(attn_gate_));
  p.f = ff_.forward(p.ff, p.y, arena);
  p.z = arena.alloc({T, d_});
  gated_residual_forward(p.z, p.y, p.f, s_->value(ff_gate_));
  return p.z;
}

TensorView GatedCrossAttentionBlock::forward_kv(TensorView x, TensorView kv,
                                                std::span<const int32_t> key_begin,
                                                std::span<const int32_t> key_end,
                                                Arena& arena) const {
  const int64_t T = x.dim(0);
  TensorView a = attn_.forward_kv(x, kv, key_begin, key_end, arena);
  TensorView y = arena.alloc({T, d_});
  gated_residual_forward(y, x, a, s_->value(attn_gate_));
  FeedForward::Pass fp;
  TensorView f = ff_.forward(fp, y, arena);
  TensorView z = arena.alloc({T, d_});
  gated_residual_forward(z, y, f, s_->value(ff_gate_));
  return z;
}

TensorView GatedCrossAttentionBlock::backward(const Pass& p, TensorView dz, TensorView dmedia,
                                              Arena& arena) const {
  const int64_t T = p.x.dim(0);
  // z = y + tanh(a_ff) f. With the gate exactly 0 no gradient reaches f: skip the FF backward
  // (its parameter gradients would be exactly 0).
  TensorView dy = arena.alloc_zero({T, d_});
  TensorView df = arena.alloc_zero({T, d_});
  gated_residual_backward(dy, df, s_->grad(ff_gate_), dz, p.f, s_->value(ff_gate_));
  if (std::tanh(s_->value(ff_gate_).data[0]) != 0.0f) ff_.backward(p.ff, df, dy, arena);
  TensorView dx = arena.alloc_zero({T, d_});
  TensorView da = arena.alloc_zero({T, d_});
  gated_residual_backward(dx, da, s_->grad(attn_gate_), dy, p.a, s_->value(attn_gate_));
  if (std::tanh(s_->value(attn_gate_).data[0]) != 0.0f)
    attn_.backward(p.attn, da, dx, dmedia, arena);
  return dx;
}

}  // namespace vlmhrl::model::flamingo
