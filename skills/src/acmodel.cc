// ACModel forward and backward, op by op, each backward next to the forward it inverts.
// Layout: image activations are [B, 49, 128] (cell-major, channel-last); GRU state
// [B, L, 128]; all matrix products go through model::gemm.
#include "vlmhrl/skills/acmodel.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>

#include "vlmhrl/model/gemm.h"
#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::skills {

namespace {

using model::gemm;
using model::parallel_for;

constexpr int C = kChannels;
constexpr int K9 = 9 * kChannels;
constexpr float kBnEps = 1e-5f;
constexpr float kBnMomentum = 0.1f;

inline float sigmoidf(float x) {
  return 1.0f / (1.0f + std::exp(-x));
}

template <class T>
void grow(std::vector<T>& v, size_t n) {
  if (v.size() < n) v.resize(n);
}
void zero(std::vector<float>& v, size_t n) {
  grow(v, n);
  std::memset(v.data(), 0, n * sizeof(float));
}

// out [M, N] = in [M, K] W^T + b, W [N, K] (nn.Linear layout). beta: 0 overwrite, 1 add.
void linear(float* out, const float* in, const float* W, const float* b, int64_t M, int64_t N,
            int64_t K, bool add = false) {
  if (!add) {
    for (int64_t r = 0; r < M; ++r) {
      float* o = out + r * N;
      if (b) {
        std::memcpy(o, b, static_cast<size_t>(N) * sizeof(float));
      } else {
        std::memset(o, 0, static_cast<size_t>(N) * sizeof(float));
      }
    }
  } else if (b) {
    for (int64_t r = 0; r < M; ++r) {
      float* o = out + r * N;
      for (int64_t c = 0; c < N; ++c) o[c] += b[c];
    }
  }
  gemm(false, true, M, N, K, 1.0f, in, K, W, K, 1.0f, out, N);
}
// din [M,K] += dout [M,N] W; dW [N,K] += dout^T in; db [N] += column sums. Null = skip.
void linear_back(float* din, float* dW, float* db, const float* dout, const float* in,
                 const float* W, int64_t M, int64_t N, int64_t K) {
  if (din) gemm(false, false, M, K, N, 1.0f, dout, N, W, K, 1.0f, din, K);
  if (dW) gemm(true, false, N, K, M, 1.0f, dout, N, in, K, 1.0f, dW, K);
  if (db) {
    for (int64_t r = 0; r < M; ++r) {
      const float* g = dout + r * N;
      for (int64_t c = 0; c < N; ++c) db[c] += g[c];
    }
  }
}

// cols [B*49, 9*C]: row (b, cell i*7+j), column (u*3+v)*C + c = x[b, (i+u-1)*7 + (j+v-1), c].
void im2col(float* cols, const float* x, int B) {
  parallel_for(static_cast<int64_t>(B) * kCells, 64, [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      const int64_t b = r / kCells;
      const int p = static_cast<int>(r % kCells), i = p / 7, j = p % 7;
      float* row = cols + r * K9;
      for (int u = 0; u < 3; ++u) {
        for (int v = 0; v < 3; ++v) {
          float* dst = row + (u * 3 + v) * C;
          const int ii = i + u - 1, jj = j + v - 1;
          if (ii < 0 || ii >= 7 || jj < 0 || jj >= 7) {
            std::memset(dst, 0, C * sizeof(float));
          } else {
            std::memcpy(dst, x + (b * kCells + ii * 7 + jj) * C, C * sizeof(float));
          }
        }
      }
    }
  });
}
// dx[b, neighbour, c] += dcols[row, (u,v), c] (the adjoint of im2col). Parallel over samples.
void col2im_add(float* dx, const float* dcols, int B) {
  parallel_for(B, 1, [&](int64_t b0, int64_t b1) {
    for (int64_t b = b0; b < b1; ++b) {
      for (int p = 0; p < kCells; ++p) {
        const int i = p / 7, j = p % 7;
        const float* row = dcols + (b * kCells + p) * K9;
        for (int u = 0; u < 3; ++u) {
          for (int v = 0; v < 3; ++v) {
            const int ii = i + u - 1, jj = j + v - 1;
            if (ii < 0 || ii >= 7 || jj < 0 || jj >= 7) continue;
            float* dst = dx + (b * kCells + ii * 7 + jj) * C;
            const float* src = row + (u * 3 + v) * C;
            for (int c = 0; c < C; ++c) dst[c] += src[c];
          }
        }
      }
    }
  });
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
  for (auto& w : wperm_) w.assign(static_cast<size_t>(C) * K9, 0.0f);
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

void ACModel::params_changed() {
  for (int k = 0; k < 6; ++k) {
    const float* W = P(conv_[k].w);  // [O, C, 3, 3]
    float* Wp = wperm_[k].data();    // [O, (u*3+v)*C + c]
    for (int o = 0; o < C; ++o) {
      for (int c = 0; c < C; ++c) {
        for (int uv = 0; uv < 9; ++uv) Wp[o * K9 + uv * C + c] = W[(o * C + c) * 9 + uv];
      }
    }
  }
}

// ---- Conv2d 3x3 (docs/design/backward.md §5.12) -------------------------------------------
// out [B*49, O] = im2col(x) Wp^T + b.
void ACModel::conv_forward(int k, const float* x, float* out, int B) {
  const int64_t M = static_cast<int64_t>(B) * kCells;
  grow(cols_, static_cast<size_t>(M) * K9);
  im2col(cols_.data(), x, B);
  linear(out, cols_.data(), wperm_[k].data(), P(conv_[k].b), M, C, K9);
}
// dx += col2im(dy Wp); dW += permute(dy^T cols); db += column sums of dy.
void ACModel::conv_backward(int k, const float* x, const float* dy, float* dx, int B) {
  const int64_t M = static_cast<int64_t>(B) * kCells;
  grow(cols_, static_cast<size_t>(M) * K9);
  im2col(cols_.data(), x, B);  // recomputed instead of cached: 9x smaller caches
  float* dW = G(conv_[k].w);
  float* db = G(conv_[k].b);
  if (dW) {
    zero(dwperm_, static_cast<size_t>(C) * K9);
    gemm(true, false, C, K9, M, 1.0f, dy, C, cols_.data(), K9, 0.0f, dwperm_.data(), K9);
    for (int o = 0; o < C; ++o) {
      for (int c = 0; c < C; ++c) {
        for (int uv = 0; uv < 9; ++uv) dW[(o * C + c) * 9 + uv] += dwperm_[o * K9 + uv * C + c];
      }
    }
  }
  if (db) {
    for (int64_t r = 0; r < M; ++r) {
      const float* g = dy + r * C;
      for (int c = 0; c < C; ++c) db[c] += g[c];
    }
  }
  if (dx) {
    grow(dcols_, static_cast<size_t>(M) * K9);
    gemm(false, false, M, K9, C, 1.0f, dy, C, wperm_[k].data(), K9, 0.0f, dcols_.data(), K9);
    col2im_add(dx, dcols_.data(), B);
  }
}

// ---- BatchNorm2d (docs/design/skill-network.md §1.6, docs/design/backward.md §5.10) -------
// Per channel over B*49 rows.
void ACModel::bn_forward(int k, const float* x, float* out, int B, bool train, StepCache& cache) {
  const int64_t M = static_cast<int64_t>(B) * kCells;
  const float* gamma = P(bn_[k].w);
  const float* beta = P(bn_[k].b);
  float* rm = Buf(bn_[k].rm);
  float* rv = Buf(bn_[k].rv);
  float scale[C], shift[C];
  if (train) {
    double sum[C] = {}, sq[C] = {};
    for (int64_t r = 0; r < M; ++r) {
      const float* xr = x + r * C;
      for (int c = 0; c < C; ++c) sum[c] += xr[c];
    }
    double mean[C];
    for (int c = 0; c < C; ++c) mean[c] = sum[c] / static_cast<double>(M);
    for (int64_t r = 0; r < M; ++r) {
      const float* xr = x + r * C;
      for (int c = 0; c < C; ++c) {
        const double d = xr[c] - mean[c];
        sq[c] += d * d;
      }
    }
    grow(cache.bn_mean[k], C);
    grow(cache.bn_rstd[k], C);
    for (int c = 0; c < C; ++c) {
      const double var = sq[c] / static_cast<double>(M);
      const float rstd = static_cast<float>(1.0 / std::sqrt(var + kBnEps));
      cache.bn_mean[k][c] = static_cast<float>(mean[c]);
      cache.bn_rstd[k][c] = rstd;
      scale[c] = gamma[c] * rstd;
      shift[c] = beta[c] - static_cast<float>(mean[c]) * scale[c];
      const double unbiased = M > 1 ? var * static_cast<double>(M) / (M - 1) : var;
      rm[c] = (1.0f - kBnMomentum) * rm[c] + kBnMomentum * static_cast<float>(mean[c]);
      rv[c] = (1.0f - kBnMomentum) * rv[c] + kBnMomentum * static_cast<float>(unbiased);
    }
  } else {
    for (int c = 0; c < C; ++c) {
      const float rs = 1.0f / std::sqrt(rv[c] + kBnEps);
      scale[c] = gamma[c] * rs;
      shift[c] = beta[c] - rm[c] * scale[c];
    }
  }
  parallel_for(M, 256, [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      const float* xr = x + r * C;
      float* o = out + r * C;
      for (int c = 0; c < C; ++c) o[c] = xr[c] * scale[c] + shift[c];
    }
  });
}

void ACModel::bn_backward(int k, const float* x, const float* dy, float* dx, int B,
                          StepCache& cache) {
  const int64_t M = static_cast<int64_t>(B) * kCells;
  const float* gamma = P(bn_[k].w);
  float* dgamma = G(bn_[k].w);
  float* dbeta = G(bn_[k].b);
  float mean[C], rstd[C];
  if (cache.train) {
    for (int c = 0; c < C; ++c) mean[c] = cache.bn_mean[k][c], rstd[c] = cache.bn_rstd[k][c];
  } else {
    const float* rm = Buf(bn_[k].rm);
    const float* rv = Buf(bn_[k].rv);
    for (int c = 0; c < C; ++c) mean[c] = rm[c], rstd[c] = 1.0f / std::sqrt(rv[c] + kBnEps);
  }
  double sdy[C] = {}, sdyx[C] = {};
  for (int64_t r = 0; r < M; ++r) {
    const float* xr = x + r * C;
    const float* g = dy + r * C;
    for (int c = 0; c < C; ++c) {
      sdy[c] += g[c];
      sdyx[c] += g[c] * (xr[c] - mean[c]) * rstd[c];
    }
  }
  if (dgamma) {
    for (int c = 0; c < C; ++c) dgamma[c] += static_cast<float>(sdyx[c]);
  }
  if (dbeta) {
    for (int c = 0; c < C; ++c) dbeta[c] += static_cast<float>(sdy[c]);
  }
  if (!dx) return;
  float a[C], mdy[C], mdyx[C];
  for (int c = 0; c < C; ++c) {
    a[c] = gamma[c] * rstd[c];
    mdy[c] = cache.train ? static_cast<float>(sdy[c] / M) : 0.0f;
    mdyx[c] = cache.train ? static_cast<float>(sdyx[c] / M) : 0.0f;
  }
  parallel_for(M, 256, [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      const float* xr = x + r * C;
      const float* g = dy + r * C;
      float* d = dx + r * C;
      for (int c = 0; c < C; ++c) {
        const float xhat = (xr[c] - mean[c]) * rstd[c];
        d[c] += a[c] * (g[c] - mdy[c] - xhat * mdyx[c]);
      }
    }
  });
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

  // 1. BOW embedding: x0[b, p, :] = sum_ch Emb[obs[b, p, ch] + 147 ch].
  grow(c.bow_idx, static_cast<size_t>(B) * kObsBytes);
  for (int64_t i = 0; i < static_cast<int64_t>(B) * kObsBytes; ++i) {
    const int v = in.obs[i];
    if (v >= kBowMaxValue) {
      throw std::invalid_argument("ACModel::forward: observation byte " + std::to_string(v) +
                                  " >= 147");
    }
    c.bow_idx[i] = v + static_cast<int>(i % 3) * kBowMaxValue;
  }
  grow(c.x0, BI);
  {
    const float* E = P(bow_);
    for (int64_t r = 0; r < static_cast<int64_t>(B) * kCells; ++r) {
      float* o = c.x0.data() + r * C;
      const float* e0 = E + static_cast<int64_t>(c.bow_idx[r * 3]) * C;
      const float* e1 = E + static_cast<int64_t>(c.bow_idx[r * 3 + 1]) * C;
      const float* e2 = E + static_cast<int64_t>(c.bow_idx[r * 3 + 2]) * C;
      for (int k = 0; k < C; ++k) o[k] = e0[k] + e1[k] + e2[k];
    }
  }
  // 2-5. conv, BN, ReLU twice.
  grow(c.c1, BI), grow(c.a1, BI), grow(c.c2, BI), grow(c.a2, BI);
  conv_forward(0, c.x0.data(), c.c1.data(), B);
  bn_forward(0, c.c1.data(), c.a1.data(), B, train, c);
  for (size_t i = 0; i < BI; ++i) c.a1[i] = std::max(c.a1[i], 0.0f);
  conv_forward(1, c.a1.data(), c.c2.data(), B);
  bn_forward(1, c.c2.data(), c.a2.data(), B, train, c);
  for (size_t i = 0; i < BI; ++i) c.a2[i] = std::max(c.a2[i], 0.0f);

  // 6-8. Instruction: word embedding, GRU over the padded length, read at len-1.
  const size_t BL = static_cast<size_t>(B) * L;
  grow(c.words, BL), grow(c.lens, B);
  std::copy(in.instr, in.instr + BL, c.words.begin());
  for (int b = 0; b < B; ++b) {
    const int len = in.instr_len[b];
    if (len < 1 || len > L) {
      throw std::invalid_argument("ACModel::forward: instruction length " + std::to_string(len) +
                                  " outside [1, " + std::to_string(L) + "]");
    }
    c.lens[b] = len;
  }
  grow(c.wemb, BL * C);
  {
    const float* E = P(word_);
    for (size_t i = 0; i < BL; ++i) {
      const int id = c.words[i];
      if (id < 0 || id >= kWordRows) {
        throw std::invalid_argument("ACModel::forward: word id " + std::to_string(id) +
                                    " outside [0, 100)");
      }
      std::memcpy(c.wemb.data() + i * C, E + static_cast<int64_t>(id) * C, C * sizeof(float));
    }
  }
  grow(c.gru_h, BL * C), grow(c.gru_gates, BL * 4 * C);
  grow(gi_, BL * 3 * C), grow(gh_, static_cast<size_t>(B) * 3 * C);
  linear(gi_.data(), c.wemb.data(), P(gru_wih_), P(gru_bih_), static_cast<int64_t>(BL), 3 * C, C);
  for (int t = 0; t < L; ++t) {
    if (t == 0) {
      for (int b = 0; b < B; ++b) {
        std::memcpy(gh_.data() + static_cast<size_t>(b) * 3 * C, P(gru_bhh_),
                    3 * C * sizeof(float));
      }
    } else {
      for (int b = 0; b < B; ++b) {
        std::memcpy(gh_.data() + static_cast<size_t>(b) * 3 * C, P(gru_bhh_),
                    3 * C * sizeof(float));
      }
      gemm(false, true, B, 3 * C, C, 1.0f, c.gru_h.data() + static_cast<size_t>(t - 1) * C,
           static_cast<int64_t>(L) * C, P(gru_whh_), C, 1.0f, gh_.data(), 3 * C);
    }
    for (int b = 0; b < B; ++b) {
      const size_t bt = static_cast<size_t>(b) * L + t;
      const float* gi = gi_.data() + bt * 3 * C;
      const float* gh = gh_.data() + static_cast<size_t>(b) * 3 * C;
      float* gates = c.gru_gates.data() + bt * 4 * C;
      float* h = c.gru_h.data() + bt * C;
      const float* hp = t > 0 ? c.gru_h.data() + (bt - 1) * C : nullptr;
      for (int k = 0; k < C; ++k) {
        const float r = sigmoidf(gi[k] + gh[k]);
        const float z = sigmoidf(gi[C + k] + gh[C + k]);
        const float hn = gh[2 * C + k];
        const float n = std::tanh(gi[2 * C + k] + r * hn);
        const float hprev = hp ? hp[k] : 0.0f;
        gates[k] = r, gates[C + k] = z, gates[2 * C + k] = n, gates[3 * C + k] = hn;
        h[k] = (1.0f - z) * n + z * hprev;
      }
    }
  }
  grow(c.instr_emb, BC);
  for (int b = 0; b < B; ++b) {
    std::memcpy(c.instr_emb.data() + static_cast<size_t>(b) * C,
                c.gru_h.data() + (static_cast<size_t>(b) * L + c.lens[b] - 1) * C,
                C * sizeof(float));
  }

  // 9-10. FiLM blocks with residuals.
  const float* x = c.a2.data();
  for (int k = 0; k < 2; ++k) {
    auto& f = c.film[k];
    grow(f.f1, BI), grow(f.u, BI), grow(f.v, BI), grow(f.w, BI), grow(f.o, BI), grow(f.out, BI);
    grow(f.gamma, BC), grow(f.beta, BC);
    conv_forward(2 + 2 * k, x, f.f1.data(), B);
    bn_forward(2 + 2 * k, f.f1.data(), f.u.data(), B, train, c);
    for (size_t i = 0; i < BI; ++i) f.u[i] = std::max(f.u[i], 0.0f);
    conv_forward(3 + 2 * k, f.u.data(), f.v.data(), B);
    linear(f.gamma.data(), c.instr_emb.data(), P(film_gamma_[k].w), P(film_gamma_[k].b), B, C, C);
    linear(f.beta.data(), c.instr_emb.data(), P(film_beta_[k].w), P(film_beta_[k].b), B, C, C);
    for (int b = 0; b < B; ++b) {
      const float* g = f.gamma.data() + static_cast<size_t>(b) * C;
      const float* be = f.beta.data() + static_cast<size_t>(b) * C;
      for (int p = 0; p < kCells; ++p) {
        const size_t r = (static_cast<size_t>(b) * kCells + p) * C;
        for (int ch = 0; ch < C; ++ch) f.w[r + ch] = f.v[r + ch] * g[ch] + be[ch];
      }
    }
    bn_forward(3 + 2 * k, f.w.data(), f.o.data(), B, train, c);
    for (size_t i = 0; i < BI; ++i) {
      f.o[i] = std::max(f.o[i], 0.0f);
      f.out[i] = f.o[i] + x[i];
    }
    x = f.out.data();
  }

  // 11. Global max-pool (first index on ties), ReLU.
  grow(c.argmax, BC), grow(c.pooled, BC);
  for (int b = 0; b < B; ++b) {
    for (int ch = 0; ch < C; ++ch) {
      int best = 0;
      float m = x[(static_cast<size_t>(b) * kCells) * C + ch];
      for (int p = 1; p < kCells; ++p) {
        const float v = x[(static_cast<size_t>(b) * kCells + p) * C + ch];
        if (v > m) m = v, best = p;
      }
      c.argmax[static_cast<size_t>(b) * C + ch] = best;
      c.pooled[static_cast<size_t>(b) * C + ch] = std::max(m, 0.0f);
    }
  }

  // 12. LSTMCell on memory * mask.
  grow(c.mask, B), grow(c.h_in, BC), grow(c.c_in, BC);
  for (int b = 0; b < B; ++b) {
    const float m = in.mask ? in.mask[b] : 1.0f;
    c.mask[b] = m;
    for (int k = 0; k < C; ++k) {
      const float* mem = in.memory ? in.memory + static_cast<size_t>(b) * kMemorySize : nullptr;
      c.h_in[static_cast<size_t>(b) * C + k] = mem ? mem[k] * m : 0.0f;
      c.c_in[static_cast<size_t>(b) * C + k] = mem ? mem[C + k] * m : 0.0f;
    }
  }
  grow(c.lstm_gates, BC * 4), grow(c.tanh_c, BC), grow(c.memory_out, BC * 2);
  float* a = c.lstm_gates.data();
  linear(a, c.pooled.data(), P(lstm_wih_), P(lstm_bih_), B, 4 * C, C);
  linear(a, c.h_in.data(), P(lstm_whh_), P(lstm_bhh_), B, 4 * C, C, /*add=*/true);
  for (int b = 0; b < B; ++b) {
    float* g = a + static_cast<size_t>(b) * 4 * C;
    const float* cp = c.c_in.data() + static_cast<size_t>(b) * C;
    float* h1 = c.memory_out.data() + static_cast<size_t>(b) * kMemorySize;
    float* c1 = h1 + C;
    float* tc = c.tanh_c.data() + static_cast<size_t>(b) * C;
    for (int k = 0; k < C; ++k) {
      const float ig = sigmoidf(g[k]), fg = sigmoidf(g[C + k]);
      const float gg = std::tanh(g[2 * C + k]), og = sigmoidf(g[3 * C + k]);
      g[k] = ig, g[C + k] = fg, g[2 * C + k] = gg, g[3 * C + k] = og;
      c1[k] = fg * cp[k] + ig * gg;
      tc[k] = std::tanh(c1[k]);
      h1[k] = og * tc[k];
    }
  }

  // 13-14. Heads on h' (rows of memory_out with stride 256).
  grow(c.actor_h, static_cast<size_t>(B) * kHeadHidden);
  grow(c.critic_h, static_cast<size_t>(B) * kHeadHidden);
  grow(c.logits, static_cast<size_t>(B) * kNumActions), grow(c.value, B);
  grow(dh1_, BC);  // h' packed [B,128] for the head products
  for (int b = 0; b < B; ++b) {
    std::memcpy(dh1_.data() + static_cast<size_t>(b) * C,
                c.memory_out.data() + static_cast<size_t>(b) * kMemorySize, C * sizeof(float));
  }
  linear(c.actor_h.data(), dh1_.data(), P(actor0_.w), P(actor0_.b), B, kHeadHidden, C);
  linear(c.critic_h.data(), dh1_.data(), P(critic0_.w), P(critic0_.b), B, kHeadHidden, C);
  for (size_t i = 0; i < static_cast<size_t>(B) * kHeadHidden; ++i) {
    c.actor_h[i] = std::tanh(c.actor_h[i]);
    c.critic_h[i] = std::tanh(c.critic_h[i]);
  }
  linear(c.logits.data(), c.actor_h.data(), P(actor2_.w), P(actor2_.b), B, kNumActions,
         kHeadHidden);
  linear(c.value.data(), c.critic_h.data(), P(critic2_.w), P(critic2_.b), B, 1, kHeadHidden);
}

// ---- Backward -------------------------------------------------------------------------
void ACModel::backward(StepCache& c, const float* dlogits, const float* dvalue,
                       const float* dmem_out, float* dmem_in) {
  const int B = c.B, L = c.L;
  const size_t BI = static_cast<size_t>(B) * kCells * C;
  const size_t BC = static_cast<size_t>(B) * C;
  const size_t BH = static_cast<size_t>(B) * kHeadHidden;

  // h' packed, and its gradient from the heads plus the memory output.
  std::vector<float>& h1 = dh2_;
  grow(h1, BC);
  for (int b = 0; b < B; ++b) {
    std::memcpy(h1.data() + static_cast<size_t>(b) * C,
                c.memory_out.data() + static_cast<size_t>(b) * kMemorySize, C * sizeof(float));
  }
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
    linear_back(dhead_.data(), G(actor2_.w), G(actor2_.b), dlogits, c.actor_h.data(), P(actor2_.w),
                B, kNumActions, kHeadHidden);
    for (size_t i = 0; i < BH; ++i) dhead_[i] *= 1.0f - c.actor_h[i] * c.actor_h[i];
    linear_back(dh1_.data(), G(actor0_.w), G(actor0_.b), dhead_.data(), h1.data(), P(actor0_.w), B,
                kHeadHidden, C);
  }
  // 14. critic.
  if (dvalue) {
    zero(dhead2_, BH);
    linear_back(dhead2_.data(), G(critic2_.w), G(critic2_.b), dvalue, c.critic_h.data(),
                P(critic2_.w), B, 1, kHeadHidden);
    for (size_t i = 0; i < BH; ++i) dhead2_[i] *= 1.0f - c.critic_h[i] * c.critic_h[i];
    linear_back(critic_trunk_gradient_ ? dh1_.data() : nullptr, G(critic0_.w), G(critic0_.b),
                dhead2_.data(), h1.data(), P(critic0_.w), B, kHeadHidden, C);
  }

  // 12. LSTMCell (docs/design/backward.md §5.9).
  zero(dlstm_, BC * 4);
  for (int b = 0; b < B; ++b) {
    const float* g = c.lstm_gates.data() + static_cast<size_t>(b) * 4 * C;
    const float* tc = c.tanh_c.data() + static_cast<size_t>(b) * C;
    const float* cp = c.c_in.data() + static_cast<size_t>(b) * C;
    const float* dh = dh1_.data() + static_cast<size_t>(b) * C;
    float* dc = dc1_.data() + static_cast<size_t>(b) * C;
    float* da = dlstm_.data() + static_cast<size_t>(b) * 4 * C;
    for (int k = 0; k < C; ++k) {
      const float ig = g[k], fg = g[C + k], gg = g[2 * C + k], og = g[3 * C + k];
      const float dct = dc[k] + dh[k] * og * (1.0f - tc[k] * tc[k]);
      const float dog = dh[k] * tc[k];
      da[k] = dct * gg * ig * (1.0f - ig);
      da[C + k] = dct * cp[k] * fg * (1.0f - fg);
      da[2 * C + k] = dct * ig * (1.0f - gg * gg);
      da[3 * C + k] = dog * og * (1.0f - og);
      dc[k] = dct * fg;  // now the gradient of c_in
    }
  }
  zero(dpooled_, BC);
  linear_back(dpooled_.data(), G(lstm_wih_), G(lstm_bih_), dlstm_.data(), c.pooled.data(),
              P(lstm_wih_), B, 4 * C, C);
  if (dmem_in || G(lstm_whh_)) {
    zero(dmh_, BC);
    linear_back(dmem_in ? dmh_.data() : nullptr, G(lstm_whh_), G(lstm_bhh_), dlstm_.data(),
                c.h_in.data(), P(lstm_whh_), B, 4 * C, C);
    if (dmem_in) {
      for (int b = 0; b < B; ++b) {
        const float m = c.mask[b];
        float* d = dmem_in + static_cast<size_t>(b) * kMemorySize;
        for (int k = 0; k < C; ++k) {
          d[k] += dmh_[static_cast<size_t>(b) * C + k] * m;
          d[C + k] += dc1_[static_cast<size_t>(b) * C + k] * m;
        }
      }
    }
  }

  // 11. ReLU and max-pool: the gradient goes to the winning cell.
  zero(dx_, BI);
  for (int b = 0; b < B; ++b) {
    for (int ch = 0; ch < C; ++ch) {
      const size_t i = static_cast<size_t>(b) * C + ch;
      if (c.pooled[i] > 0.0f) {
        dx_[(static_cast<size_t>(b) * kCells + c.argmax[i]) * C + ch] += dpooled_[i];
      }
    }
  }

  // 10-9. FiLM blocks in reverse. dx_ holds the gradient of the block's output and becomes
  // the gradient of its input (the residual passes it through unchanged, then the convs add).
  zero(de_, BC);
  for (int k = 1; k >= 0; --k) {
    auto& f = c.film[k];
    const float* xin = k == 0 ? c.a2.data() : c.film[0].out.data();
    zero(dt1_, BI);  // d(bn2 input) = dw
    grow(dt2_, BI);
    for (size_t i = 0; i < BI; ++i) dt2_[i] = f.o[i] > 0.0f ? dx_[i] : 0.0f;  // d bn2 out
    bn_backward(3 + 2 * k, f.w.data(), dt2_.data(), dt1_.data(), B, c);
    // FiLM modulation (docs/design/backward.md §5.13).
    zero(dt3_, BI);  // dv
    grow(dt4_, 2 * BC);
    float* dgamma = dt4_.data();
    float* dbeta = dt4_.data() + BC;
    std::memset(dt4_.data(), 0, 2 * BC * sizeof(float));
    for (int b = 0; b < B; ++b) {
      const float* g = f.gamma.data() + static_cast<size_t>(b) * C;
      float* dg = dgamma + static_cast<size_t>(b) * C;
      float* dbe = dbeta + static_cast<size_t>(b) * C;
      for (int p = 0; p < kCells; ++p) {
        const size_t r = (static_cast<size_t>(b) * kCells + p) * C;
        for (int ch = 0; ch < C; ++ch) {
          const float dw = dt1_[r + ch];
          dt3_[r + ch] = dw * g[ch];
          dg[ch] += dw * f.v[r + ch];
          dbe[ch] += dw;
        }
      }
    }
    linear_back(de_.data(), G(film_gamma_[k].w), G(film_gamma_[k].b), dgamma, c.instr_emb.data(),
                P(film_gamma_[k].w), B, C, C);
    linear_back(de_.data(), G(film_beta_[k].w), G(film_beta_[k].b), dbeta, c.instr_emb.data(),
                P(film_beta_[k].w), B, C, C);
    // conv2 (input u), then ReLU and bn1, then conv1 (input x) into dx_ (residual kept).
    zero(dt1_, BI);  // du
    conv_backward(3 + 2 * k, f.u.data(), dt3_.data(), dt1_.data(), B);
    for (size_t i = 0; i < BI; ++i) dt1_[i] = f.u[i] > 0.0f ? dt1_[i] : 0.0f;
    zero(dt2_, BI);  // df1
    bn_backward(2 + 2 * k, f.f1.data(), dt1_.data(), dt2_.data(), B, c);
    conv_backward(2 + 2 * k, xin, dt2_.data(), dx_.data(), B);
  }

  // 5-2. Trunk.
  for (size_t i = 0; i < BI; ++i) dx_[i] = c.a2[i] > 0.0f ? dx_[i] : 0.0f;
  zero(dt1_, BI);
  bn_backward(1, c.c2.data(), dx_.data(), dt1_.data(), B, c);
  zero(dt2_, BI);
  conv_backward(1, c.a1.data(), dt1_.data(), dt2_.data(), B);
  for (size_t i = 0; i < BI; ++i) dt2_[i] = c.a1[i] > 0.0f ? dt2_[i] : 0.0f;
  zero(dt1_, BI);
  bn_backward(0, c.c1.data(), dt2_.data(), dt1_.data(), B, c);
  float* dbow = G(bow_);
  zero(dt3_, BI);
  conv_backward(0, c.x0.data(), dt1_.data(), dbow ? dt3_.data() : nullptr, B);
  // 1. BOW: every channel's row receives the cell's gradient.
  if (dbow) {
    for (int64_t r = 0; r < static_cast<int64_t>(B) * kCells; ++r) {
      const float* g = dt3_.data() + r * C;
      for (int ch = 0; ch < 3; ++ch) {
        float* d = dbow + static_cast<int64_t>(c.bow_idx[r * 3 + ch]) * C;
        for (int k = 0; k < C; ++k) d[k] += g[k];
      }
    }
  }

  // 8-6. Instruction GRU (docs/design/backward.md §5.8), through time from the readout step.
  const size_t BL = static_cast<size_t>(B) * L;
  zero(dgi_, BL * 3 * C);
  zero(dgh_, BL * 3 * C);
  zero(dh_, BC);
  for (int t = L - 1; t >= 0; --t) {
    for (int b = 0; b < B; ++b) {
      if (c.lens[b] - 1 == t) {
        for (int k = 0; k < C; ++k) {
          dh_[static_cast<size_t>(b) * C + k] += de_[static_cast<size_t>(b) * C + k];
        }
      }
    }
    zero(dh2_, BC);  // d h_{t-1}
    for (int b = 0; b < B; ++b) {
      const size_t bt = static_cast<size_t>(b) * L + t;
      const float* g = c.gru_gates.data() + bt * 4 * C;
      const float* hp = t > 0 ? c.gru_h.data() + (bt - 1) * C : nullptr;
      const float* dh = dh_.data() + static_cast<size_t>(b) * C;
      float* dgi = dgi_.data() + bt * 3 * C;
      float* dgh = dgh_.data() + bt * 3 * C;
      float* dhp = dh2_.data() + static_cast<size_t>(b) * C;
      for (int k = 0; k < C; ++k) {
        const float r = g[k], z = g[C + k], n = g[2 * C + k], hn = g[3 * C + k];
        const float hprev = hp ? hp[k] : 0.0f;
        const float dn = dh[k] * (1.0f - z);
        const float dz = dh[k] * (hprev - n);
        const float dan = dn * (1.0f - n * n);
        const float dar = dan * hn * r * (1.0f - r);
        const float daz = dz * z * (1.0f - z);
        dgi[k] = dar, dgi[C + k] = daz, dgi[2 * C + k] = dan;
        dgh[k] = dar, dgh[C + k] = daz, dgh[2 * C + k] = dan * r;
        dhp[k] = dh[k] * z;
      }
    }
    if (t > 0) {
      gemm(false, false, B, C, 3 * C, 1.0f, dgh_.data() + static_cast<size_t>(t) * 3 * C,
           static_cast<int64_t>(L) * 3 * C, P(gru_whh_), C, 1.0f, dh2_.data(), C);
    }
    std::swap(dh_, dh2_);
  }
  // Weight gradients over all (b, t) rows at once; h_{t-1} rows shifted (zero at t = 0).
  grow(hprev_, BL * C);
  for (int b = 0; b < B; ++b) {
    for (int t = 0; t < L; ++t) {
      float* dst = hprev_.data() + (static_cast<size_t>(b) * L + t) * C;
      if (t == 0) {
        std::memset(dst, 0, C * sizeof(float));
      } else {
        std::memcpy(dst, c.gru_h.data() + (static_cast<size_t>(b) * L + t - 1) * C,
                    C * sizeof(float));
      }
    }
  }
  const int64_t rows = static_cast<int64_t>(BL);
  float* dword = G(word_);
  if (dword) zero(dinemb_, BL * C);
  linear_back(dword ? dinemb_.data() : nullptr, G(gru_wih_), G(gru_bih_), dgi_.data(),
              c.wemb.data(), P(gru_wih_), rows, 3 * C, C);
  linear_back(nullptr, G(gru_whh_), G(gru_bhh_), dgh_.data(), hprev_.data(), P(gru_whh_), rows,
              3 * C, C);
  if (dword) {
    for (size_t i = 0; i < BL; ++i) {
      float* d = dword + static_cast<int64_t>(c.words[i]) * C;
      const float* g = dinemb_.data() + i * C;
      for (int k = 0; k < C; ++k) d[k] += g[k];
    }
  }
}

}  // namespace vlmhrl::skills
