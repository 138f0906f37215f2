// ACModel forward and backward: the engine's ops wired in the reference's order, each
// backward step next to the forward it inverts. Layout: images [B, 49, 128] (channel-last);
// GRU state [B, L, 128].
#include "vlmhrl/skills/acmodel.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <string>

#include "vlmhrl/model/ops.h"
#include "vlmhrl/model/rng.h"

namespace vlmhrl::skills {

namespace {

using model::TensorView;

constexpr int C = kChannels;
constexpr float kBnEps = 1e-5f;
constexpr float kBnMomentum = 0.1f;
// Transform points of the convolutions' Winograd tile for one observation.
constexpr int64_t kSinglePoints = model::winograd_points(model::network_winograd_tile(1, C));

template <class T>
void grow(std::vector<T>& v, size_t n) {
  if (v.size() < n) v.resize(n);
}
void zero(std::vector<float>& v, size_t n) {
  grow(v, n);
  std::memset(v.data(), 0, n * sizeof(float));
}
// Views of the caller's buffers in the shapes the ops check.
TensorView image(const float* p, int B) {
  return TensorView(const_cast<float*>(p), {B, 7, 7, C});
}
TensorView rows(const float* p, int64_t r, int64_t c) {
  return TensorView(const_cast<float*>(p), {r, c});
}
TensorView rows(std::vector<float>& v, int64_t r, int64_t c) {
  return rows(v.data(), r, c);
}
TensorView vec(std::vector<float>& v, int64_t n) {
  return TensorView(v.data(), {n});
}

// Row-normalised N(0,1) init of a [out, in] weight (docs/design/skill-network.md §1.5).
void init_linear(model::ParamStore& ps, model::ParamStore::Id w, model::ParamStore::Id b,
                 model::Rng& rng) {
  model::init_row_normalized(ps.value(w), rng);
  model::init_constant(ps.value(b), 0.0f);
}

}  // namespace

ACModel::ACModel(uint64_t seed) {
  using model::ParamStore;
  auto add_conv = [&](const std::string& n) {
    return ConvIds{params_.add(n + ".weight", {C, C, 3, 3}), params_.add(n + ".bias", {C})};
  };
  auto add_bn = [&](const std::string& n) {
    return BnIds{params_.add(n + ".weight", {C}), params_.add(n + ".bias", {C}),
                 buffers_.add(n + ".running_mean", {C}), buffers_.add(n + ".running_var", {C})};
  };
  auto add_lin = [&](const std::string& n, int64_t out, int64_t in) {
    return LinIds{params_.add(n + ".weight", {out, in}), params_.add(n + ".bias", {out})};
  };
  // Names follow the reference module tree, so checkpoints read like the PyTorch ones.
  bow_ = params_.add("image_conv.0.embedding.weight", {3 * kBowMaxValue, C});
  conv_[0] = add_conv("image_conv.1");
  bn_[0] = add_bn("image_conv.2");
  conv_[1] = add_conv("image_conv.4");
  bn_[1] = add_bn("image_conv.5");
  word_ = params_.add("word_embedding.weight", {kWordRows, C});
  gru_wih_ = params_.add("instr_rnn.weight_ih_l0", {3 * C, C});
  gru_whh_ = params_.add("instr_rnn.weight_hh_l0", {3 * C, C});
  gru_bih_ = params_.add("instr_rnn.bias_ih_l0", {3 * C});
  gru_bhh_ = params_.add("instr_rnn.bias_hh_l0", {3 * C});
  for (int k = 0; k < 2; ++k) {
    const std::string n = "controller_" + std::to_string(k);
    conv_[2 + 2 * k] = add_conv(n + ".conv1");
    bn_[2 + 2 * k] = add_bn(n + ".bn1");
    conv_[3 + 2 * k] = add_conv(n + ".conv2");
    bn_[3 + 2 * k] = add_bn(n + ".bn2");
    film_gamma_[k] = add_lin(n + ".weight", C, C);
    film_beta_[k] = add_lin(n + ".bias", C, C);
  }
  lstm_wih_ = params_.add("memory_rnn.weight_ih", {4 * C, C});
  lstm_whh_ = params_.add("memory_rnn.weight_hh", {4 * C, C});
  lstm_bih_ = params_.add("memory_rnn.bias_ih", {4 * C});
  lstm_bhh_ = params_.add("memory_rnn.bias_hh", {4 * C});
  actor0_ = add_lin("actor.0", kHeadHidden, C);
  actor2_ = add_lin("actor.2", kNumActions, kHeadHidden);
  critic0_ = add_lin("critic.0", kHeadHidden, C);
  critic2_ = add_lin("critic.2", 1, kHeadHidden);
  params_.finalize();
  buffers_.finalize();
  for (auto& u : winograd_single_) u.assign(static_cast<size_t>(kSinglePoints) * C * C, 0.0f);
  init(seed);
}

void ACModel::init(uint64_t seed) {
  model::Rng rng(seed);
  // Embeddings N(0,1); conv, GRU, LSTM PyTorch fan-in uniform; BN gamma 1, beta 0.
  model::init_normal(params_.value(bow_), rng, 0.0f, 1.0f);
  model::init_normal(params_.value(word_), rng, 0.0f, 1.0f);
  for (const auto& cv : conv_) {
    model::init_fan_in_uniform(params_.value(cv.w), rng, 9 * C);
    model::init_fan_in_uniform(params_.value(cv.b), rng, 9 * C);
  }
  for (const auto& bn : bn_) {
    model::init_constant(params_.value(bn.w), 1.0f);
    model::init_constant(params_.value(bn.b), 0.0f);
    model::init_constant(buffers_.value(bn.rm), 0.0f);
    model::init_constant(buffers_.value(bn.rv), 1.0f);
  }
  for (auto id :
       {gru_wih_, gru_whh_, gru_bih_, gru_bhh_, lstm_wih_, lstm_whh_, lstm_bih_, lstm_bhh_}) {
    model::init_fan_in_uniform(params_.value(id), rng, C);  // bound 1/sqrt(hidden)
  }
  for (int k = 0; k < 2; ++k) {
    init_linear(params_, film_gamma_[k].w, film_gamma_[k].b, rng);
    init_linear(params_, film_beta_[k].w, film_beta_[k].b, rng);
  }
  for (const auto& l : {actor0_, actor2_, critic0_, critic2_}) init_linear(params_, l.w, l.b, rng);
  params_changed();
}

void ACModel::copy_from(ACModel& other) {
  std::memcpy(params_.data(), other.params_.data(), params_.size() * sizeof(float));
  std::memcpy(buffers_.data(), other.buffers_.data(), buffers_.size() * sizeof(float));
  params_changed();
}

void ACModel::set_batch_conv_tile(model::WinogradTile tile) {
  batch_tile_ = tile;
  params_changed();
}

void ACModel::params_changed() {
  const int64_t points = batch_points();
  for (int k = 0; k < 6; ++k) {
    winograd_[k].resize(static_cast<size_t>(points) * C * C);
    model::winograd_3x3_weight(TensorView(winograd_[k].data(), {points, C, C}), P(conv_[k].w),
                               model::ConvLayout::kOIHW);
    model::winograd_3x3_weight(TensorView(winograd_single_[k].data(), {kSinglePoints, C, C}),
                               P(conv_[k].w), model::ConvLayout::kOIHW);
  }
  if (!winograd_grad_[0].empty()) make_input_grad_transforms();
}

void ACModel::make_input_grad_transforms() {
  const int64_t points = batch_points();
  for (int k = 0; k < 6; ++k) {
    winograd_grad_[k].resize(static_cast<size_t>(points) * C * C);
    model::winograd_3x3_weight_input_grad(TensorView(winograd_grad_[k].data(), {points, C, C}),
                                          P(conv_[k].w), model::ConvLayout::kOIHW);
  }
}

void ACModel::linear(const LinIds& l, const float* in, float* out, int64_t rows_n, int64_t out_dim,
                     int64_t in_dim) {
  model::linear_forward(rows(out, rows_n, out_dim), rows(in, rows_n, in_dim), P(l.w), P(l.b));
}
void ACModel::linear_back(const LinIds& l, float* din, const float* dout, const float* in,
                          int64_t rows_n, int64_t out_dim, int64_t in_dim) {
  model::linear_backward(din ? rows(din, rows_n, in_dim) : TensorView(), G(l.w), G(l.b),
                         rows(dout, rows_n, out_dim), rows(in, rows_n, in_dim), P(l.w));
}

// ---- Conv2d 3x3 (docs/design/backward.md §5.12) -------------------------------------------
// Forward and both gradients by Winograd F(4x4, 3x3) (3.1x fewer products on 7x7 maps; F(2x2)
// for one observation, ops/winograd.h), from the transformed weights params_changed() keeps;
// nothing is cached between forward and backward but the layers' inputs.
void ACModel::conv_forward(int k, const float* x, float* out, int B) {
  const TensorView u = B == 1 ? TensorView(winograd_single_[k].data(), {kSinglePoints, C, C})
                              : TensorView(winograd_[k].data(), {batch_points(), C, C});
  model::winograd_3x3_forward(image(out, B), image(x, B), u, P(conv_[k].b));
}
void ACModel::conv_backward(int k, const float* x, const float* dy, float* dx, int B) {
  model::winograd_3x3_weight_grad(G(conv_[k].w), G(conv_[k].b), image(x, B), image(dy, B),
                                  batch_tile_);
  if (dx) {
    if (winograd_grad_[k].empty()) make_input_grad_transforms();
    model::winograd_3x3_forward(image(dx, B), image(dy, B),
                                TensorView(winograd_grad_[k].data(), {batch_points(), C, C}),
                                TensorView(),
                                /*accumulate=*/true);
  }
}

// ---- BatchNorm2d (docs/design/skill-network.md §1.6, docs/design/backward.md §5.10) -------
void ACModel::bn_forward(int k, const float* x, float* out, int B, bool train, StepCache& cache) {
  const auto& n = bn_[k];
  if (train) {
    grow(cache.bn_mean[k], C);
    grow(cache.bn_rstd[k], C);
    model::batchnorm_forward_train(image(out, B), vec(cache.bn_mean[k], C),
                                   vec(cache.bn_rstd[k], C), Buf(n.rm), Buf(n.rv), image(x, B),
                                   P(n.w), P(n.b), kBnMomentum, kBnEps, across_);
  } else {
    model::batchnorm_forward_eval(image(out, B), image(x, B), P(n.w), P(n.b), Buf(n.rm), Buf(n.rv),
                                  kBnEps);
  }
}

void ACModel::bn_backward(int k, const float* x, const float* dy, float* dx, int B,
                          StepCache& cache) {
  const auto& n = bn_[k];
  if (cache.train) {
    model::batchnorm_backward_train(image(dx, B), G(n.w), G(n.b), image(dy, B), image(x, B), P(n.w),
                                    vec(cache.bn_mean[k], C), vec(cache.bn_rstd[k], C), across_);
  } else {
    model::batchnorm_backward_eval(image(dx, B), G(n.w), G(n.b), image(dy, B), image(x, B), P(n.w),
                                   Buf(n.rm), Buf(n.rv), kBnEps);
  }
}

// ---- Forward --------------------------------------------------------------------------
void ACModel::forward(const StepInput& in, StepCache& c, bool train) {
  const int B = in.batch;
  const int L = in.instr_max_len;
  if (B <= 0 || L <= 0 || !in.obs || !in.instr || !in.instr_len) {
    throw std::invalid_argument("ACModel::forward: batch " + std::to_string(B) +
                                " and instruction length " + std::to_string(L) +
                                " must be positive, obs/instr/instr_len present");
  }
  c.B = B;
  c.L = L;
  c.train = train;
  const size_t BI = static_cast<size_t>(B) * kCells * C;
  const size_t BC = static_cast<size_t>(B) * C;
  const int64_t BL = static_cast<int64_t>(B) * L;

  // 1. BOW embedding: x0[b, p, :] = sum_ch Emb[obs[b, p, ch] + 147 ch].
  c.obs.assign(in.obs, in.obs + static_cast<size_t>(B) * kObsBytes);
  grow(c.x0, BI);
  model::bow_embedding_forward(image(c.x0.data(), B), c.obs, P(bow_), kBowMaxValue);
  // 2-5. conv, BN, ReLU twice.
  grow(c.c1, BI), grow(c.a1, BI), grow(c.c2, BI), grow(c.a2, BI);
  conv_forward(0, c.x0.data(), c.c1.data(), B);
  bn_forward(0, c.c1.data(), c.a1.data(), B, train, c);
  model::relu_forward(image(c.a1.data(), B), image(c.a1.data(), B));
  conv_forward(1, c.a1.data(), c.c2.data(), B);
  bn_forward(1, c.c2.data(), c.a2.data(), B, train, c);
  model::relu_forward(image(c.a2.data(), B), image(c.a2.data(), B));

  // 6-8. Instruction: word embedding, GRU over the padded length, read at len-1.
  c.words.assign(in.instr, in.instr + BL);
  c.lens.assign(in.instr_len, in.instr_len + B);
  grow(c.wemb, BL * C), grow(c.gru_h, BL * C), grow(c.gru_gates, BL * 4 * C);
  model::embedding_forward(rows(c.wemb, BL, C), c.words, P(word_));
  const TensorView seq(c.gru_h.data(), {B, L, C});
  model::gru_forward(seq, TensorView(c.gru_gates.data(), {B, L, 4 * C}),
                     TensorView(c.wemb.data(), {B, L, C}), {}, P(gru_wih_), P(gru_whh_),
                     P(gru_bih_), P(gru_bhh_));
  grow(c.instr_emb, BC);
  model::sequence_last_forward(rows(c.instr_emb, B, C), seq, c.lens);

  // 9-10. FiLM blocks with residuals.
  const float* x = c.a2.data();
  for (int k = 0; k < 2; ++k) {
    auto& f = c.film[k];
    grow(f.f1, BI), grow(f.u, BI), grow(f.v, BI), grow(f.w, BI), grow(f.o, BI), grow(f.out, BI);
    grow(f.gamma, BC), grow(f.beta, BC);
    conv_forward(2 + 2 * k, x, f.f1.data(), B);
    bn_forward(2 + 2 * k, f.f1.data(), f.u.data(), B, train, c);
    model::relu_forward(image(f.u.data(), B), image(f.u.data(), B));
    conv_forward(3 + 2 * k, f.u.data(), f.v.data(), B);
    linear(film_gamma_[k], c.instr_emb.data(), f.gamma.data(), B, C, C);
    linear(film_beta_[k], c.instr_emb.data(), f.beta.data(), B, C, C);
    model::film_forward(image(f.w.data(), B), image(f.v.data(), B), rows(f.gamma, B, C),
                        rows(f.beta, B, C));
    bn_forward(3 + 2 * k, f.w.data(), f.o.data(), B, train, c);
    model::relu_forward(image(f.o.data(), B), image(f.o.data(), B));
    model::residual_forward(image(f.out.data(), B), image(f.o.data(), B), image(x, B));
    x = f.out.data();
  }

  // 11. Global max-pool (first index on ties), ReLU.
  grow(c.argmax, BC), grow(c.pooled, BC);
  model::maxpool_global_forward(rows(c.pooled, B, C), std::span<int32_t>(c.argmax.data(), BC),
                                image(x, B));
  model::relu_forward(rows(c.pooled, B, C), rows(c.pooled, B, C));

  // 12. LSTMCell on memory * mask.
  grow(c.mask, B), grow(c.h_in, BC), grow(c.c_in, BC);
  for (int b = 0; b < B; ++b) {
    const float m = in.mask ? in.mask[b] : 1.0f;
    c.mask[b] = m;
    const float* mem = in.memory ? in.memory + static_cast<size_t>(b) * kMemorySize : nullptr;
    for (int k = 0; k < C; ++k) {
      c.h_in[static_cast<size_t>(b) * C + k] = mem ? mem[k] * m : 0.0f;
      c.c_in[static_cast<size_t>(b) * C + k] = mem ? mem[C + k] * m : 0.0f;
    }
  }
  grow(c.lstm_gates, BC * 4), grow(c.h_out, BC), grow(c.c_out, BC), grow(c.memory_out, BC * 2);
  model::lstm_cell_forward(rows(c.h_out, B, C), rows(c.c_out, B, C), rows(c.lstm_gates, B, 4 * C),
                           rows(c.pooled, B, C), rows(c.h_in, B, C), rows(c.c_in, B, C),
                           P(lstm_wih_), P(lstm_whh_), P(lstm_bih_), P(lstm_bhh_));
  for (int b = 0; b < B; ++b) {
    float* m = c.memory_out.data() + static_cast<size_t>(b) * kMemorySize;
    std::memcpy(m, c.h_out.data() + static_cast<size_t>(b) * C, C * sizeof(float));
    std::memcpy(m + C, c.c_out.data() + static_cast<size_t>(b) * C, C * sizeof(float));
  }

  // 13-14. Heads on h'.
  const int64_t BH = static_cast<int64_t>(B) * kHeadHidden;
  grow(c.actor_h, BH), grow(c.critic_h, BH);
  grow(c.logits, static_cast<size_t>(B) * kNumActions), grow(c.value, B);
  linear(actor0_, c.h_out.data(), c.actor_h.data(), B, kHeadHidden, C);
  linear(critic0_, c.h_out.data(), c.critic_h.data(), B, kHeadHidden, C);
  model::tanh_forward(vec(c.actor_h, BH), vec(c.actor_h, BH));
  model::tanh_forward(vec(c.critic_h, BH), vec(c.critic_h, BH));
  linear(actor2_, c.actor_h.data(), c.logits.data(), B, kNumActions, kHeadHidden);
  linear(critic2_, c.critic_h.data(), c.value.data(), B, 1, kHeadHidden);
}

// ---- Backward -------------------------------------------------------------------------
void ACModel::backward(StepCache& c, const float* dlogits, const float* dvalue,
                       const float* dmem_out, float* dmem_in) {
  const int B = c.B, L = c.L;
  const size_t BI = static_cast<size_t>(B) * kCells * C;
  const size_t BC = static_cast<size_t>(B) * C;
  const int64_t BH = static_cast<int64_t>(B) * kHeadHidden;
  const int64_t BL = static_cast<int64_t>(B) * L;

  // Gradients of h' and c': from the heads plus the memory output.
  zero(dh1_, BC);
  zero(dc1_, BC);
  if (dmem_out) {
    for (int b = 0; b < B; ++b) {
      for (int k = 0; k < C; ++k) {
        dh1_[static_cast<size_t>(b) * C + k] += dmem_out[static_cast<size_t>(b) * kMemorySize + k];
        dc1_[static_cast<size_t>(b) * C + k] +=
            dmem_out[static_cast<size_t>(b) * kMemorySize + C + k];
      }
    }
  }
  // 13. actor: logits = tanh(h W0^T + b0) W2^T + b2.
  if (dlogits) {
    zero(dhead_, BH);
    linear_back(actor2_, dhead_.data(), dlogits, c.actor_h.data(), B, kNumActions, kHeadHidden);
    zero(dhead2_, BH);
    model::tanh_backward(vec(dhead2_, BH), vec(dhead_, BH), vec(c.actor_h, BH));
    linear_back(actor0_, dh1_.data(), dhead2_.data(), c.h_out.data(), B, kHeadHidden, C);
  }
  // 14. critic.
  if (dvalue) {
    zero(dhead_, BH);
    linear_back(critic2_, dhead_.data(), dvalue, c.critic_h.data(), B, 1, kHeadHidden);
    zero(dhead2_, BH);
    model::tanh_backward(vec(dhead2_, BH), vec(dhead_, BH), vec(c.critic_h, BH));
    linear_back(critic0_, critic_trunk_gradient_ ? dh1_.data() : nullptr, dhead2_.data(),
                c.h_out.data(), B, kHeadHidden, C);
  }

  // 12. LSTMCell (docs/design/backward.md §5.9); the mask scales the memory's gradient.
  zero(dpooled_, BC);
  zero(dmh_, BC);
  zero(dc_, BC);
  model::lstm_cell_backward(rows(dpooled_, B, C), dmem_in ? rows(dmh_, B, C) : TensorView(),
                            dmem_in ? rows(dc_, B, C) : TensorView(), G(lstm_wih_), G(lstm_whh_),
                            G(lstm_bih_), G(lstm_bhh_), rows(dh1_, B, C), rows(dc1_, B, C),
                            rows(c.lstm_gates, B, 4 * C), rows(c.pooled, B, C), rows(c.h_in, B, C),
                            rows(c.c_in, B, C), rows(c.c_out, B, C), P(lstm_wih_), P(lstm_whh_));
  if (dmem_in) {
    for (int b = 0; b < B; ++b) {
      const float m = c.mask[b];
      float* d = dmem_in + static_cast<size_t>(b) * kMemorySize;
      for (int k = 0; k < C; ++k) {
        d[k] += dmh_[static_cast<size_t>(b) * C + k] * m;
        d[C + k] += dc_[static_cast<size_t>(b) * C + k] * m;
      }
    }
  }

  // 11. ReLU and max-pool: the gradient goes to the winning cell.
  model::relu_backward_set(rows(dpooled_, B, C), rows(dpooled_, B, C), rows(c.pooled, B, C));
  zero(dx_, BI);
  model::maxpool_global_backward(image(dx_.data(), B), rows(dpooled_, B, C),
                                 std::span<const int32_t>(c.argmax.data(), BC));

  // 10-9. FiLM blocks in reverse. dx_ holds the gradient of the block's output and becomes
  // the gradient of its input (the residual passes it through unchanged, then the convs add).
  zero(de_, BC);
  for (int k = 1; k >= 0; --k) {
    auto& f = c.film[k];
    const float* xin = k == 0 ? c.a2.data() : c.film[0].out.data();
    grow(dt2_, BI);  // d bn2 out
    model::relu_backward_set(image(dt2_.data(), B), image(dx_.data(), B), image(f.o.data(), B));
    zero(dt1_, BI);  // d(bn2 input) = dw
    bn_backward(3 + 2 * k, f.w.data(), dt2_.data(), dt1_.data(), B, c);
    // FiLM modulation (docs/design/backward.md §5.13).
    zero(dt3_, BI);  // dv
    zero(dt4_, 2 * BC);
    float* dgamma = dt4_.data();
    float* dbeta = dt4_.data() + BC;
    model::film_backward(image(dt3_.data(), B), rows(dgamma, B, C), rows(dbeta, B, C),
                         image(dt1_.data(), B), image(f.v.data(), B), rows(f.gamma, B, C));
    linear_back(film_gamma_[k], de_.data(), dgamma, c.instr_emb.data(), B, C, C);
    linear_back(film_beta_[k], de_.data(), dbeta, c.instr_emb.data(), B, C, C);
    // conv2 (input u), then ReLU and bn1, then conv1 (input x) into dx_ (residual kept).
    zero(dt1_, BI);  // du
    conv_backward(3 + 2 * k, f.u.data(), dt3_.data(), dt1_.data(), B);
    model::relu_backward_set(image(dt1_.data(), B), image(dt1_.data(), B), image(f.u.data(), B));
    zero(dt2_, BI);  // df1
    bn_backward(2 + 2 * k, f.f1.data(), dt1_.data(), dt2_.data(), B, c);
    conv_backward(2 + 2 * k, xin, dt2_.data(), dx_.data(), B);
  }

  // 5-2. Trunk.
  model::relu_backward_set(image(dx_.data(), B), image(dx_.data(), B), image(c.a2.data(), B));
  zero(dt1_, BI);
  bn_backward(1, c.c2.data(), dx_.data(), dt1_.data(), B, c);
  zero(dt2_, BI);
  conv_backward(1, c.a1.data(), dt1_.data(), dt2_.data(), B);
  model::relu_backward_set(image(dt2_.data(), B), image(dt2_.data(), B), image(c.a1.data(), B));
  zero(dt1_, BI);
  bn_backward(0, c.c1.data(), dt2_.data(), dt1_.data(), B, c);
  const TensorView dbow = G(bow_);
  zero(dt3_, BI);
  conv_backward(0, c.x0.data(), dt1_.data(), dbow.empty() ? nullptr : dt3_.data(), B);
  // 1. BOW: every channel's row receives the cell's gradient.
  model::bow_embedding_backward(dbow, image(dt3_.data(), B), c.obs, kBowMaxValue);

  // 8-6. Instruction GRU (docs/design/backward.md §5.8), through time from the readout step.
  zero(dgru_, static_cast<size_t>(BL) * C);
  const TensorView dseq(dgru_.data(), {B, L, C});
  model::sequence_last_backward(dseq, rows(de_, B, C), c.lens);
  const TensorView dword = G(word_);
  if (!dword.empty()) zero(dinemb_, static_cast<size_t>(BL) * C);
  model::gru_backward(dword.empty() ? TensorView() : TensorView(dinemb_.data(), {B, L, C}), {},
                      G(gru_wih_), G(gru_whh_), G(gru_bih_), G(gru_bhh_), dseq,
                      TensorView(c.gru_gates.data(), {B, L, 4 * C}),
                      TensorView(c.wemb.data(), {B, L, C}), {},
                      TensorView(c.gru_h.data(), {B, L, C}), P(gru_wih_), P(gru_whh_));
  model::embedding_backward(dword, rows(dinemb_, BL, C), c.words);
}

}  // namespace vlmhrl::skills
