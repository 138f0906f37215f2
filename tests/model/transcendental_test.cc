// The vectorizable exp, tanh and erf against double precision over dense grids, and the
// same bits whether an element is computed alone or inside a vectorized loop.
#include "vlmhrl/model/ops/transcendental.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

namespace vlmhrl::model {
namespace {

// Every float step of `step` between lo and hi, both ends included.
std::vector<float> grid(float lo, float hi, float step) {
  std::vector<float> xs;
  for (double x = lo; x <= hi; x += step) xs.push_back(static_cast<float>(x));
  xs.push_back(hi);
  return xs;
}

// The largest |fast(x) - exact(x)| over the grid, printed.
template <class Fast, class Exact>
double worst_error(float lo, float hi, float step, Fast fast, Exact exact) {
  double worst = 0.0;
  for (float x : grid(lo, hi, step)) worst = std::max(worst, std::fabs(fast(x) - exact(double{x})));
  std::printf("worst %g\n", worst);
  return worst;
}

float ulp_distance(float a, double exact) {
  const float e = static_cast<float>(exact);
  return std::fabs(a - e) / (std::nextafter(std::fabs(e), INFINITY) - std::fabs(e));
}

TEST(Transcendental, ExpWithinTwoUlp) {
  float worst = 0.0f;
  for (float y : grid(-87.0f, 88.0f, 1.7e-4f))
    worst = std::max(worst, ulp_distance(fastmath::exp(y), std::exp(double{y})));
  std::printf("worst %g\n", static_cast<double>(worst));
  EXPECT_LE(worst, 2.0f);
  EXPECT_EQ(fastmath::exp(0.0f), 1.0f);
}

TEST(Transcendental, TanhWithinAbsoluteBound) {
  EXPECT_LE(
      worst_error(-12.0f, 12.0f, 1.3e-5f, fastmath::tanh, [](double x) { return std::tanh(x); }),
      2.5e-7);
  EXPECT_EQ(fastmath::tanh(0.0f), 0.0f);
  EXPECT_NEAR(fastmath::tanh(20.0f), 1.0f, 6e-8f);
  EXPECT_NEAR(fastmath::tanh(-20.0f), -1.0f, 6e-8f);
  EXPECT_EQ(fastmath::tanh(-0.0f), 0.0f);
}

TEST(Transcendental, ErfWithinAbsoluteBound) {
  EXPECT_LE(worst_error(-6.0f, 6.0f, 1.1e-5f, fastmath::erf, [](double x) { return std::erf(x); }),
            2.5e-7);
  EXPECT_EQ(fastmath::erf(10.0f), 1.0f);
  EXPECT_EQ(fastmath::erf(-10.0f), -1.0f);
}

TEST(Transcendental, NanPropagates) {
  const float nan = std::nanf("");
  EXPECT_TRUE(std::isnan(fastmath::exp(nan)));
  EXPECT_TRUE(std::isnan(fastmath::tanh(nan)));
  EXPECT_TRUE(std::isnan(fastmath::erf(nan)));
}

// A loop the compiler vectorizes must give the bits of the one-at-a-time calls.
TEST(Transcendental, LoopAndSingleCallsAgreeBitwise) {
  std::vector<float> x = grid(-9.0f, 9.0f, 1.7e-3f), t(x.size()), e(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) {
    t[i] = fastmath::tanh(x[i]);
    e[i] = fastmath::erf(x[i]);
  }
  for (std::size_t i = 0; i < x.size(); i += 97) {
    volatile float xi = x[i];
    const float ti = fastmath::tanh(xi), ei = fastmath::erf(xi);
    EXPECT_EQ(std::memcmp(&ti, &t[i], sizeof ti), 0) << x[i];
    EXPECT_EQ(std::memcmp(&ei, &e[i], sizeof ei), 0) << x[i];
  }
}

}  // namespace
}  // namespace vlmhrl::model
