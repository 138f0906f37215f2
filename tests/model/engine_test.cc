// Tests for the engine's infrastructure: TensorView checks, arenas, the parameter registry,
// the RNG and initialisers, the thread pool, GEMM, Adam, clipping and freezing.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <tuple>
#include <vector>

#include "gradcheck.h"
#include "vlmhrl/model/arena.h"
#include "vlmhrl/model/gemm.h"
#include "vlmhrl/model/optim.h"
#include "vlmhrl/model/params.h"
#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/tensor.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {
namespace {

using testing::random_vector;

TEST(TensorView, ShapesRowsAndChecks) {
  std::vector<float> buf(24);
  TensorView t(buf.data(), {2, 3, 4});
  EXPECT_EQ(t.numel(), 24);
  EXPECT_EQ(t.rows(), 6);
  EXPECT_EQ(t.cols(), 4);
  EXPECT_EQ(t.dim(-2), 3);
  EXPECT_EQ(t.str(), "[2,3,4]");
  EXPECT_EQ(t.reshape({6, 4}).rows(), 6);
  EXPECT_THROW(t.reshape({5, 5}), std::invalid_argument);
  EXPECT_EQ(t.row_range(2, 4).data, buf.data() + 8);
  EXPECT_NO_THROW(check_shape("op", "t", t, {2, -1, 4}));
  try {
    check_shape("my_op", "weight", t, {2, 4, 4});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "my_op: weight has shape [2,3,4], expected [2,4,4]");
  }
  EXPECT_THROW(check_present("op", "x", TensorView()), std::invalid_argument);
  EXPECT_THROW(TensorView(buf.data(), {1, 2, 3, 4, 5}), std::invalid_argument);
}

TEST(Arena, AlignedViewsAndNoAllocationAfterWarmUp) {
  Arena arena;
  auto pass = [&] {
    arena.reset();
    for (int i = 0; i < 10; ++i) {
      TensorView v = arena.alloc({3, 7 + i});
      EXPECT_EQ(reinterpret_cast<uintptr_t>(v.data) % 64, 0u);
      v.data[v.numel() - 1] = 1.0f;
    }
    arena.alloc({1000, 100});
  };
  pass();
  pass();  // the reset after the first pass merges its chunks
  const size_t chunks = arena.chunk_allocations();
  for (int i = 0; i < 5; ++i) pass();
  EXPECT_EQ(arena.chunk_allocations(), chunks);
  TensorView z = arena.alloc_zero({5});
  for (int i = 0; i < 5; ++i) EXPECT_EQ(z.data[i], 0.0f);
}

TEST(ParamStore, NamedContiguousParametersAndFreezing) {
  ParamStore ps;
  const auto w = ps.add("enc.weight", {4, 3});
  const auto b = ps.add("enc.bias", {4});
  const auto h = ps.add("head.weight", {2, 4});
  EXPECT_THROW(ps.add("enc.bias", {1}), std::invalid_argument);
  ps.finalize();
  EXPECT_THROW(ps.add("late", {1}), std::logic_error);
  EXPECT_EQ(ps.at("enc.bias"), b);
  EXPECT_FALSE(ps.find("nope").has_value());
  EXPECT_THROW(ps.at("nope"), std::out_of_range);
  EXPECT_EQ(ps.value(w).str(), "[4,3]");
  EXPECT_EQ(ps.value(w).data, ps.data());
  EXPECT_EQ(ps.value(b).data, ps.data() + ps.info(b).offset);
  EXPECT_EQ(ps.info(b).offset % 16, 0u);
  EXPECT_EQ(ps.num_parameters(), 12 + 4 + 8);
  EXPECT_EQ(ps.set_frozen_prefix("enc.", true), 2u);
  EXPECT_TRUE(ps.grad(w).empty());
  EXPECT_FALSE(ps.grad_storage(w).empty());
  EXPECT_FALSE(ps.grad(h).empty());
  EXPECT_EQ(ps.num_parameters(true), 8);
}

TEST(Rng, KnownStreamAndDistributions) {
  // xoshiro256** seeded by splitmix64(42), computed independently.
  Rng r(42);
  EXPECT_EQ(r.next_u64(), 0x15780b2e0c2ec716ULL);
  EXPECT_EQ(r.next_u64(), 0x6104d9866d113a7eULL);
  EXPECT_EQ(r.next_u64(), 0xae17533239e499a1ULL);
  Rng a(7), b(7);
  double sum = 0, sq = 0;
  const int n = 100000;
  for (int i = 0; i < n; ++i) {
    const float x = a.normal();
    EXPECT_EQ(x, b.normal());
    sum += x;
    sq += x * x;
  }
  EXPECT_NEAR(sum / n, 0.0, 0.02);
  EXPECT_NEAR(sq / n, 1.0, 0.02);
  for (int i = 0; i < 1000; ++i) {
    const float u = a.uniform();
    EXPECT_GE(u, 0.0f);
    EXPECT_LT(u, 1.0f);
    EXPECT_LT(a.below(5), 5u);
  }
}

TEST(Rng, Initialisers) {
  std::vector<float> w(64 * 32);
  Rng rng(3);
  init_row_normalized(TensorView(w.data(), {64, 32}), rng);
  for (int r = 0; r < 64; ++r) {
    double ss = 0;
    for (int c = 0; c < 32; ++c) ss += w[r * 32 + c] * w[r * 32 + c];
    EXPECT_NEAR(ss, 1.0, 1e-5);
  }
  init_fan_in_uniform(TensorView(w.data(), {64, 32}), rng, 1152);
  const float bound = 1.0f / std::sqrt(1152.0f);
  float mx = 0;
  for (float v : w) mx = std::max(mx, std::abs(v));
  EXPECT_LE(mx, bound);
  EXPECT_GT(mx, 0.9f * bound);
}

TEST(Threads, ParallelForCoversTheRangeOnceIncludingNested) {
  for (int threads : {1, 2, 3}) {
    set_num_threads(threads);
    EXPECT_EQ(num_threads(), threads);
    std::vector<std::atomic<int>> hits(1000);
    parallel_for(1000, 1, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        parallel_for(3, 1, [&](int64_t b2, int64_t e2) {
          for (int64_t k = b2; k < e2; ++k) hits[i].fetch_add(1);
        });
      }
    });
    for (auto& h : hits) EXPECT_EQ(h.load(), 3);
  }
  set_num_threads(2);
}

void naive_gemm(bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha,
                const std::vector<float>& A, int64_t lda, const std::vector<float>& B, int64_t ldb,
                float beta, std::vector<double>& C, int64_t ldc) {
  for (int64_t i = 0; i < M; ++i) {
    for (int64_t j = 0; j < N; ++j) {
      double s = 0;
      for (int64_t k = 0; k < K; ++k) {
        s += static_cast<double>(ta ? A[k * lda + i] : A[i * lda + k]) *
             (tb ? B[j * ldb + k] : B[k * ldb + j]);
      }
      C[i * ldc + j] = alpha * s + beta * C[i * ldc + j];
    }
  }
}

TEST(Gemm, AllTransposesStridesAndBeta) {
  for (int threads : {1, 2}) {
    set_num_threads(threads);
    for (auto [M, N, K] : {std::tuple<int64_t, int64_t, int64_t>{5, 7, 3},
                           {37, 70, 129},
                           {64, 300, 65},
                           {1, 33, 17}}) {
      for (int t = 0; t < 4; ++t) {
        const bool ta = t & 1, tb = t & 2;
        const int64_t lda = (ta ? M : K) + 3, ldb = (tb ? K : N) + 5, ldc = N + 2;
        auto A = random_vector((ta ? K : M) * lda, 1), B = random_vector((tb ? N : K) * ldb, 2),
             C = random_vector(M * ldc, 3);
        std::vector<double> ref(C.begin(), C.end());
        naive_gemm(ta, tb, M, N, K, 0.5f, A, lda, B, ldb, 0.75f, ref, ldc);
        gemm(ta, tb, M, N, K, 0.5f, A.data(), lda, B.data(), ldb, 0.75f, C.data(), ldc);
        for (int64_t i = 0; i < M; ++i) {
          for (int64_t j = 0; j < N; ++j) {
            ASSERT_NEAR(C[i * ldc + j], ref[i * ldc + j], 1e-4)
                << M << "x" << N << "x" << K << " ta " << ta << " tb " << tb;
          }
          for (int64_t j = N; j < ldc; ++j) ASSERT_EQ(C[i * ldc + j], ref[i * ldc + j]);
        }
      }
    }
  }
  set_num_threads(2);
}

#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
// Our own kernels block K from K alone, so any thread split gives the same bits: both loop
// paths (all rows in one packed A block, or several), every transpose, beta 0/1/other.
TEST(Gemm, BitwiseIdenticalForAnyThreadCount) {
  for (auto [M, N, K] : {std::tuple<int64_t, int64_t, int64_t>{64, 768, 300},
                         {300, 40, 600},
                         {118, 2304, 768},
                         {785, 131, 257},
                         {7, 1000, 33},
                         {7, 16, 2000},  // split by rows: 6 + 1, the 1-row share unpacked
                         {13, 9, 2500},
                         {1, 2304, 768},  // one-row products (unpacked on AVX2), split by columns
                         {1, 1000, 301},
                         {3000, 1, 300},  // one-column products, split by rows
                         {1001, 1, 1000},
                         {2001, 3, 100}}) {
    for (int t = 0; t < 4; ++t) {
      for (float beta : {0.0f, 1.0f, 0.5f}) {
        const bool ta = t & 1, tb = t & 2;
        const int64_t lda = ta ? M : K, ldb = tb ? K : N;
        auto A = random_vector(M * K, 4), B = random_vector(K * N, 5), C0 = random_vector(M * N, 6);
        std::vector<float> c1 = C0, c2 = C0;
        set_num_threads(1);
        gemm(ta, tb, M, N, K, 0.75f, A.data(), lda, B.data(), ldb, beta, c1.data(), N);
        set_num_threads(2);
        gemm(ta, tb, M, N, K, 0.75f, A.data(), lda, B.data(), ldb, beta, c2.data(), N);
        EXPECT_EQ(0, std::memcmp(c1.data(), c2.data(), c1.size() * sizeof(float)))
            << M << "x" << N << "x" << K << " ta " << ta << " tb " << tb << " beta " << beta;
      }
    }
  }
}

// A product with few rows reads a small B [K,N] in place instead of packing it; each C element
// must still get exactly the arithmetic of a taller (packed) product, so a cached proposal
// (a few new tokens) gives the bits of the full recompute.
TEST(Gemm, FewRowProductsEqualTheirRowsOfATallerProduct) {
  const int64_t N = 40, K = 300, tall = 30;  // two k blocks; panels of 16, 16 and 8 columns
  auto A = random_vector(tall * K, 10), B = random_vector(K * N, 11),
       C0 = random_vector(tall * N, 12);
  for (int threads : {1, 2}) {
    set_num_threads(threads);
    for (float beta : {0.0f, 1.0f, 0.5f}) {
      std::vector<float> ref = C0;
      gemm(false, false, tall, N, K, 0.75f, A.data(), K, B.data(), N, beta, ref.data(), N);
      for (int64_t m = 2; m <= 13; ++m) {
        std::vector<float> c(C0.begin(), C0.begin() + m * N);
        gemm(false, false, m, N, K, 0.75f, A.data(), K, B.data(), N, beta, c.data(), N);
        EXPECT_EQ(0, std::memcmp(c.data(), ref.data(), c.size() * sizeof(float)))
            << m << " rows, beta " << beta << ", threads " << threads;
      }
    }
  }
  set_num_threads(2);
}
#endif

// Odd shapes around the register-tile (6 or 12 rows, 16 or 32 columns) and block (k 256,
// rows 240/384, columns 3072) edges, every transpose, padded strides, several alpha/beta,
// against a double-precision reference; beta == 0 must not read C (it holds NaNs).
TEST(Gemm, OddShapesMatchDoubleReference) {
  struct Case {
    int64_t M, N, K;
  };
  const Case cases[] = {{1, 1, 1},      {2, 3, 1},     {6, 16, 8},     {7, 17, 9},    {5, 15, 255},
                        {13, 33, 257},  {12, 32, 256}, {11, 31, 513},  {1, 100, 64},  {100, 1, 64},
                        {241, 50, 70},  {385, 20, 40}, {250, 3100, 9}, {29, 47, 600}, {1, 37, 601},
                        {1, 2304, 768}, {1, 17, 7},    {1, 8, 8},      {1000, 1, 77}, {7, 1, 9},
                        {9, 1, 300},    {40, 3, 64},   {17, 4, 33},    {33, 2, 5},    {50, 5, 20}};
  struct Coef {
    float alpha, beta;
  };
  const Coef coefs[] = {{1.0f, 0.0f}, {1.0f, 1.0f}, {-0.5f, 0.75f}, {2.0f, 0.0f}};
  for (int threads : {1, 2}) {
    set_num_threads(threads);
    for (const Case& cs : cases) {
      const int64_t M = cs.M, N = cs.N, K = cs.K;
      for (int t = 0; t < 4; ++t) {
        const bool ta = t & 1, tb = t & 2;
        const int64_t lda = (ta ? M : K) + 1, ldb = (tb ? K : N) + 3, ldc = N + 1;
        auto A = random_vector((ta ? K : M) * lda, 7), B = random_vector((tb ? N : K) * ldb, 8);
        for (const Coef& cf : coefs) {
          auto C = random_vector(M * ldc, 9);
          std::vector<double> ref(C.begin(), C.end());
          if (cf.beta == 0.0f) {
            for (int64_t i = 0; i < M; ++i) {
              for (int64_t j = 0; j < N; ++j) C[i * ldc + j] = NAN;
            }
          }
          naive_gemm(ta, tb, M, N, K, cf.alpha, A, lda, B, ldb, cf.beta, ref, ldc);
          gemm(ta, tb, M, N, K, cf.alpha, A.data(), lda, B.data(), ldb, cf.beta, C.data(), ldc);
          // Error bound from the magnitudes: |alpha| sum_k |a||b| * K * eps, plus slack.
          for (int64_t i = 0; i < M; ++i) {
            for (int64_t j = 0; j < N; ++j) {
              double mag = 0;
              for (int64_t k = 0; k < K; ++k) {
                mag += std::abs(static_cast<double>(ta ? A[k * lda + i] : A[i * lda + k]) *
                                (tb ? B[j * ldb + k] : B[k * ldb + j]));
              }
              const double tol = 1e-6 + 2.0 * std::abs(cf.alpha) * mag * K * 6e-8 +
                                 std::abs(ref[i * ldc + j]) * 1.2e-7;
              ASSERT_NEAR(C[i * ldc + j], ref[i * ldc + j], tol)
                  << M << "x" << N << "x" << K << " ta " << ta << " tb " << tb << " alpha "
                  << cf.alpha << " beta " << cf.beta << " at " << i << "," << j << " threads "
                  << threads;
            }
            ASSERT_EQ(C[i * ldc + N], ref[i * ldc + N]) << "padding column written";
          }
        }
      }
    }
  }
  set_num_threads(2);
}

TEST(Gemm, DegenerateSizes) {
  std::vector<float> A = {1, 2, 3, 4}, B = {5, 6, 7, 8}, C = {NAN, NAN, NAN, NAN};
  gemm(false, false, 0, 2, 2, 1.0f, A.data(), 2, B.data(), 2, 0.0f, C.data(), 2);  // M == 0
  gemm(false, false, 2, 0, 2, 1.0f, A.data(), 2, B.data(), 2, 0.0f, C.data(), 2);  // N == 0
  EXPECT_TRUE(std::isnan(C[0]));
  gemm(false, false, 2, 2, 0, 1.0f, A.data(), 2, B.data(), 2, 0.0f, C.data(), 2);  // K == 0
  for (float c : C) EXPECT_EQ(c, 0.0f);
  C = {1, 2, 3, 4};
  gemm(false, false, 2, 2, 0, 1.0f, A.data(), 2, B.data(), 2, 0.5f, C.data(), 2);
  EXPECT_EQ(C, (std::vector<float>{0.5f, 1.0f, 1.5f, 2.0f}));
  gemm(false, false, 2, 2, 2, 0.0f, A.data(), 2, B.data(), 2, 2.0f, C.data(), 2);  // alpha 0
  EXPECT_EQ(C, (std::vector<float>{1.0f, 2.0f, 3.0f, 4.0f}));
  EXPECT_THROW(gemm(false, false, -1, 2, 2, 1.0f, A.data(), 2, B.data(), 2, 0.0f, C.data(), 2),
               std::invalid_argument);
}

TEST(Gemm, BetaZeroIgnoresNaNsInC) {
  std::vector<float> A = {1, 2}, B = {3, 4}, C = {NAN};
  gemm(false, false, 1, 1, 2, 1.0f, A.data(), 2, B.data(), 1, 0.0f, C.data(), 1);
  EXPECT_EQ(C[0], 11.0f);
}

TEST(Adam, MatchesThePyTorchFormulaAndSkipsFrozen) {
  ParamStore ps;
  const auto a = ps.add("a", {3});
  const auto f = ps.add("frozen", {2});
  ps.finalize();
  std::vector<float> init = {0.5f, -1.0f, 2.0f};
  for (int i = 0; i < 3; ++i) ps.value(a).data[i] = init[i];
  ps.value(f).data[0] = 7.0f;
  ps.set_frozen(f, true);
  AdamConfig cfg;
  cfg.lr = 0.1f;
  Adam opt(ps, cfg);
  std::vector<double> m(3, 0), v(3, 0), w(init.begin(), init.end());
  for (int t = 1; t <= 3; ++t) {
    for (int i = 0; i < 3; ++i) ps.grad(a).data[i] = static_cast<float>(0.3 * (i + 1) - 0.1 * t);
    ps.grad_storage(f).data[0] = 1.0f;
    opt.step();
    for (int i = 0; i < 3; ++i) {
      const double g = 0.3 * (i + 1) - 0.1 * t;
      m[i] = 0.9 * m[i] + 0.1 * g;
      v[i] = 0.999 * v[i] + 0.001 * g * g;
      const double mh = m[i] / (1 - std::pow(0.9, t));
      w[i] -= 0.1 * mh / (std::sqrt(v[i]) / std::sqrt(1 - std::pow(0.999, t)) + 1e-5);
      EXPECT_NEAR(ps.value(a).data[i], w[i], 1e-5);
    }
  }
  EXPECT_EQ(ps.value(f).data[0], 7.0f);
  EXPECT_EQ(opt.steps(), 3);
}

TEST(AdamW, DecoupledWeightDecay) {
  ParamStore ps;
  const auto a = ps.add("a", {1});
  ps.finalize();
  ps.value(a).data[0] = 2.0f;
  AdamConfig cfg;
  cfg.lr = 0.01f;
  cfg.weight_decay = 0.5f;
  cfg.decoupled_weight_decay = true;
  Adam opt(ps, cfg);
  ps.grad(a).data[0] = 0.0f;
  opt.step();  // zero gradient: only the decay acts
  EXPECT_NEAR(ps.value(a).data[0], 2.0 * (1 - 0.01 * 0.5), 1e-7);
}

// The vectorised step over a parameter long enough for the vector loop and its tail, in the
// three weight-decay forms, against the formula in double.
TEST(Adam, LongParametersMatchTheFormulaInEveryDecayForm) {
  for (int form = 0; form < 3; ++form) {
    ParamStore ps;
    const auto a = ps.add("a", {1003});
    ps.finalize();
    Rng rng(7);
    std::vector<double> w(1003), m(1003, 0.0), v(1003, 0.0);
    for (int i = 0; i < 1003; ++i) w[i] = ps.value(a).data[i] = rng.normal();
    AdamConfig cfg;
    cfg.lr = 0.01f;
    cfg.weight_decay = form == 0 ? 0.0f : 0.1f;
    cfg.decoupled_weight_decay = form == 1;
    Adam opt(ps, cfg);
    for (int t = 1; t <= 3; ++t) {
      for (int i = 0; i < 1003; ++i) ps.grad(a).data[i] = rng.normal();
      std::vector<double> g(1003);
      for (int i = 0; i < 1003; ++i) g[i] = ps.grad(a).data[i];
      opt.step();
      double worst = 0.0;
      for (int i = 0; i < 1003; ++i) {
        if (form == 1) w[i] *= 1.0 - 0.01 * 0.1;
        if (form == 2) g[i] += 0.1 * w[i];
        m[i] = 0.9 * m[i] + 0.1 * g[i];
        v[i] = 0.999 * v[i] + 0.001 * g[i] * g[i];
        const double mh = m[i] / (1 - std::pow(0.9, t));
        w[i] -= 0.01 * mh / (std::sqrt(v[i]) / std::sqrt(1 - std::pow(0.999, t)) + 1e-5);
        worst = std::max(worst, std::abs(ps.value(a).data[i] - w[i]));
      }
      EXPECT_LT(worst, 1e-5) << "form " << form << ", step " << t;
    }
  }
}

// The norm's partial sums (8 interleaved, in double) against a long double sum, over
// parameters whose sizes are not multiples of 8.
TEST(ClipGradNorm, NormOfLongGradientsMatchesALongDoubleSum) {
  ParamStore ps;
  const auto a = ps.add("a", {10007});
  const auto b = ps.add("b", {5});
  ps.finalize();
  Rng rng(3);
  long double ss = 0.0L;
  for (const auto id : {a, b}) {
    const TensorView g = ps.grad(id);
    for (int64_t i = 0; i < g.numel(); ++i) {
      g.data[i] = rng.normal() * (i % 2 == 0 ? 1.0f : 1e-3f);
      ss += static_cast<long double>(g.data[i]) * g.data[i];
    }
  }
  const double expected = static_cast<double>(std::sqrt(ss));
  EXPECT_NEAR(grad_norm(ps), expected, 1e-12 * expected);
}

TEST(ClipGradNorm, ReturnsPreClipNormAndScales) {
  ParamStore ps;
  const auto a = ps.add("a", {2});
  const auto f = ps.add("f", {1});
  ps.finalize();
  ps.grad(a).data[0] = 3.0f;
  ps.grad(a).data[1] = 4.0f;
  ps.grad_storage(f).data[0] = 100.0f;
  ps.set_frozen(f, true);
  EXPECT_NEAR(grad_norm(ps), 5.0, 1e-9);
  const double n = clip_grad_norm(ps, 0.5);
  EXPECT_NEAR(n, 5.0, 1e-9);
  const double s = 0.5 / (5.0 + 1e-6);
  EXPECT_NEAR(ps.grad(a).data[0], 3.0 * s, 1e-7);
  EXPECT_NEAR(ps.grad(a).data[1], 4.0 * s, 1e-7);
  EXPECT_EQ(ps.grad_storage(f).data[0], 100.0f);
  EXPECT_NEAR(clip_grad_norm(ps, 10.0), 0.5, 1e-6);  // below the limit: unchanged
  EXPECT_NEAR(ps.grad(a).data[0], 3.0 * s, 1e-7);
}

}  // namespace
}  // namespace vlmhrl::model
