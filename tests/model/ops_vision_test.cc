// Gradient and value tests for the skill/vision-trunk ops: conv2d 3x3, batchnorm2d (train,
// eval, running statistics), relu/tanh, FiLM, gated residual,
// global max-pool.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <span>
#include <thread>
#include <vector>

#include "../support/thread_communicator.h"
#include "gradcheck.h"
#include "vlmhrl/model/ops.h"

namespace vlmhrl::model {
namespace {

using testing::gradcheck;
using testing::GradcheckOptions;
using testing::random_vector;
using testing::view;
using testing::weighted_sum;
using testing::zeros;

// Both weight layouts against a direct convolution in double, and their gradients; the two
// layouts hold the same weight, so they must agree with each other within rounding.
TEST(Conv2d3x3, BothLayoutsMatchDirectConvolutionAndFiniteDifferences) {
  const int64_t N = 2, C = 3, O = 4, H = 5, W = 4;
  auto x = random_vector(N * H * W * C, 1), w = random_vector(O * C * 9, 2),
       b = random_vector(O, 3), dy = random_vector(N * H * W * O, 4);
  auto w_ohwi = zeros(w.size());
  conv3x3_repack_ohwi(view(w_ohwi, {O, 3, 3, C}), view(w, {O, C, 3, 3}));
  for (ConvLayout layout : {ConvLayout::kOIHW, ConvLayout::kOHWI}) {
    const bool packed = layout == ConvLayout::kOHWI;
    auto& wl = packed ? w_ohwi : w;
    auto wview = [&](std::vector<float>& v) {
      return packed ? view(v, {O, 3, 3, C}) : view(v, {O, C, 3, 3});
    };
    auto y = zeros(N * H * W * O), cols = zeros(N * H * W * C * 9);
    auto forward = [&] {
      conv2d_3x3_forward(view(y, {N, H, W, O}), view(cols, {N * H * W, C * 9}),
                         view(x, {N, H, W, C}), wview(wl), view(b, {O}), layout);
      return weighted_sum(y, dy);
    };
    forward();
    for (int64_t n = 0; n < N; ++n) {
      for (int64_t i = 0; i < H; ++i) {
        for (int64_t j = 0; j < W; ++j) {
          for (int64_t o = 0; o < O; ++o) {
            double ref = b[o];
            for (int64_t c = 0; c < C; ++c) {
              for (int64_t u = 0; u < 3; ++u) {
                for (int64_t v = 0; v < 3; ++v) {
                  const int64_t ii = i + u - 1, jj = j + v - 1;
                  if (ii < 0 || ii >= H || jj < 0 || jj >= W) continue;
                  ref += static_cast<double>(w[((o * C + c) * 3 + u) * 3 + v]) *
                         x[((n * H + ii) * W + jj) * C + c];
                }
              }
            }
            EXPECT_NEAR(y[((n * H + i) * W + j) * O + o], ref, 1e-5);
          }
        }
      }
    }
    auto dx = zeros(x.size()), dw = zeros(w.size()), db = zeros(b.size());
    conv2d_3x3_backward(view(dx, {N, H, W, C}), wview(dw), view(db, {O}), view(dy, {N, H, W, O}),
                        view(cols, {N * H * W, C * 9}), wview(wl), layout);
    EXPECT_GRADCHECK(gradcheck("conv2d dinp", forward, x, dx));
    EXPECT_GRADCHECK(gradcheck("conv2d dweight", forward, wl, dw));
    EXPECT_GRADCHECK(gradcheck("conv2d dbias", forward, b, db));
    if (packed) {  // the packed gradient, reordered, is the PyTorch-layout one
      auto dw_oihw = zeros(w.size());
      conv3x3_add_ohwi_grad(view(dw_oihw, {O, C, 3, 3}), view(dw, {O, 3, 3, C}));
      for (int64_t o = 0; o < O; ++o)
        for (int64_t c = 0; c < C; ++c)
          for (int64_t uv = 0; uv < 9; ++uv)
            EXPECT_EQ(dw_oihw[(o * C + c) * 9 + uv], dw[(o * 9 + uv) * C + c]);
    }
  }
}

TEST(BatchNorm2d, TrainModeGradientsAndRunningStatistics) {
  const int64_t N = 3, C = 2, H = 2, W = 3, m = N * H * W;
  auto x = random_vector(N * H * W * C, 11, -2.0f, 2.0f), g = random_vector(C, 12),
       b = random_vector(C, 13), dy = random_vector(x.size(), 14);
  auto y = zeros(x.size()), mean = zeros(C), rstd = zeros(C);
  std::vector<float> rm = {0.5f, -0.5f}, rv = {1.0f, 2.0f};
  const auto rm0 = rm, rv0 = rv;
  auto forward = [&] {
    batchnorm_forward_train(view(y, {N, H, W, C}), view(mean, {C}), view(rstd, {C}), TensorView(),
                            TensorView(), view(x, {N, H, W, C}), view(g, {C}), view(b, {C}));
    return weighted_sum(y, dy);
  };
  batchnorm_forward_train(view(y, {N, H, W, C}), view(mean, {C}), view(rstd, {C}), view(rm, {C}),
                          view(rv, {C}), view(x, {N, H, W, C}), view(g, {C}), view(b, {C}));
  for (int64_t c = 0; c < C; ++c) {
    double mu = 0, var = 0;
    for (int64_t r = 0; r < m; ++r) mu += x[r * C + c];
    mu /= m;
    for (int64_t r = 0; r < m; ++r) {
      const double d = x[r * C + c] - mu;
      var += d * d;
    }
    var /= m;
    EXPECT_NEAR(rm[c], 0.9 * rm0[c] + 0.1 * mu, 1e-6);
    EXPECT_NEAR(rv[c], 0.9 * rv0[c] + 0.1 * var * m / (m - 1), 1e-6);  // unbiased update
    EXPECT_NEAR(y[c], (x[c] - mu) / std::sqrt(var + 1e-5) * g[c] + b[c], 1e-5);
  }
  auto dx = zeros(x.size()), dg = zeros(C), db = zeros(C);
  batchnorm_backward_train(view(dx, {N, H, W, C}), view(dg, {C}), view(db, {C}),
                           view(dy, {N, H, W, C}), view(x, {N, H, W, C}), view(g, {C}),
                           view(mean, {C}), view(rstd, {C}));
  EXPECT_GRADCHECK(gradcheck("batchnorm train dinp", forward, x, dx));
  EXPECT_GRADCHECK(gradcheck("batchnorm train dweight", forward, g, dg));
  EXPECT_GRADCHECK(gradcheck("batchnorm train dbias", forward, b, db));
}

// The running statistics of a batch split over two processes (the steps of ops/batchnorm.h,
// each step's sums added between them) equal those of the whole batch.
TEST(BatchNorm2d, RunningStatisticsOfASplitBatchEqualTheWholeBatch) {
  const int64_t M = 37, C = 5, first = 12;
  auto x = random_vector(M * C, 41), g = random_vector(C, 42), b = random_vector(C, 43);
  for (float& v : x) v = 3.0f * v + 1.5f;  // away from zero mean, unit variance
  std::vector<float> rm = {0.5f, -0.5f, 0.1f, 0.0f, 2.0f}, rv = {1.0f, 2.0f, 0.3f, 1.0f, 4.0f};
  auto rm_split = rm, rv_split = rv;
  auto y = zeros(x.size()), mean = zeros(C), rstd = zeros(C);
  batchnorm_forward_train(view(y, {M, C}), view(mean, {C}), view(rstd, {C}), view(rm, {C}),
                          view(rv, {C}), view(x, {M, C}), view(g, {C}), view(b, {C}));
  const TensorView part0(x.data(), {first, C}), part1(x.data() + first * C, {M - first, C});
  std::vector<double> s0(C, 0.0), s1(C, 0.0), q0(C, 0.0), q1(C, 0.0), mu(C), sq(C);
  batchnorm_channel_sums(s0, part0);
  batchnorm_channel_sums(s1, part1);
  for (int64_t c = 0; c < C; ++c) mu[c] = (s0[c] + s1[c]) / static_cast<double>(M);
  batchnorm_channel_sq_dev(q0, part0, mu);
  batchnorm_channel_sq_dev(q1, part1, mu);
  for (int64_t c = 0; c < C; ++c) sq[c] = q0[c] + q1[c];
  batchnorm_update_running(view(rm_split, {C}), view(rv_split, {C}), mu, sq, M, 0.1f);
  for (int64_t c = 0; c < C; ++c) {
    EXPECT_NEAR(rm_split[c], rm[c], 1e-6f * (1.0f + std::fabs(rm[c]))) << c;
    EXPECT_NEAR(rv_split[c], rv[c], 1e-6f * (1.0f + std::fabs(rv[c]))) << c;
  }
  EXPECT_THROW(batchnorm_update_running(view(rm_split, {C}), view(rv_split, {C}), mu, sq, 1, 0.1f),
               std::invalid_argument);
}

// Synchronised BatchNorm: a batch split over two processes (threads here), each running the
// train-mode forward and backward on its rows with the sums added across, gives the whole
// batch's outputs, statistics and input gradients, and parameter gradients that add up to the
// whole batch's.
TEST(BatchNorm2d, SharedOverProcessesEqualsTheWholeBatch) {
  const int64_t M = 20, C = 3, first = 8;
  auto x = random_vector(M * C, 51, -2.0f, 2.0f), g = random_vector(C, 52),
       b = random_vector(C, 53), dy = random_vector(M * C, 54);
  auto y = zeros(x.size()), mean = zeros(C), rstd = zeros(C), dx = zeros(x.size()), dg = zeros(C),
       db = zeros(C);
  std::vector<float> rm = {0.5f, -0.5f, 0.1f}, rv = {1.0f, 2.0f, 0.3f};
  const auto rm0 = rm, rv0 = rv;
  batchnorm_forward_train(view(y, {M, C}), view(mean, {C}), view(rstd, {C}), view(rm, {C}),
                          view(rv, {C}), view(x, {M, C}), view(g, {C}), view(b, {C}));
  batchnorm_backward_train(view(dx, {M, C}), view(dg, {C}), view(db, {C}), view(dy, {M, C}),
                           view(x, {M, C}), view(g, {C}), view(mean, {C}), view(rstd, {C}));

  struct Part {
    int64_t row0, rows;
    std::vector<float> y, mean, rstd, rm, rv, dx, dg, db;
  };
  std::vector<Part> parts = {{0, first, {}, {}, {}, {}, {}, {}, {}, {}},
                             {first, M - first, {}, {}, {}, {}, {}, {}, {}, {}}};
  auto group = std::make_shared<vlmhrl::testing::ThreadGroup>(2);
  std::vector<std::thread> threads;
  for (int r = 0; r < 2; ++r)
    threads.emplace_back([&, r] {
      vlmhrl::testing::ThreadCommunicator comm(group, r);
      const CrossProcessSum across = [&](std::span<double> v) { comm.sum(v); };
      Part& p = parts[static_cast<size_t>(r)];
      p.y = zeros(p.rows * C), p.mean = zeros(C), p.rstd = zeros(C), p.rm = rm0, p.rv = rv0;
      p.dx = zeros(p.rows * C), p.dg = zeros(C), p.db = zeros(C);
      float* xs = x.data() + p.row0 * C;
      float* dys = dy.data() + p.row0 * C;
      batchnorm_forward_train(view(p.y, {p.rows, C}), view(p.mean, {C}), view(p.rstd, {C}),
                              view(p.rm, {C}), view(p.rv, {C}), TensorView(xs, {p.rows, C}),
                              view(g, {C}), view(b, {C}), 0.1f, 1e-5f, &across);
      batchnorm_backward_train(view(p.dx, {p.rows, C}), view(p.dg, {C}), view(p.db, {C}),
                               TensorView(dys, {p.rows, C}), TensorView(xs, {p.rows, C}),
                               view(g, {C}), view(p.mean, {C}), view(p.rstd, {C}), &across);
    });
  for (auto& t : threads) t.join();
  for (const Part& p : parts) {
    for (int64_t i = 0; i < p.rows * C; ++i) {
      EXPECT_NEAR(p.y[i], y[p.row0 * C + i], 1e-5f) << i;
      EXPECT_NEAR(p.dx[i], dx[p.row0 * C + i], 1e-5f) << i;
    }
    for (int64_t c = 0; c < C; ++c) {
      EXPECT_NEAR(p.mean[c], mean[c], 1e-6f);
      EXPECT_NEAR(p.rstd[c], rstd[c], 1e-5f);
      EXPECT_NEAR(p.rm[c], rm[c], 1e-6f);
      EXPECT_NEAR(p.rv[c], rv[c], 1e-5f);
    }
  }
  for (int64_t c = 0; c < C; ++c) {
    EXPECT_NEAR(parts[0].dg[c] + parts[1].dg[c], dg[c], 1e-5f);
    EXPECT_NEAR(parts[0].db[c] + parts[1].db[c], db[c], 1e-5f);
  }
}

TEST(BatchNorm2d, EvalModeUsesRunningStatistics) {
  const int64_t N = 2, S = 4, C = 3;
  auto x = random_vector(N * S * C, 21), g = random_vector(C, 22), b = random_vector(C, 23),
       dy = random_vector(N * S * C, 24);
  std::vector<float> rm = {0.1f, -0.2f, 0.3f}, rv = {0.5f, 1.5f, 2.0f};
  auto y = zeros(x.size());
  auto forward = [&] {
    batchnorm_forward_eval(view(y, {N, S, C}), view(x, {N, S, C}), view(g, {C}), view(b, {C}),
                           view(rm, {C}), view(rv, {C}));
    return weighted_sum(y, dy);
  };
  forward();
  EXPECT_NEAR(y[2 * C + 1], (x[2 * C + 1] - rm[1]) / std::sqrt(rv[1] + 1e-5) * g[1] + b[1], 1e-6);
  auto dx = zeros(x.size()), dg = zeros(C), db = zeros(C);
  batchnorm_backward_eval(view(dx, {N, S, C}), view(dg, {C}), view(db, {C}), view(dy, {N, S, C}),
                          view(x, {N, S, C}), view(g, {C}), view(rm, {C}), view(rv, {C}));
  EXPECT_GRADCHECK(gradcheck("batchnorm eval dinp", forward, x, dx));
  EXPECT_GRADCHECK(gradcheck("batchnorm eval dweight", forward, g, dg));
  EXPECT_GRADCHECK(gradcheck("batchnorm eval dbias", forward, b, db));
}

TEST(Activations, ReluTanhGradients) {
  // Inputs kept away from relu's kink so the central difference does not straddle it.
  auto x = random_vector(20, 31, -2.0f, 2.0f);
  for (float& v : x) v = std::abs(v) < 0.05f ? 0.3f : v;
  auto dy = random_vector(20, 32), y = zeros(20);
  using Fwd = void (*)(TensorView, TensorView);
  using Bwd = void (*)(TensorView, TensorView, TensorView);
  struct Case {
    const char* name;
    Fwd f;
    Bwd b;
  };
  for (const Case& c :
       {Case{"relu", relu_forward, relu_backward}, Case{"tanh", tanh_forward, tanh_backward}}) {
    auto forward = [&] {
      c.f(view(y, {4, 5}), view(x, {4, 5}));
      return weighted_sum(y, dy);
    };
    forward();
    auto dx = zeros(20);
    c.b(view(dx, {4, 5}), view(dy, {4, 5}), view(y, {4, 5}));
    EXPECT_GRADCHECK(gradcheck(c.name, forward, x, dx));
  }
  std::vector<float> v = {-1.0f, 0.0f, 2.0f}, out = zeros(3);
  relu_forward(view(out, {3}), view(v, {3}));
  EXPECT_EQ(out, (std::vector<float>{0.0f, 0.0f, 2.0f}));
}

TEST(Film, BroadcastsOverSpaceAndMatchesFiniteDifferences) {
  const int64_t N = 2, C = 3, H = 7, W = 7;
  auto v = random_vector(N * H * W * C, 41), ga = random_vector(N * C, 42),
       be = random_vector(N * C, 43), dy = random_vector(v.size(), 44), y = zeros(v.size());
  auto forward = [&] {
    film_forward(view(y, {N, H, W, C}), view(v, {N, H, W, C}), view(ga, {N, C}), view(be, {N, C}));
    return weighted_sum(y, dy);
  };
  forward();
  EXPECT_FLOAT_EQ(y[(1 * 49 + 10) * C + 2], v[(1 * 49 + 10) * C + 2] * ga[5] + be[5]);
  auto dv = zeros(v.size()), dg = zeros(N * C), db = zeros(N * C);
  film_backward(view(dv, {N, H, W, C}), view(dg, {N, C}), view(db, {N, C}), view(dy, {N, H, W, C}),
                view(v, {N, H, W, C}), view(ga, {N, C}));
  GradcheckOptions opt;
  opt.max_checks = 60;
  EXPECT_GRADCHECK(gradcheck("film dv", forward, v, dv, opt));
  EXPECT_GRADCHECK(gradcheck("film dgamma", forward, ga, dg));
  EXPECT_GRADCHECK(gradcheck("film dbeta", forward, be, db));
}

TEST(Elementwise, GatedResidual) {
  auto a = random_vector(12, 51), b = random_vector(12, 52), dy = random_vector(12, 53),
       y = zeros(12);
  std::vector<float> alpha = {0.4f};
  auto fgate = [&] {
    gated_residual_forward(view(y, {3, 4}), view(a, {3, 4}), view(b, {3, 4}), view(alpha, {1}));
    return weighted_sum(y, dy);
  };
  auto dx = zeros(12), df = zeros(12), dal = zeros(1);
  gated_residual_backward(view(dx, {3, 4}), view(df, {3, 4}), view(dal, {1}), view(dy, {3, 4}),
                          view(b, {3, 4}), view(alpha, {1}));
  EXPECT_GRADCHECK(gradcheck("gated residual dx", fgate, a, dx));
  EXPECT_GRADCHECK(gradcheck("gated residual df", fgate, b, df));
  EXPECT_GRADCHECK(gradcheck("gated residual dalpha", fgate, alpha, dal));
  // At alpha = 0 the block is the identity and f gets no gradient (docs/design/flamingo.md §3.4).
  alpha[0] = 0.0f;
  std::fill(df.begin(), df.end(), 0.0f);
  gated_residual_backward(TensorView(), view(df, {3, 4}), TensorView(), view(dy, {3, 4}),
                          view(b, {3, 4}), view(alpha, {1}));
  for (float v : df) EXPECT_EQ(v, 0.0f);
}

TEST(MaxPoolGlobal, FirstIndexTieBreakAndGradientRouting) {
  const int64_t N = 2, C = 3, H = 7, W = 7;
  auto x = random_vector(N * H * W * C, 61);
  auto at = [&](int64_t n, int64_t s, int64_t c) -> float& { return x[(n * 49 + s) * C + c]; };
  // Ties: channel (0,1) has two equal maxima at positions 5 and 20; the first must win.
  for (int64_t s = 0; s < 49; ++s) at(0, s, 1) = -1.0f;
  at(0, 5, 1) = 3.0f;
  at(0, 20, 1) = 3.0f;
  auto y = zeros(N * C), dy = random_vector(N * C, 62);
  std::vector<int32_t> arg(N * C);
  auto forward = [&] {
    maxpool_global_forward(view(y, {N, C}), arg, view(x, {N, H, W, C}));
    return weighted_sum(y, dy);
  };
  forward();
  EXPECT_EQ(arg[1], 5);
  EXPECT_EQ(y[1], 3.0f);
  auto dx = zeros(x.size());
  maxpool_global_backward(view(dx, {N, H, W, C}), view(dy, {N, C}), arg);
  EXPECT_EQ(dx[5 * C + 1], dy[1]);
  EXPECT_EQ(dx[20 * C + 1], 0.0f);
  // Finite differences away from the tie (a random map has a unique, well-separated max).
  for (int64_t s = 0; s < 49; ++s) at(0, s, 1) = 0.02f * static_cast<float>(s % 13);
  at(0, 30, 1) = 2.0f;
  forward();
  std::fill(dx.begin(), dx.end(), 0.0f);
  maxpool_global_backward(view(dx, {N, H, W, C}), view(dy, {N, C}), arg);
  GradcheckOptions opt;
  opt.step = 1e-3;
  opt.max_checks = 120;
  EXPECT_GRADCHECK(gradcheck("maxpool dinp", forward, x, dx, opt));
}

TEST(BowEmbedding, SumsChannelRowsIntoChannelLastCellsAndScatterAdds) {
  const int64_t N = 2, H = 3, W = 2, K = 3, D = 4, maxv = 5;
  std::vector<uint8_t> img(N * H * W * K);
  Rng rng(71);
  for (auto& v : img) v = static_cast<uint8_t>(rng.below(maxv));
  auto table = random_vector(K * maxv * D, 72), dy = random_vector(N * H * W * D, 73),
       y = zeros(N * H * W * D);
  auto forward = [&] {
    bow_embedding_forward(view(y, {N, H, W, D}), img, view(table, {K * maxv, D}), maxv);
    return weighted_sum(y, dy);
  };
  forward();
  // Cell (n=1, i=2, j=1), feature 3.
  const int64_t n = 1, i = 2, j = 1, d = 3;
  const uint8_t* cell = img.data() + ((n * H + i) * W + j) * K;
  const float ref = table[(cell[0] + 0 * maxv) * D + d] + table[(cell[1] + 1 * maxv) * D + d] +
                    table[(cell[2] + 2 * maxv) * D + d];
  EXPECT_FLOAT_EQ(y[((n * H + i) * W + j) * D + d], ref);
  auto dt = zeros(table.size());
  bow_embedding_backward(view(dt, {K * maxv, D}), view(dy, {N, H, W, D}), img, maxv);
  EXPECT_GRADCHECK(gradcheck("bow embedding dtable", forward, table, dt));
  img[0] = maxv;  // out of range for its channel
  EXPECT_THROW(forward(), std::invalid_argument);
}

}  // namespace
}  // namespace vlmhrl::model
