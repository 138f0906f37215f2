// The Flamingo building blocks (docs/design/flamingo.md §3.1-§3.7, backward in
// docs/design/backward.md §5.6, §5.7, §5.11): FeedForward, PerceiverResampler,
// MaskedCrossAttention, GatedCrossAttentionBlock, the vision encoder (symbolic BOW trunk or RGB
// patch stem) and the actor/critic heads.
//
// Every module registers its parameters in a shared ParamStore under a name prefix, then, once
// the store is finalized, runs forward passes that keep their caches in a Pass struct (views
// into the caller's Arena, valid until the arena is reset) and backward passes that ADD into
// the gradient of their inputs and into the parameter gradients (ParamStore::grad: a frozen
// parameter's gradient is skipped). Linears are nn.Linear layout [out, in], bias-free unless
// stated. Shapes: d model width, n = 49 tokens per image, L latents, I = heads * dim_head.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <vector>

#include "vlmhrl/model/arena.h"
#include "vlmhrl/model/flamingo/config.h"
#include "vlmhrl/model/params.h"
#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model::flamingo {

struct LayerNormIds {
  ParamStore::Id w = -1, b = -1;
};

// FF(x) = W2 GELU_erf(W1 LN(x)) (docs/design/flamingo.md §3.1). x [R,d] -> [R,d].
class FeedForward {
 public:
  void register_params(ParamStore& store, const std::string& prefix, int64_t d, int mult);
  void init(Rng& rng);  // LN 1/0, Linears U(+-1/sqrt(fan_in))
  struct Pass {
    TensorView x, ln, mean, rstd, h, g, erf;  // erf: the GELU's erf(h / sqrt 2), for backward
  };
  TensorView forward(Pass& p, TensorView x, Arena& arena) const;
  // dx += d(FF)/dx^T dout.
  void backward(const Pass& p, TensorView dout, TensorView dx, Arena& arena) const;

 private:
  ParamStore* s_ = nullptr;
  int64_t d_ = 0, hidden_ = 0;
  LayerNormIds ln_;
  ParamStore::Id w1_ = -1, w2_ = -1;
};

// Perceiver Resampler (docs/design/flamingo.md §3.2, docs/design/backward.md §5.7). Each image is
// resampled on its own: tokens [N,n,d] of N images, each with its index m in its episode
// (media_pos_emb[m]), give latents [N,L,d]; image i's latents depend only on its tokens and its m.
class PerceiverResampler {
 public:
  void register_params(ParamStore& store, const std::string& prefix, int64_t d,
                       const FlamingoResamplerConfig& config);
  void init(Rng& rng);  // latents, media_pos_emb N(0,1); LN 1/0; Linears U(+-1/sqrt(fan_in))
  struct AttnPass {
    TensorView x, xn, xmean, xrstd;    // x: the layer's media input [N,n,d] (shared)
    TensorView lat, ln, lmean, lrstd;  // latents in [N,L,d]
    TensorView q, kvin, kv, att, o;    // [N,L,I], [N,n+L,d], [N,n+L,2I], [N,H,L,n+L], [N,L,I]
  };
  struct Layer {
    AttnPass attn;
    FeedForward::Pass ff;
  };
  struct Pass {
    int64_t N = 0;
    std::vector<int32_t> media_index;
    TensorView xpos;  // tokens + media_pos_emb [N,n,d]
    std::vector<Layer> layers;
    TensorView lat_final, fmean, frstd;  // input of the final LN and its cache
    TensorView out;                      // [N,L,d]
  };
  // Throws std::invalid_argument when some media_index is outside [0, num_media_embeds).
  TensorView forward(Pass& p, TensorView tokens, std::span<const int32_t> media_index,
                     Arena& arena) const;
  // dtokens [N,n,d] += ... (may be empty when the vision encoder needs no gradient).
  void backward(const Pass& p, TensorView dout, TensorView dtokens, Arena& arena) const;
  int64_t num_latents() const { return cfg_.num_latents; }

 private:
  struct LayerIds {
    LayerNormIds norm_media, norm_latents;
    ParamStore::Id to_q = -1, to_kv = -1, to_out = -1;
    FeedForward ff;
  };
  TensorView attn_forward(const LayerIds& l, AttnPass& a, TensorView x, TensorView lat,
                          Arena& arena) const;
  void attn_backward(const LayerIds& l, const AttnPass& a, TensorView dout, TensorView dx,
                     TensorView dlat, Arena& arena) const;
  ParamStore* s_ = nullptr;
  int64_t d_ = 0, inner_ = 0;
  FlamingoResamplerConfig cfg_;
  ParamStore::Id latents_ = -1, media_pos_ = -1;
  std::vector<LayerIds> layers_;
  LayerNormIds norm_;
};

// Allowed key ranges of the media mask (docs/design/flamingo.md §3.3) for T tokens whose running
// media count starts at tau0 (the media seen before the first of these tokens): tau_t = tau0 +
// inclusive count of flags up to t. All-previous mode: keys [0, tau_t L); only-immediate: keys
// [(tau_t-1) L, tau_t L); tau_t = 0: the empty range (the row is zeroed after the softmax, in
// both modes). Throws if some tau_t exceeds num_media.
void media_key_ranges_from(std::span<const uint8_t> media_locations, int64_t tau0,
                           int64_t num_media, int64_t latents_per_media, MediaMode mode,
                           std::vector<int32_t>& key_begin, std::vector<int32_t>& key_end);

// Masked cross-attention text -> media latents (docs/design/flamingo.md §3.3,
// docs/design/backward.md §5.6). Text x [T,d] is LayerNormed, media [M*L,d] are not.
class MaskedCrossAttention {
 public:
  void register_params(ParamStore& store, const std::string& prefix, int64_t d, int heads,
                       int dim_head);
  void init(Rng& rng);
  struct Pass {
    TensorView x, ln, mean, rstd, q, media, kv, att, o;
    std::span<const int32_t> key_begin, key_end;
    bool no_media = false;  // M = 0: the output is 0
  };
  // kv [Tk,2I] = media W_kv^T (the per-media keys/values; cacheable per image).
  void media_kv(TensorView kv, TensorView media) const;
  // out [T,d]; ranges: T entries (see media_key_ranges_from) into media's M*L keys.
  TensorView forward(Pass& p, TensorView x, TensorView media, std::span<const int32_t> key_begin,
                     std::span<const int32_t> key_end, Arena& arena) const;
  // Same with precomputed keys/values kv [M*L,2I] (incremental inference; no backward).
  TensorView forward_kv(TensorView x, TensorView kv, std::span<const int32_t> key_begin,
                        std::span<const int32_t> key_end, Arena& arena) const;
  // dx [T,d] += ...; dmedia [M*L,d] += ... (either may be empty).
  void backward(const Pass& p, TensorView dout, TensorView dx, TensorView dmedia,
                Arena& arena) const;
  int64_t inner() const { return inner_; }

 private:
  ParamStore* s_ = nullptr;
  int64_t d_ = 0, inner_ = 0;
  int heads_ = 0;
  LayerNormIds norm_;
  ParamStore::Id to_q_ = -1, to_kv_ = -1, to_out_ = -1;
};

// y = x + tanh(a_attn) XAttn(x, media); z = y + tanh(a_ff) FF(y)  (docs/design/flamingo.md §3.4,
// docs/design/backward.md §5.11). Both gates start at 0, so the block starts as the identity.
class GatedCrossAttentionBlock {
 public:
  void register_params(ParamStore& store, const std::string& prefix, int64_t d,
                       const FlamingoCrossAttnConfig& config);
  void init(Rng& rng);  // gates 0
  struct Pass {
    MaskedCrossAttention::Pass attn;
    FeedForward::Pass ff;
    TensorView x, a, y, f, z;
  };
  TensorView forward(Pass& p, TensorView x, TensorView media, std::span<const int32_t> key_begin,
                     std::span<const int32_t> key_end, Arena& arena) const;
  TensorView forward_kv(TensorView x, TensorView kv, std::span<const int32_t> key_begin,
                        std::span<const int32_t> key_end, Arena& arena) const;
  // Returns a fresh dx [T,d]; dmedia += (may be empty).
  TensorView backward(const Pass& p, TensorView dz, TensorView dmedia, Arena& arena) const;
  const MaskedCrossAttention& attn() const { return attn_; }
  ParamStore::Id attn_gate() const { return attn_gate_; }
  ParamStore::Id ff_gate() const { return ff_gate_; }

 private:
  ParamStore* s_ = nullptr;
  int64_t d_ = 0;
  MaskedCrossAttention attn_;
  FeedForward ff_;
  ParamStore::Id attn_gate_ = -1, ff_gate_ = -1;
};

// Vision encoder (docs/design/flamingo.md §3.6): N images -> tokens [N,49,d], token index i*7+j.
// Symbolic: images [N,7,7,3] uint8 (axis 0 = view x i, axis 1 = view y j, channels object,
// colour, state); BOW embedding [3*max_value, W] summed over the channels.
// RGB: images [N,S,S,3] uint8 (row-major: row, column, RGB), S = 7P; each of the 7x7 patches
// of P x P pixels (scaled to [0,1]) goes through a Linear P*P*3 -> W with bias (a stride-P
// P x P convolution), token index = patch row * 7 + patch column.
// Then the shared trunk: two (Conv3x3 W->W with bias, BatchNorm2d, ReLU); tokens; and a
// bias-free Linear W -> d when W != d.
class VisionEncoder {
 public:
  void register_params(ParamStore& store, const std::string& prefix, int64_t d,
                       const FlamingoVisionConfig& config);
  void init(Rng& rng);  // PyTorch defaults; BN running stats 0 / 1
  struct Pass {
    int64_t N = 0;
    bool batch_stats = false;
    std::vector<uint8_t> symbols;           // symbolic: the images' bytes [N*147]
    TensorView patches;                     // RGB: [N*49, P*P*3]
    TensorView stem;                        // [N,7,7,W] (trunk input, channel-last)
    TensorView c1, bn1_mean, bn1_rstd, r1;  // conv1 out, BN cache, ReLU out (conv2's input)
    TensorView c2, bn2_mean, bn2_rstd, r2;  // r2 [N,7,7,W] is the W-wide tokens
    TensorView out;                         // [N,49,d]
  };
  // images: N * image_bytes. batch_stats: normalise with the batch statistics (else the
  // running statistics). update_running_stats: after the forward, move the running statistics
  // toward this batch's statistics (momentum), in either mode. Without it the call only reads
  // the encoder, so concurrent calls (each with its own pass and arena) are safe; with it the
  // running statistics change (a training pass: do not run it concurrently with others).
  TensorView forward(Pass& p, std::span<const uint8_t> images, int64_t N, bool batch_stats,
                     bool update_running_stats, Arena& arena) const;
  void backward(const Pass& p, TensorView dout, Arena& arena) const;
  int64_t image_bytes() const;
  // BatchNorm running statistics of layer k (0, 1): [W] each. Not parameters; saved with them.
  TensorView running_mean(int k) const { return TensorView(run_mean_[k].data(), {cfg_.width}); }
  TensorView running_var(int k) const { return TensorView(run_var_[k].data(), {cfg_.width}); }
  // Running statistics of a training batch split over processes (ops/batchnorm.h): a pass run
  // without update_running_stats contributes its conv outputs' per-channel sums (sums, sq:
  // [2W], layer k at k*W; a pass with N = 0 adds nothing); rows(p) = its values per channel.
  void running_stats_sums(const Pass& p, std::span<double> sums) const;
  void running_stats_sq_dev(const Pass& p, std::span<const double> mean,
                            std::span<double> sq) const;
  static int64_t running_stats_rows(const Pass& p) { return p.N * 49; }
  void update_running_stats(std::span<const double> mean, std::span<const double> sq,
                            int64_t rows) const;

 private:
  struct ConvBn {
    ParamStore::Id conv_w = -1, conv_b = -1, bn_w = -1, bn_b = -1;
  };
  ParamStore* s_ = nullptr;
  int64_t d_ = 0;
  FlamingoVisionConfig cfg_;
  ParamStore::Id bow_ = -1, patch_w_ = -1, patch_b_ = -1, proj_ = -1;
  ConvBn layer_[2];
  // Statistics, not parameters: updated by training forwards (update_running_stats).
  mutable FloatBuffer run_mean_[2], run_var_[2];
  // The Winograd transform of conv k's weight (ops/winograd.h) with the weight it was made
  // from. The weights change in many places (optimizer steps, loads, tests), so instead of
  // being told, the encoder compares the weight with that copy at each forward (a fraction of
  // the convolution's cost) and remakes the transform when they differ. Shared by concurrent
  // forwards; a forward keeps the snapshot it took.
  struct ConvTransform {
    std::vector<float> weight;  // [W,W,3,3]
    // Its Winograd transforms [P,W,W] by WinogradTile, for the tiles this width uses
    // (network_winograd_tile: one image's and a batch's); the others are empty.
    std::vector<float> u[2];
  };
  struct TransformCache {
    std::mutex mu;
    std::shared_ptr<const ConvTransform> conv[2];
  };
  std::unique_ptr<TransformCache> transforms_ = std::make_unique<TransformCache>();
  std::shared_ptr<const ConvTransform> conv_transform(int k) const;
};

// Actor Linear(d,h)-tanh-Linear(h,A) and critic Linear(d,h)-tanh-Linear(h,1), with biases,
// BabyAI init (unit-norm rows, zero bias; docs/design/skill-network.md §1.5,
// docs/design/flamingo.md §3.7). x [K,d].
class ActorCriticHeads {
 public:
  void register_params(ParamStore& store, const std::string& prefix, int64_t d,
                       const FlamingoHeadsConfig& config);
  void init(Rng& rng);
  struct Pass {
    TensorView x, ah, ch;      // input, tanh hidden of actor and critic [K,h]
    TensorView logits, value;  // [K,A], [K,1]
  };
  void forward(Pass& p, TensorView x, Arena& arena) const;
  // dx [K,d] += ...; dlogits [K,A] and dvalue [K] (either may be empty).
  void backward(const Pass& p, TensorView dlogits, TensorView dvalue, TensorView dx,
                Arena& arena) const;

 private:
  ParamStore* s_ = nullptr;
  int64_t d_ = 0;
  FlamingoHeadsConfig cfg_;
  ParamStore::Id a1w_ = -1, a1b_ = -1, a2w_ = -1, a2b_ = -1;
  ParamStore::Id c1w_ = -1, c1b_ = -1, c2w_ = -1, c2b_ = -1;
};

// Masked categorical over logits [K,A]: masked actions (mask[a] == 0; an empty mask allows
// all) get the logit kMaskedLogit, so their probability is exactly 0 and they get no gradient.
inline constexpr float kMaskedLogit = -1e9f;
void apply_action_mask(TensorView logits, std::span<const uint8_t> mask);

}  // namespace vlmhrl::model::flamingo
