// Gradient and value tests for the transformer ops: linear, embedding, layernorm, gelu,
// softmax/log-softmax, causal self-attention, residual.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "gradcheck.h"
#include "vlmhrl/model/ops.h"

namespace vlmhrl::model {
namespace {

using namespace testing;  // gradcheck.h: gradcheck, random_vector, view, weighted_sum, zeros

struct LinearCase {
  WeightLayout layout;
  bool bias;
};

class LinearTest : public ::testing::TestWithParam<LinearCase> {};

TEST_P(LinearTest, MatchesLoopsAndFiniteDifferences) {
  const auto [layout, has_bias] = GetParam();
  const int64_t B = 2, T = 3, IC = 5, OC = 4;
  auto x = random_vector(B * T * IC, 1), w = random_vector(OC * IC, 2), b = random_vector(OC, 3);
  auto y = zeros(B * T * OC), dy = random_vector(B * T * OC, 4);
  const bool outin = layout == WeightLayout::kOutIn;
  auto W = [&] { return outin ? view(w, {OC, IC}) : view(w, {IC, OC}); };
  auto bias = [&] { return has_bias ? view(b, {OC}) : TensorView(); };
  auto forward = [&] {
    linear_forward(view(y, {B, T, OC}), view(x, {B, T, IC}), W(), bias(), layout);
    return weighted_sum(y, dy);
  };
  forward();
  for (int64_t r = 0; r < B * T; ++r) {
    for (int64_t o = 0; o < OC; ++o) {
      double ref = has_bias ? b[o] : 0.0;
      for (int64_t i = 0; i < IC; ++i) {
        ref += static_cast<double>(x[r * IC + i]) * (outin ? w[o * IC + i] : w[i * OC + o]);
      }
      EXPECT_NEAR(y[r * OC + o], ref, 1e-5);
    }
  }
  auto dx = zeros(x.size()), dw = zeros(w.size()), db = zeros(b.size());
  linear_backward(view(dx, {B, T, IC}), outin ? view(dw, {OC, IC}) : view(dw, {IC, OC}),
                  has_bias ? view(db, {OC}) : TensorView(), view(dy, {B, T, OC}),
                  view(x, {B, T, IC}), W(), layout);
  EXPECT_GRADCHECK(gradcheck("linear dinp", forward, x, dx));
  EXPECT_GRADCHECK(gradcheck("linear dweight", forward, w, dw));
  // The overwriting form (over garbage) gives the accumulating one's values into zeros.
  auto dset = std::vector<float>(x.size(), 1e30f);
  linear_backward_input_set(view(dset, {B, T, IC}), view(dy, {B, T, OC}), W(), layout);
  for (size_t i = 0; i < x.size(); ++i) EXPECT_EQ(dset[i], dx[i]) << i;
  if (has_bias) {
    EXPECT_GRADCHECK(gradcheck("linear dbias", forward, b, db));
  }
}

INSTANTIATE_TEST_SUITE_P(Layouts, LinearTest,
                         ::testing::Values(LinearCase{WeightLayout::kOutIn, true},
                                           LinearCase{WeightLayout::kOutIn, false},
                                           LinearCase{WeightLayout::kInOut, true},
                                           LinearCase{WeightLayout::kInOut, false}));

TEST(Linear, BackwardAccumulatesAndSkipsAbsentGradients) {
  auto x = random_vector(6, 1), w = random_vector(6, 2), dy = random_vector(4, 3);
  auto dx = std::vector<float>(6, 1.0f);
  linear_backward(view(dx, {2, 3}), TensorView(), TensorView(), view(dy, {2, 2}), view(x, {2, 3}),
                  view(w, {2, 3}));
  for (int r = 0; r < 2; ++r) {
    for (int i = 0; i < 3; ++i) {
      const double ref = 1.0 + dy[r * 2] * w[i] + dy[r * 2 + 1] * w[3 + i];
      EXPECT_NEAR(dx[r * 3 + i], ref, 1e-6);
    }
  }
}

TEST(Linear, ShapeMismatchNamesOpAndShapes) {
  auto x = zeros(6), w = zeros(8), y = zeros(8);
  try {
    linear_forward(view(y, {2, 4}), view(x, {2, 3}), view(w, {4, 2}), TensorView());
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("linear_forward"), std::string::npos) << msg;
    EXPECT_NE(msg.find("[2,3]"), std::string::npos) << msg;
    EXPECT_NE(msg.find("[4,2]"), std::string::npos) << msg;
  }
}

TEST(Embedding, LooksUpAndScatterAdds) {
  const int64_t V = 5, C = 3;
  auto table = random_vector(V * C, 7), dy = random_vector(4 * C, 8);
  std::vector<int32_t> ids = {1, 4, 1, 0};
  auto y = zeros(4 * C);
  auto forward = [&] {
    embedding_forward(view(y, {2, 2, C}), ids, view(table, {V, C}));
    return weighted_sum(y, dy);
  };
  forward();
  for (size_t n = 0; n < ids.size(); ++n) {
    for (int64_t c = 0; c < C; ++c) EXPECT_EQ(y[n * C + c], table[ids[n] * C + c]);
  }
  auto dt = zeros(table.size());
  embedding_backward(view(dt, {V, C}), view(dy, {4, C}), ids);
  EXPECT_GRADCHECK(gradcheck("embedding dtable", forward, table, dt));
  // accumulate = true adds a second lookup (token + position embeddings).
  std::vector<int32_t> pos = {0, 1, 2, 3};
  embedding_forward(view(y, {4, C}), pos, view(table, {V, C}), true);
  EXPECT_FLOAT_EQ(y[C + 1], table[4 * C + 1] + table[1 * C + 1]);
  std::vector<int32_t> bad = {5};
  EXPECT_THROW(embedding_forward(view(y, {1, C}).reshape({1, C}), bad, view(table, {V, C})),
               std::invalid_argument);
}

TEST(LayerNorm, NormalisesAndMatchesFiniteDifferences) {
  const int64_t R = 4, C = 7;
  auto x = random_vector(R * C, 11, -2.0f, 2.0f), w = random_vector(C, 12),
       b = random_vector(C, 13), dy = random_vector(R * C, 14);
  auto y = zeros(R * C), mean = zeros(R), rstd = zeros(R);
  auto forward = [&] {
    layernorm_forward(view(y, {2, 2, C}), view(mean, {2, 2}), view(rstd, {2, 2}),
                      view(x, {2, 2, C}), view(w, {C}), view(b, {C}));
    return weighted_sum(y, dy);
  };
  forward();
  for (int64_t r = 0; r < R; ++r) {
    double m = 0, v = 0;
    for (int64_t c = 0; c < C; ++c) m += x[r * C + c];
    m /= C;
    for (int64_t c = 0; c < C; ++c) v += (x[r * C + c] - m) * (x[r * C + c] - m);
    v /= C;
    for (int64_t c = 0; c < C; ++c) {
      EXPECT_NEAR(y[r * C + c], (x[r * C + c] - m) / std::sqrt(v + 1e-5) * w[c] + b[c], 1e-5);
    }
  }
  auto dx = zeros(x.size()), dw = zeros(C), db = zeros(C);
  layernorm_backward(view(dx, {R, C}), view(dw, {C}), view(db, {C}), view(dy, {R, C}),
                     view(x, {R, C}), view(w, {C}), view(mean, {R}), view(rstd, {R}));
  EXPECT_GRADCHECK(gradcheck("layernorm dinp", forward, x, dx));
  EXPECT_GRADCHECK(gradcheck("layernorm dweight", forward, w, dw));
  EXPECT_GRADCHECK(gradcheck("layernorm dbias", forward, b, db));
}

TEST(Gelu, BothFormsMatchReferenceValuesAndFiniteDifferences) {
  std::vector<float> one = {1.0f}, out = {0.0f};
  gelu_forward(view(out, {1}), view(one, {1}), GeluKind::kErf);
  EXPECT_NEAR(out[0], 0.8413447, 1e-6);
  gelu_forward(view(out, {1}), view(one, {1}), GeluKind::kTanh);
  EXPECT_NEAR(out[0], 0.8411920, 1e-6);
  for (GeluKind kind : {GeluKind::kErf, GeluKind::kTanh}) {
    auto x = random_vector(24, 21, -3.0f, 3.0f), dy = random_vector(24, 22), y = zeros(24);
    auto forward = [&] {
      gelu_forward(view(y, {4, 6}), view(x, {4, 6}), kind);
      return weighted_sum(y, dy);
    };
    auto dx = zeros(24);
    gelu_backward(view(dx, {4, 6}), view(dy, {4, 6}), view(x, {4, 6}), kind);
    EXPECT_GRADCHECK(gradcheck(kind == GeluKind::kErf ? "gelu erf" : "gelu tanh", forward, x, dx));
  }
}

// The forward's stored erf/tanh term gives the backward bit for bit what recomputing it does.
TEST(Gelu, StoredTermGivesTheSameResultsBitForBit) {
  for (GeluKind kind : {GeluKind::kErf, GeluKind::kTanh}) {
    const int64_t n = 10000;
    auto x = random_vector(n, 23, -8.0f, 8.0f), dy = random_vector(n, 24);
    auto y0 = zeros(n), y1 = zeros(n), t = zeros(n), dx0 = random_vector(n, 25), dx1 = dx0;
    gelu_forward(view(y0, {n}), view(x, {n}), kind);
    gelu_forward(view(y1, {n}), view(x, {n}), kind, view(t, {n}));
    gelu_backward(view(dx0, {n}), view(dy, {n}), view(x, {n}), kind);
    gelu_backward(view(dx1, {n}), view(dy, {n}), view(x, {n}), kind, view(t, {n}));
    EXPECT_EQ(0, std::memcmp(y0.data(), y1.data(), sizeof(float) * n));
    EXPECT_EQ(0, std::memcmp(dx0.data(), dx1.data(), sizeof(float) * n));
    // gelu_backward_set (here in place over a copy of dy) equals gelu_backward into zeros.
    auto z = zeros(n), dset = dy;
    gelu_backward(view(z, {n}), view(dy, {n}), view(x, {n}), kind, view(t, {n}));
    gelu_backward_set(view(dset, {n}), view(dset, {n}), view(x, {n}), kind, view(t, {n}));
    for (int64_t i = 0; i < n; ++i) ASSERT_EQ(z[i], dset[i]) << i;  // == : a zero's sign aside
  }
}

// Naive causal attention in double for one batch element.
std::vector<double> naive_causal(const std::vector<float>& qkv, int64_t B, int64_t T, int64_t C,
                                 int NH) {
  const int64_t hd = C / NH;
  std::vector<double> out(static_cast<size_t>(B * T * C), 0.0);
  for (int64_t b = 0; b < B; ++b) {
    for (int h = 0; h < NH; ++h) {
      for (int64_t t = 0; t < T; ++t) {
        std::vector<double> s(static_cast<size_t>(t + 1));
        double m = -1e300;
        for (int64_t u = 0; u <= t; ++u) {
          double d = 0;
          for (int64_t e = 0; e < hd; ++e) {
            d += qkv[(b * T + t) * 3 * C + h * hd + e] * qkv[(b * T + u) * 3 * C + C + h * hd + e];
          }
          s[u] = d / std::sqrt(static_cast<double>(hd));
          m = std::max(m, s[u]);
        }
        double z = 0;
        for (auto& v : s) z += (v = std::exp(v - m));
        for (int64_t e = 0; e < hd; ++e) {
          double o = 0;
          for (int64_t u = 0; u <= t; ++u)
            o += s[u] / z * qkv[(b * T + u) * 3 * C + 2 * C + h * hd + e];
          out[(b * T + t) * C + h * hd + e] = o;
        }
      }
    }
  }
  return out;
}

void causal_attention_case(int64_t B, int64_t T) {
  const int64_t NH = 2, hd = 4, C = NH * hd;
  auto qkv = random_vector(B * T * 3 * C, 41, -1.5f, 1.5f), dy = random_vector(B * T * C, 42);
  auto y = zeros(B * T * C), att = zeros(B * NH * T * T);
  auto forward = [&] {
    causal_attention_forward(view(y, {B, T, C}), view(att, {B, NH, T, T}), view(qkv, {B, T, 3 * C}),
                             NH);
    return weighted_sum(y, dy);
  };
  forward();
  const auto ref = naive_causal(qkv, B, T, C, NH);
  for (size_t i = 0; i < y.size(); ++i) EXPECT_NEAR(y[i], ref[i], 1e-5);
  for (int64_t r = 0; r < B * NH * T; ++r) {
    const int64_t t = r % T;
    double s = 0;
    for (int64_t u = 0; u < T; ++u) {
      if (u > t) {
        EXPECT_EQ(att[r * T + u], 0.0f);
      }
      s += att[r * T + u];
    }
    EXPECT_NEAR(s, 1.0, 1e-6);
  }
  auto dqkv = zeros(qkv.size());
  causal_attention_backward(view(dqkv, {B, T, 3 * C}), view(dy, {B, T, C}),
                            view(qkv, {B, T, 3 * C}), view(att, {B, NH, T, T}), NH);
  EXPECT_GRADCHECK(gradcheck("causal attention dqkv", forward, qkv, dqkv));
}

TEST(CausalAttention, MatchesNaiveAndFiniteDifferences) {
  causal_attention_case(2, 5);
}

// 150 tokens: three key blocks of 64, each product skipping the rows before its block.
TEST(CausalAttention, KeyBlocksMatchNaiveAndFiniteDifferences) {
  causal_attention_case(1, 150);
}

// Rows long enough that the softmax's exponentials run in full vectors (fastmath::exp),
// against the double-precision reference.
TEST(CausalAttention, LongRowsMatchTheDoubleReference) {
  const int64_t B = 1, T = 70, NH = 2, hd = 8, C = NH * hd;
  auto qkv = random_vector(B * T * 3 * C, 43, -2.0f, 2.0f);
  auto y = zeros(B * T * C), att = zeros(B * NH * T * T);
  causal_attention_forward(view(y, {B, T, C}), view(att, {B, NH, T, T}), view(qkv, {B, T, 3 * C}),
                           NH);
  const auto ref = naive_causal(qkv, B, T, C, NH);
  for (size_t i = 0; i < y.size(); ++i) EXPECT_NEAR(y[i], ref[i], 1e-5) << i;
  for (int64_t r = 0; r < B * NH * T; ++r) {
    double s = 0;
    for (int64_t u = 0; u < T; ++u) s += att[r * T + u];
    EXPECT_NEAR(s, 1.0, 1e-6) << r;
  }
}

TEST(CausalAttention, SingleSequenceLayoutEqualsBatchOfOne) {
  const int64_t T = 4, NH = 3, hd = 2, C = NH * hd;
  auto qkv = random_vector(T * 3 * C, 51);
  auto y2 = zeros(T * C), y3 = zeros(T * C), a2 = zeros(NH * T * T), a3 = zeros(NH * T * T);
  causal_attention_forward(view(y2, {T, C}), view(a2, {NH, T, T}), view(qkv, {T, 3 * C}), NH);
  causal_attention_forward(view(y3, {1, T, C}), view(a3, {1, NH, T, T}), view(qkv, {1, T, 3 * C}),
                           NH);
  EXPECT_EQ(y2, y3);
  auto bad_att = zeros(NH * T * (T + 1));
  EXPECT_THROW(causal_attention_forward(view(y2, {T, C}), view(bad_att, {NH, T, T + 1}),
                                        view(qkv, {T, 3 * C}), NH),
               std::invalid_argument);
}

TEST(Residual, AddsAndPassesGradientToBoth) {
  auto a = random_vector(6, 61), b = random_vector(6, 62), dy = random_vector(6, 63), y = zeros(6);
  auto forward = [&] {
    residual_forward(view(y, {2, 3}), view(a, {2, 3}), view(b, {2, 3}));
    return weighted_sum(y, dy);
  };
  forward();
  for (int i = 0; i < 6; ++i) EXPECT_EQ(y[i], a[i] + b[i]);
  auto da = zeros(6), db = zeros(6);
  residual_backward(view(da, {2, 3}), view(db, {2, 3}), view(dy, {2, 3}));
  EXPECT_GRADCHECK(gradcheck("residual da", forward, a, da));
  EXPECT_GRADCHECK(gradcheck("residual db", forward, b, db));
}

}  // namespace
}  // namespace vlmhrl::model
