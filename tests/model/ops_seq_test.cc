// Gradient and value tests for the sequence ops: GRU (with the BabyAI length readout),
// LSTM cell, and cross-attention with Perceiver (no mask) and Flamingo media masks.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "gradcheck.h"
#include "vlmhrl/model/flamingo/modules.h"
#include "vlmhrl/model/ops.h"

namespace vlmhrl::model {
namespace {

using namespace testing;  // gradcheck.h: gradcheck, random_vector, view, weighted_sum, zeros

float sig(float x) {
  return 1.0f / (1.0f + std::exp(-x));
}

TEST(Gru, MatchesOneStepEquationsAndFiniteDifferences) {
  const int64_t B = 2, L = 4, I = 3, H = 5;
  auto x = random_vector(B * L * I, 1), h0 = random_vector(B * H, 2),
       wih = random_vector(3 * H * I, 3), whh = random_vector(3 * H * H, 4),
       bih = random_vector(3 * H, 5), bhh = random_vector(3 * H, 6);
  auto out = zeros(B * L * H), cache = zeros(B * L * 4 * H), last = zeros(B * H);
  std::vector<int32_t> lengths = {4, 2};  // row 1 is right-padded after 2 steps
  auto dlast = random_vector(B * H, 7);
  auto forward = [&] {
    gru_forward(view(out, {B, L, H}), view(cache, {B, L, 4 * H}), view(x, {B, L, I}),
                view(h0, {B, H}), view(wih, {3 * H, I}), view(whh, {3 * H, H}), view(bih, {3 * H}),
                view(bhh, {3 * H}));
    sequence_last_forward(view(last, {B, H}), view(out, {B, L, H}), lengths);
    return weighted_sum(last, dlast);
  };
  forward();
  // First step of row 0 by the equations of docs/design/skill-network.md §1.4.
  for (int64_t j = 0; j < H; ++j) {
    auto dot = [&](const std::vector<float>& w, int64_t row, const float* v, int64_t n) {
      double s = 0;
      for (int64_t k = 0; k < n; ++k) s += w[row * n + k] * v[k];
      return static_cast<float>(s);
    };
    const float r = sig(dot(wih, j, x.data(), I) + bih[j] + dot(whh, j, h0.data(), H) + bhh[j]);
    const float z =
        sig(dot(wih, H + j, x.data(), I) + bih[H + j] + dot(whh, H + j, h0.data(), H) + bhh[H + j]);
    const float n = std::tanh(dot(wih, 2 * H + j, x.data(), I) + bih[2 * H + j] +
                              r * (dot(whh, 2 * H + j, h0.data(), H) + bhh[2 * H + j]));
    EXPECT_NEAR(out[j], (1 - z) * n + z * h0[j], 1e-5);
  }
  EXPECT_EQ(last[H + 1], out[(1 * L + 1) * H + 1]);  // row 1 reads step len-1 = 1
  auto dout = zeros(out.size());
  sequence_last_backward(view(dout, {B, L, H}), view(dlast, {B, H}), lengths);
  auto dx = zeros(x.size()), dh0 = zeros(h0.size()), dwih = zeros(wih.size()),
       dwhh = zeros(whh.size()), dbih = zeros(bih.size()), dbhh = zeros(bhh.size());
  gru_backward(view(dx, {B, L, I}), view(dh0, {B, H}), view(dwih, {3 * H, I}),
               view(dwhh, {3 * H, H}), view(dbih, {3 * H}), view(dbhh, {3 * H}),
               view(dout, {B, L, H}), view(cache, {B, L, 4 * H}), view(x, {B, L, I}),
               view(h0, {B, H}), view(out, {B, L, H}), view(wih, {3 * H, I}),
               view(whh, {3 * H, H}));
  for (int64_t i = 2 * I; i < L * I; ++i) EXPECT_EQ(dx[(L + 0) * I + i], 0.0f);  // padding
  EXPECT_GRADCHECK(gradcheck("gru dx", forward, x, dx));
  EXPECT_GRADCHECK(gradcheck("gru dh0", forward, h0, dh0));
  EXPECT_GRADCHECK(gradcheck("gru dw_ih", forward, wih, dwih));
  EXPECT_GRADCHECK(gradcheck("gru dw_hh", forward, whh, dwhh));
  EXPECT_GRADCHECK(gradcheck("gru db_ih", forward, bih, dbih));
  EXPECT_GRADCHECK(gradcheck("gru db_hh", forward, bhh, dbhh));
}

TEST(Gru, ZeroInitialStateEqualsExplicitZeros) {
  const int64_t B = 1, L = 3, I = 2, H = 3;
  auto x = random_vector(B * L * I, 11), wih = random_vector(3 * H * I, 12),
       whh = random_vector(3 * H * H, 13), zero_h = zeros(B * H);
  auto o1 = zeros(B * L * H), o2 = zeros(B * L * H), c = zeros(B * L * 4 * H);
  gru_forward(view(o1, {B, L, H}), view(c, {B, L, 4 * H}), view(x, {B, L, I}), TensorView(),
              view(wih, {3 * H, I}), view(whh, {3 * H, H}), TensorView(), TensorView());
  gru_forward(view(o2, {B, L, H}), view(c, {B, L, 4 * H}), view(x, {B, L, I}), view(zero_h, {B, H}),
              view(wih, {3 * H, I}), view(whh, {3 * H, H}), TensorView(), TensorView());
  EXPECT_EQ(o1, o2);
}

TEST(LstmCell, MatchesEquationsAndFiniteDifferences) {
  const int64_t B = 3, I = 4, H = 3;
  auto x = random_vector(B * I, 21), h = random_vector(B * H, 22), c = random_vector(B * H, 23),
       wih = random_vector(4 * H * I, 24), whh = random_vector(4 * H * H, 25),
       bih = random_vector(4 * H, 26), bhh = random_vector(4 * H, 27);
  auto ho = zeros(B * H), co = zeros(B * H), gates = zeros(B * 4 * H);
  auto wh = random_vector(B * H, 28), wc = random_vector(B * H, 29);
  auto forward = [&] {
    lstm_cell_forward(view(ho, {B, H}), view(co, {B, H}), view(gates, {B, 4 * H}), view(x, {B, I}),
                      view(h, {B, H}), view(c, {B, H}), view(wih, {4 * H, I}),
                      view(whh, {4 * H, H}), view(bih, {4 * H}), view(bhh, {4 * H}));
    return weighted_sum(ho, wh) + weighted_sum(co, wc);
  };
  forward();
  {
    // Row 0, unit 1, by hand.
    auto a = [&](int64_t row) {
      double s = bih[row] + bhh[row];
      for (int64_t k = 0; k < I; ++k) s += wih[row * I + k] * x[k];
      for (int64_t k = 0; k < H; ++k) s += whh[row * H + k] * h[k];
      return static_cast<float>(s);
    };
    const int64_t j = 1;
    const float i = sig(a(j)), f = sig(a(H + j)), g = std::tanh(a(2 * H + j)),
                o = sig(a(3 * H + j));
    const float cn = f * c[j] + i * g;
    EXPECT_NEAR(co[j], cn, 1e-5);
    EXPECT_NEAR(ho[j], o * std::tanh(cn), 1e-5);
  }
  auto dx = zeros(x.size()), dh = zeros(h.size()), dc = zeros(c.size()), dwih = zeros(wih.size()),
       dwhh = zeros(whh.size()), dbih = zeros(bih.size()), dbhh = zeros(bhh.size());
  lstm_cell_backward(view(dx, {B, I}), view(dh, {B, H}), view(dc, {B, H}), view(dwih, {4 * H, I}),
                     view(dwhh, {4 * H, H}), view(dbih, {4 * H}), view(dbhh, {4 * H}),
                     view(wh, {B, H}), view(wc, {B, H}), view(gates, {B, 4 * H}), view(x, {B, I}),
                     view(h, {B, H}), view(c, {B, H}), view(co, {B, H}), view(wih, {4 * H, I}),
                     view(whh, {4 * H, H}));
  EXPECT_GRADCHECK(gradcheck("lstm dx", forward, x, dx));
  EXPECT_GRADCHECK(gradcheck("lstm dh", forward, h, dh));
  EXPECT_GRADCHECK(gradcheck("lstm dc", forward, c, dc));
  EXPECT_GRADCHECK(gradcheck("lstm dw_ih", forward, wih, dwih));
  EXPECT_GRADCHECK(gradcheck("lstm dw_hh", forward, whh, dwhh));
  EXPECT_GRADCHECK(gradcheck("lstm db_ih", forward, bih, dbih));
  EXPECT_GRADCHECK(gradcheck("lstm db_hh", forward, bhh, dbhh));
}

// Two histories of T tokens over M media of P tokens each (media locations ml, T per history).
struct MediaCase {
  int64_t T, M, P;
  std::vector<uint8_t> ml;
};

// Small: row 0 has tau = 0 1 1 2 2 2, row 1 tau = 0 0 1 1 2 3.
MediaCase small_media_case() {
  return {6, 3, 2, {0, 1, 0, 1, 0, 0, 0, 0, 1, 0, 1, 1}};
}

// Long enough (128 keys, 24 tokens) that an all-previous mask runs as a prefix mask in key
// blocks: the second block of 64 keys is needed from the image seen at token 13 on.
MediaCase blocked_media_case() {
  MediaCase c{24, 8, 16, std::vector<uint8_t>(48, 0)};
  for (int64_t b = 0; b < 2; ++b)
    for (int64_t t = 1 + b; t < c.T && t < 1 + b + 3 * c.M; t += 3) c.ml[b * c.T + t] = 1;
  return c;
}

void cross_attention_case(bool masked, bool only_immediate,
                          const MediaCase& mc = small_media_case()) {
  // 2 heads of 3.
  const int64_t B = 2, T = mc.T, M = mc.M, P = mc.P, Tk = M * P, NH = 2, hd = 3, C = NH * hd;
  auto q = random_vector(B * T * C, 31), kv = random_vector(B * Tk * 2 * C, 32),
       dy = random_vector(B * T * C, 33);
  const std::vector<uint8_t>& ml = mc.ml;
  std::vector<int32_t> kb(B * T), ke(B * T);
  if (masked) {  // the Flamingo mask's ranges, history by history
    for (int64_t b = 0; b < B; ++b) {
      std::vector<int32_t> rb, re;
      flamingo::media_key_ranges_from(
          std::span<const uint8_t>(ml).subspan(b * T, T), 0, M, P,
          only_immediate ? MediaMode::kOnlyImmediate : MediaMode::kAllPrevious, rb, re);
      std::copy(rb.begin(), rb.end(), kb.begin() + b * T);
      std::copy(re.begin(), re.end(), ke.begin() + b * T);
    }
  }
  std::span<const int32_t> sb, se;
  if (masked) sb = kb, se = ke;
  auto y = zeros(B * T * C), att = zeros(B * NH * T * Tk);
  auto forward = [&] {
    cross_attention_forward(view(y, {B, T, C}), view(att, {B, NH, T, Tk}), view(q, {B, T, C}),
                            view(kv, {B, Tk, 2 * C}), NH, sb, se);
    return weighted_sum(y, dy);
  };
  forward();
  // Naive reference in double.
  for (int64_t b = 0; b < B; ++b) {
    for (int64_t h = 0; h < NH; ++h) {
      for (int64_t t = 0; t < T; ++t) {
        const int64_t lo = masked ? kb[b * T + t] : 0, hi = masked ? ke[b * T + t] : Tk;
        std::vector<double> p(Tk, 0.0);
        double mx = -1e300, z = 0;
        for (int64_t s = lo; s < hi; ++s) {
          double d = 0;
          for (int64_t e = 0; e < hd; ++e) {
            d += q[(b * T + t) * C + h * hd + e] * kv[(b * Tk + s) * 2 * C + h * hd + e];
          }
          p[s] = d / std::sqrt(3.0);
          mx = std::max(mx, p[s]);
        }
        for (int64_t s = lo; s < hi; ++s) z += (p[s] = std::exp(p[s] - mx));
        for (int64_t e = 0; e < hd; ++e) {
          double o = 0;
          for (int64_t s = lo; s < hi; ++s)
            o += p[s] / z * kv[(b * Tk + s) * 2 * C + C + h * hd + e];
          EXPECT_NEAR(y[(b * T + t) * C + h * hd + e], o, 1e-5);
        }
      }
    }
  }
  auto no_keys = [&](int64_t row) { return masked && kb[row] == ke[row]; };  // tau = 0
  for (int64_t row = 0; row < B * T; ++row) {
    if (!no_keys(row)) continue;
    for (int64_t e = 0; e < C; ++e) EXPECT_EQ(y[row * C + e], 0.0f);  // exactly zero output
  }
  auto dq = zeros(q.size()), dkv = zeros(kv.size());
  cross_attention_backward(view(dq, {B, T, C}), view(dkv, {B, Tk, 2 * C}), view(dy, {B, T, C}),
                           view(q, {B, T, C}), view(kv, {B, Tk, 2 * C}), view(att, {B, NH, T, Tk}),
                           NH, sb, se);
  for (int64_t row = 0; row < B * T; ++row) {
    if (!no_keys(row)) continue;
    for (int64_t e = 0; e < C; ++e) EXPECT_EQ(dq[row * C + e], 0.0f);  // no gradient there
  }
  EXPECT_GRADCHECK(gradcheck("cross attention dq", forward, q, dq));
  EXPECT_GRADCHECK(gradcheck("cross attention dkv", forward, kv, dkv));
}

TEST(CrossAttention, UnmaskedPerceiverStyle) {
  cross_attention_case(false, false);
}
TEST(CrossAttention, MediaMaskAllPrevious) {
  cross_attention_case(true, false);
}
TEST(CrossAttention, MediaMaskOnlyImmediate) {
  cross_attention_case(true, true);
}
TEST(CrossAttention, MediaMaskAllPreviousInKeyBlocks) {
  cross_attention_case(true, false, blocked_media_case());
}
TEST(CrossAttention, MediaMaskOnlyImmediateLong) {
  cross_attention_case(true, true, blocked_media_case());
}

}  // namespace
}  // namespace vlmhrl::model
