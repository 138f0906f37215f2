// Winograd F(2x2, 3x3) and F(4x4, 3x3) against the im2col convolution and a double-precision
// direct one: the same function within a stated tolerance per tile, on odd and even maps, both
// weight layouts, with and without bias; the input and weight gradients against im2col's; the
// same bits for any thread count.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "gradcheck.h"
#include "vlmhrl/model/ops.h"
#include "vlmhrl/model/ops/winograd.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {
namespace {

using testing::random_vector;
using testing::view;
using testing::zeros;

struct Shape {
  int64_t N, H, W, C, O;
};

constexpr WinogradTile kTiles[] = {WinogradTile::kF2x2, WinogradTile::kF4x4};
const char* name(WinogradTile t) {
  return t == WinogradTile::kF2x2 ? "F(2x2)" : "F(4x4)";
}
// Stated tolerances, as a fraction of the outputs' scale: float rounding of a 9C-term sum and
// the transforms' few additions (F(2x2)); F(4x4)'s transforms carry coefficients up to 8 and
// 1/24, which their rounding multiplies.
double tolerance(WinogradTile t) {
  return t == WinogradTile::kF2x2 ? 2e-6 : 2e-5;
}

// out[n,i,j,o] in double, straight from the definition.
std::vector<double> direct(const Shape& s, const std::vector<float>& x, const std::vector<float>& w,
                           const std::vector<float>& b) {
  std::vector<double> y(static_cast<size_t>(s.N * s.H * s.W * s.O));
  for (int64_t n = 0; n < s.N; ++n)
    for (int64_t i = 0; i < s.H; ++i)
      for (int64_t j = 0; j < s.W; ++j)
        for (int64_t o = 0; o < s.O; ++o) {
          double acc = b.empty() ? 0.0 : b[o];
          for (int64_t c = 0; c < s.C; ++c)
            for (int64_t u = 0; u < 3; ++u)
              for (int64_t v = 0; v < 3; ++v) {
                const int64_t ii = i + u - 1, jj = j + v - 1;
                if (ii < 0 || ii >= s.H || jj < 0 || jj >= s.W) continue;
                acc += static_cast<double>(w[((o * s.C + c) * 3 + u) * 3 + v]) *
                       x[((n * s.H + ii) * s.W + jj) * s.C + c];
              }
          y[((n * s.H + i) * s.W + j) * s.O + o] = acc;
        }
  return y;
}

// Prints the largest error relative to the outputs' scale (the figures docs/engine.md cites).
void report(const char* what, const Shape& s, double worst, double scale) {
  std::printf("%-22s N%lld %lldx%lld C%lld O%lld: %.2e of scale %.3g\n", what,
              static_cast<long long>(s.N), static_cast<long long>(s.H), static_cast<long long>(s.W),
              static_cast<long long>(s.C), static_cast<long long>(s.O), worst / scale, scale);
}

TEST(Winograd3x3, MatchesTheDirectConvolutionAndIm2col) {
  for (const Shape s : {Shape{3, 7, 7, 16, 24}, Shape{2, 6, 4, 5, 3}, Shape{1, 5, 9, 128, 128},
                        Shape{4, 1, 1, 8, 8}}) {
    auto x = random_vector(s.N * s.H * s.W * s.C, 11), w = random_vector(s.O * s.C * 9, 12),
         b = random_vector(s.O, 13);
    auto w_ohwi = zeros(w.size());
    conv3x3_repack_ohwi(view(w_ohwi, {s.O, 3, 3, s.C}), view(w, {s.O, s.C, 3, 3}));
    for (const bool with_bias : {true, false}) {
      const std::vector<float> bias = with_bias ? b : std::vector<float>{};
      const std::vector<double> ref = direct(s, x, w, bias);
      // The outputs' scale: what one output sums, at most 9C products of |w| |x|.
      double scale = 0.0;
      for (double r : ref) scale = std::max(scale, std::abs(r));
      auto im2col = zeros(ref.size()), cols = zeros(s.N * s.H * s.W * 9 * s.C);
      conv2d_3x3_forward(view(im2col, {s.N, s.H, s.W, s.O}), view(cols, {s.N * s.H * s.W, 9 * s.C}),
                         view(x, {s.N, s.H, s.W, s.C}), view(w, {s.O, s.C, 3, 3}),
                         with_bias ? view(b, {s.O}) : TensorView());
      double worst_im2col = 0.0;
      for (size_t k = 0; k < ref.size(); ++k)
        worst_im2col = std::max(worst_im2col, std::abs(im2col[k] - ref[k]));
      report("  im2col", s, worst_im2col, scale);
      for (const auto& [tile, layout] : {std::pair{kTiles[0], ConvLayout::kOIHW},
                                         {kTiles[0], ConvLayout::kOHWI},
                                         {kTiles[1], ConvLayout::kOIHW},
                                         {kTiles[1], ConvLayout::kOHWI}}) {
        const int64_t P = winograd_points(tile);
        auto u = zeros(P * s.C * s.O), y = zeros(ref.size());
        auto& wl = layout == ConvLayout::kOIHW ? w : w_ohwi;
        winograd_3x3_weight(
            view(u, {P, s.C, s.O}),
            layout == ConvLayout::kOIHW ? view(wl, {s.O, s.C, 3, 3}) : view(wl, {s.O, 3, 3, s.C}),
            layout);
        winograd_3x3_forward(view(y, {s.N, s.H, s.W, s.O}), view(x, {s.N, s.H, s.W, s.C}),
                             view(u, {P, s.C, s.O}), with_bias ? view(b, {s.O}) : TensorView());
        double worst = 0.0;
        for (size_t k = 0; k < ref.size(); ++k) worst = std::max(worst, std::abs(y[k] - ref[k]));
        const std::string what =
            std::string(name(tile)) + " forward " + (layout == ConvLayout::kOIHW ? "OIHW" : "OHWI");
        report(what.c_str(), s, worst, scale);
        EXPECT_LE(worst, tolerance(tile) * scale)
            << what << " N" << s.N << " " << s.H << "x" << s.W << " C" << s.C << " O" << s.O
            << " im2col's error " << worst_im2col;
      }
    }
  }
}

TEST(Winograd3x3, InputGradientMatchesIm2colsAndAccumulates) {
  for (const Shape s : {Shape{3, 7, 7, 16, 24}, Shape{2, 5, 6, 7, 3}}) {
    auto x = random_vector(s.N * s.H * s.W * s.C, 31), w = random_vector(s.O * s.C * 9, 32),
         dy = random_vector(s.N * s.H * s.W * s.O, 33), start = random_vector(x.size(), 34);
    auto cols = zeros(s.N * s.H * s.W * 9 * s.C);
    im2col_3x3(view(cols, {s.N * s.H * s.W, 9 * s.C}), view(x, {s.N, s.H, s.W, s.C}),
               ConvLayout::kOIHW);
    auto ref = start;  // both add to what the gradient holds
    conv2d_3x3_backward(view(ref, {s.N, s.H, s.W, s.C}), TensorView(), TensorView(),
                        view(dy, {s.N, s.H, s.W, s.O}), view(cols, {s.N * s.H * s.W, 9 * s.C}),
                        view(w, {s.O, s.C, 3, 3}));
    for (const WinogradTile tile : kTiles) {
      const int64_t P = winograd_points(tile);
      auto u = zeros(P * s.O * s.C), dx = start;
      winograd_3x3_weight_input_grad(view(u, {P, s.O, s.C}), view(w, {s.O, s.C, 3, 3}),
                                     ConvLayout::kOIHW);
      winograd_3x3_forward(view(dx, {s.N, s.H, s.W, s.C}), view(dy, {s.N, s.H, s.W, s.O}),
                           view(u, {P, s.O, s.C}), TensorView(), /*accumulate=*/true);
      double scale = 0.0, worst = 0.0;
      for (size_t k = 0; k < ref.size(); ++k) {
        scale = std::max(scale, static_cast<double>(std::abs(ref[k])));
        worst = std::max(worst, static_cast<double>(std::abs(dx[k] - ref[k])));
      }
      report((std::string(name(tile)) + " input gradient").c_str(), s, worst, scale);
      EXPECT_LE(worst, tolerance(tile) * scale) << name(tile);
    }
  }
}

TEST(Winograd3x3, WeightGradientMatchesIm2colsAndAccumulates) {
  for (const Shape s : {Shape{3, 7, 7, 16, 24}, Shape{2, 5, 6, 7, 3}, Shape{8, 7, 7, 128, 128}}) {
    auto x = random_vector(s.N * s.H * s.W * s.C, 41), w = random_vector(s.O * s.C * 9, 42),
         dy = random_vector(s.N * s.H * s.W * s.O, 43), start = random_vector(w.size(), 44),
         bstart = random_vector(s.O, 45);
    auto cols = zeros(s.N * s.H * s.W * 9 * s.C);
    im2col_3x3(view(cols, {s.N * s.H * s.W, 9 * s.C}), view(x, {s.N, s.H, s.W, s.C}),
               ConvLayout::kOIHW);
    auto ref = start, dref = bstart;  // both add to what the gradients hold
    conv2d_3x3_backward(TensorView(), view(ref, {s.O, s.C, 3, 3}), view(dref, {s.O}),
                        view(dy, {s.N, s.H, s.W, s.O}), view(cols, {s.N * s.H * s.W, 9 * s.C}),
                        view(w, {s.O, s.C, 3, 3}));
    for (const WinogradTile tile : kTiles) {
      auto dw = start, db = bstart;
      winograd_3x3_weight_grad(view(dw, {s.O, s.C, 3, 3}), view(db, {s.O}),
                               view(x, {s.N, s.H, s.W, s.C}), view(dy, {s.N, s.H, s.W, s.O}), tile);
      double scale = 0.0, worst = 0.0, worst_b = 0.0;
      for (size_t k = 0; k < ref.size(); ++k) {
        scale = std::max(scale, static_cast<double>(std::abs(ref[k] - start[k])));
        worst = std::max(worst, static_cast<double>(std::abs(dw[k] - ref[k])));
      }
      for (size_t k = 0; k < dref.size(); ++k) {
        worst_b = std::max(worst_b, static_cast<double>(std::abs(db[k] - dref[k])));
      }
      report((std::string(name(tile)) + " weight gradient").c_str(), s, worst, scale);
      EXPECT_LE(worst, tolerance(tile) * scale) << name(tile);
      EXPECT_LE(worst_b, 1e-4);
    }
  }
}

TEST(Winograd3x3, SameBitsForAnyThreadCount) {
  const Shape s{5, 7, 7, 64, 32};
  auto x = random_vector(s.N * s.H * s.W * s.C, 21), w = random_vector(s.O * s.C * 9, 22),
       b = random_vector(s.O, 23);
  for (const WinogradTile tile : kTiles) {
    const int64_t P = winograd_points(tile);
    auto u = zeros(P * s.C * s.O);
    winograd_3x3_weight(view(u, {P, s.C, s.O}), view(w, {s.O, s.C, 3, 3}), ConvLayout::kOIHW);
    std::vector<std::vector<float>> outs;
    for (int threads : {1, 2, 3}) {
      set_num_threads(threads);
      auto y = zeros(s.N * s.H * s.W * s.O);
      winograd_3x3_forward(view(y, {s.N, s.H, s.W, s.O}), view(x, {s.N, s.H, s.W, s.C}),
                           view(u, {P, s.C, s.O}), view(b, {s.O}));
      auto dw = zeros(w.size()), db = zeros(b.size());
      winograd_3x3_weight_grad(view(dw, {s.O, s.C, 3, 3}), view(db, {s.O}),
                               view(x, {s.N, s.H, s.W, s.C}), view(y, {s.N, s.H, s.W, s.O}), tile);
      y.insert(y.end(), dw.begin(), dw.end());
      y.insert(y.end(), db.begin(), db.end());
      outs.push_back(y);
    }
    set_num_threads(1);
    EXPECT_EQ(outs[0], outs[1]) << name(tile);
    EXPECT_EQ(outs[0], outs[2]) << name(tile);
  }
}

TEST(Winograd3x3, ATransformOfNeitherTileIsRejected) {
  auto u = zeros(25 * 2 * 2), w = zeros(2 * 2 * 9);
  EXPECT_THROW(winograd_3x3_weight(view(u, {25, 2, 2}), view(w, {2, 2, 3, 3}), ConvLayout::kOIHW),
               std::invalid_argument);
}

}  // namespace
}  // namespace vlmhrl::model
