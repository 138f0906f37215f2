// Perceiver Resampler (docs/design/flamingo.md §3.2) and its backward (docs/design/backward.md
// §5.7). Images are a batch axis: the attention of image i's latents reads only image i's 49 tokens
// and its own latents.
#include <stdexcept>

#include "common.h"

namespace vlmhrl::model::flamingo {

void PerceiverResampler::register_params(ParamStore& store, const std::string& prefix, int64_t d,
                                         const FlamingoResamplerConfig& config) {
  s_ = &store;
  d_ = d;
  cfg_ = config;
  inner_ = static_cast<int64_t>(config.heads) * config.dim_head;
  latents_ = store.add(prefix + ".latents", {config.num_latents, d});
  media_pos_ = store.add(prefix + ".media_pos_emb", {config.num_media_embeds, 1, d});
  layers_.resize(config.depth);
  for (int i = 0; i < config.depth; ++i) {
    const std::string p = prefix + ".layers." + std::to_string(i);
    LayerIds& l = layers_[i];
    l.norm_media = detail::add_layernorm(store, p + ".attn.norm_media", d);
    l.norm_latents = detail::add_layernorm(store, p + ".attn.norm_latents", d);
    l.to_q = store.add(p + ".attn.to_q.weight", {inner_, d});
    l.to_kv = store.add(p + ".attn.to_kv.weight", {2 * inner_, d});
    l.to_out = store.add(p + ".attn.to_out.weight", {d, inner_});
    l.ff.register_params(store, p + ".ff", d, config.ff_mult);
  }
  norm_ = detail::add_layernorm(store, prefix + ".norm", d);
}

void PerceiverResampler::init(Rng& rng) {
  init_normal(s_->value(latents_), rng, 0.0f, 1.0f);
  init_normal(s_->value(media_pos_), rng, 0.0f, 1.0f);
  for (LayerIds& l : layers_) {
    detail::init_layernorm(*s_, l.norm_media);
    detail::init_layernorm(*s_, l.norm_latents);
    detail::init_linear(*s_, l.to_q, rng);
    detail::init_linear(*s_, l.to_kv, rng);
    detail::init_linear(*s_, l.to_out, rng);
    l.ff.init(rng);
  }
  detail::init_layernorm(*s_, norm_);
}

// PA(x, lat) = W_out attn(q = LN_l(lat) W_q, [k|v] = concat(LN_m(x), LN_l(lat)) W_kv).
TensorView PerceiverResampler::attn_forward(const LayerIds& l, AttnPass& a, TensorView x,
                                            TensorView lat, Arena& arena) const {
  const int64_t N = x.dim(0), n = x.dim(1), L = lat.dim(1), I = inner_;
  a.x = x;
  a.lat = lat;
  a.xn = arena.alloc({N, n, d_});
  a.xmean = arena.alloc({N * n});
  a.xrstd = arena.alloc({N * n});
  layernorm_forward(a.xn, a.xmean, a.xrstd, x, s_->value(l.norm_media.w),
                    s_->value(l.norm_media.b));
  a.ln = arena.alloc({N, L, d_});
  a.lmean = arena.alloc({N * L});
  a.lrstd = arena.alloc({N * L});
  layernorm_forward(a.ln, a.lmean, a.lrstd, lat, s_->value(l.norm_latents.w),
                    s_->value(l.norm_latents.b));
  a.q = arena.alloc({N, L, I});
  linear_forward(a.q, a.ln, s_->value(l.to_q), {});
  // kv_in [N, n+L, d]: image i's normalised tokens then its normalised latents.
  a.kvin = arena.alloc({N, n + L, d_});
  for (int64_t i = 0; i < N; ++i) {
    float* dst = a.kvin.data + i * (n + L) * d_;
    std::memcpy(dst, a.xn.data + i * n * d_, sizeof(float) * n * d_);
    std::memcpy(dst + n * d_, a.ln.data + i * L * d_, sizeof(float) * L * d_);
  }
  a.kv = arena.alloc({N, n + L, 2 * I});
  linear_forward(a.kv, a.kvin, s_->value(l.to_kv), {});
  a.att = arena.alloc({N, cfg_.heads, L, n + L});
  a.o = arena.alloc({N, L, I});
  cross_attention_forward(a.o, a.att, a.q, a.kv, cfg_.heads);
  TensorView out = arena.alloc({N, L, d_});
  linear_forward(out, a.o, s_->value(l.to_out), {});
  return out;
}

void PerceiverResampler::attn_backward(const LayerIds& l, const AttnPass& a, TensorView dout,
                                       TensorView dx, TensorView dlat, Arena& arena) const {
  const int64_t N = a.x.dim(0), n = a.x.dim(1), L = a.lat.dim(1), I = inner_;
  // Gradients that a product fills from scratch are written (no memset, no read of zeros).
  TensorView dO = arena.alloc({N, L, I});
  linear_backward_input_set(dO, dout, s_->value(l.to_out));
  linear_backward({}, s_->grad(l.to_out), {}, dout, a.o, s_->value(l.to_out));
  TensorView dq = arena.alloc_zero({N, L, I});
  TensorView dkv = arena.alloc_zero({N, n + L, 2 * I});
  cross_attention_backward(dq, dkv, dO, a.q, a.kv, a.att, cfg_.heads);
  TensorView dkvin = arena.alloc({N, n + L, d_});
  linear_backward_input_set(dkvin, dkv, s_->value(l.to_kv));
  linear_backward({}, s_->grad(l.to_kv), {}, dkv, a.kvin, s_->value(l.to_kv));
  TensorView dln = arena.alloc({N, L, d_});
  linear_backward_input_set(dln, dq, s_->value(l.to_q));
  linear_backward({}, s_->grad(l.to_q), {}, dq, a.ln, s_->value(l.to_q));
  // Split d(kv_in): media rows to d(LN_m(x)), latent rows added to d(LN_l(lat)).
  TensorView dxn = arena.alloc({N, n, d_});
  for (int64_t i = 0; i < N; ++i) {
    const float* src = dkvin.data + i * (n + L) * d_;
    std::memcpy(dxn.data + i * n * d_, src, sizeof(float) * n * d_);
    float* dl = dln.data + i * L * d_;
    const float* sl = src + n * d_;
    for (int64_t k = 0; k < L * d_; ++k) dl[k] += sl[k];
  }
  layernorm_backward(dlat, s_->grad(l.norm_latents.w), s_->grad(l.norm_latents.b), dln, a.lat,
                     s_->value(l.norm_latents.w), a.lmean, a.lrstd);
  layernorm_backward(dx, s_->grad(l.norm_media.w), s_->grad(l.norm_media.b), dxn, a.x,
                     s_->value(l.norm_media.w), a.xmean, a.xrstd);
}

TensorView PerceiverResampler::forward(Pass& p, TensorView tokens,
                                       std::span<const int32_t> media_index, Arena& arena) const {
  check_arg(tokens.ndim == 3 && tokens.dim(2) == d_, "flamingo resampler",
            "tokens must be [N,n," + std::to_string(d_) + "], got " + tokens.str());
  const int64_t N = tokens.dim(0), n = tokens.dim(1), L = cfg_.num_latents;
  if (static_cast<int64_t>(media_index.size()) != N)
    throw std::invalid_argument("flamingo resampler: " + std::to_string(media_index.size()) +
                                " media indices for " + std::to_string(N) + " images");
  for (const int32_t m : media_index)
    if (m < 0 || m >= cfg_.num_media_embeds)
      throw std::invalid_argument(
          "flamingo resampler: media index " + std::to_string(m) +
          " outside [0, num_media_embeds=" + std::to_string(cfg_.num_media_embeds) +
          "): the history has more images than the model supports");
  p.N = N;
  p.media_index.assign(media_index.begin(), media_index.end());
  p.xpos = arena.alloc({N, n, d_});
  const float* pos = s_->value(media_pos_).data;
  for (int64_t i = 0; i < N; ++i) {
    const float* e = pos + static_cast<int64_t>(media_index[i]) * d_;
    for (int64_t t = 0; t < n; ++t) {
      const float* src = tokens.data + (i * n + t) * d_;
      float* dst = p.xpos.data + (i * n + t) * d_;
      for (int64_t c = 0; c < d_; ++c) dst[c] = src[c] + e[c];
    }
  }
  TensorView lat = arena.alloc({N, L, d_});
  for (int64_t i = 0; i < N; ++i)
    std::memcpy(lat.data + i * L * d_, s_->value(latents_).data, sizeof(float) * L * d_);
  p.layers.resize(layers_.size());
  for (size_t k = 0; k < layers_.size(); ++k) {
    Layer& pl = p.layers[k];
    TensorView a = attn_forward(layers_[k], pl.attn, p.xpos, lat, arena);
    residual_forward(a, a, lat);  // lat1 = PA + lat
    TensorView f = layers_[k].ff.forward(pl.ff, a, arena);
    TensorView lat2 = f.reshape({N, L, d_});
    residual_forward(lat2, lat2, a);  // lat2 = FF(lat1) + lat1
    lat = lat2;
  }
  p.lat_final = lat;
  p.fmean = arena.alloc({N * L});
  p.frstd = arena.alloc({N * L});
  p.out = arena.alloc({N, L, d_});
  layernorm_forward(p.out, p.fmean, p.frstd, lat, s_->value(norm_.w), s_->value(norm_.b));
  return p.out;
}

void PerceiverResampler::backward(const Pass& p, TensorView dout, TensorView dtokens,
                                  Arena& arena) const {
  const int64_t N = p.N, n = p.xpos.dim(1), L = cfg_.num_latents;
  check_shape("flamingo resampler backward", "dout", dout, {N, L, d_});
  TensorView dlat = arena.alloc_zero({N, L, d_});
  layernorm_backward(dlat, s_->grad(norm_.w), s_->grad(norm_.b), dout, p.lat_final,
                     s_->value(norm_.w), p.fmean, p.frstd);
  TensorView dx = arena.alloc_zero({N, n, d_});
  for (size_t k = layers_.size(); k-- > 0;) {
    const Layer& pl = p.layers[k];
    // lat2 = lat1 + FF(lat1)
    TensorView dlat1 = detail::copy_of(dlat, arena);
    layers_[k].ff.backward(pl.ff, dlat, dlat1, arena);
    // lat1 = lat0 + PA(x, lat0)
    TensorView dlat0 = detail::copy_of(dlat1, arena);
    attn_backward(layers_[k], pl.attn, dlat1, dx, dlat0, arena);
    dlat = dlat0;
  }
  TensorView dlatents = s_->grad(latents_);
  if (!dlatents.empty())
    for (int64_t i = 0; i < N; ++i) {
      const float* src = dlat.data + i * L * d_;
      for (int64_t k = 0; k < L * d_; ++k) dlatents.data[k] += src[k];
    }
  TensorView dpos = s_->grad(media_pos_);
  if (!dpos.empty())
    for (int64_t i = 0; i < N; ++i) {
      float* e = dpos.data + static_cast<int64_t>(p.media_index[i]) * d_;
      for (int64_t t = 0; t < n; ++t) {
        const float* src = dx.data + (i * n + t) * d_;
        for (int64_t c = 0; c < d_; ++c) e[c] += src[c];
      }
    }
  if (!dtokens.empty()) residual_backward(dtokens, {}, dx);
}

}  // namespace vlmhrl::model::flamingo
