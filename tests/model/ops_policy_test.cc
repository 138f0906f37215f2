// Tests for the policy-side ops: categorical log-prob/entropy/sampling, PPO loss terms,
// dropout.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "gradcheck.h"
#include "vlmhrl/model/ops.h"

namespace vlmhrl::model {
namespace {

using namespace testing;  // gradcheck.h: gradcheck, random_vector, view, weighted_sum, zeros

TEST(Categorical, LogProbEntropyAndCombinedGradient) {
  const int64_t B = 3, A = 7;
  auto z = random_vector(B * A, 1, -2.0f, 2.0f);
  std::vector<int32_t> act = {2, 6, 0};
  auto logp = zeros(B * A), lpa = zeros(B), ent = zeros(B);
  auto c_lp = random_vector(B, 2), c_h = random_vector(B, 3);
  auto forward = [&] {
    categorical_forward(view(logp, {B, A}), view(lpa, {B}), view(ent, {B}), view(z, {B, A}), act);
    return weighted_sum(lpa, c_lp) + weighted_sum(ent, c_h);
  };
  forward();
  for (int64_t b = 0; b < B; ++b) {
    double m = -1e30, s = 0, h = 0;
    for (int64_t k = 0; k < A; ++k) m = std::max<double>(m, z[b * A + k]);
    for (int64_t k = 0; k < A; ++k) s += std::exp(z[b * A + k] - m);
    const double lse = m + std::log(s);
    for (int64_t k = 0; k < A; ++k) {
      const double l = z[b * A + k] - lse;
      h -= std::exp(l) * l;
    }
    EXPECT_NEAR(lpa[b], z[b * A + act[b]] - lse, 1e-5);
    EXPECT_NEAR(ent[b], h, 1e-5);
  }
  auto dz = zeros(B * A);
  categorical_backward(view(dz, {B, A}), view(c_lp, {B}), view(c_h, {B}), view(logp, {B, A}), act);
  EXPECT_GRADCHECK(gradcheck("categorical dlogits", forward, z, dz));
  std::vector<int32_t> bad = {0, 7, 0};
  EXPECT_THROW(
      categorical_forward(view(logp, {B, A}), view(lpa, {B}), TensorView(), view(z, {B, A}), bad),
      std::invalid_argument);
}

TEST(Categorical, SamplingFollowsTheDistributionAndIsSeeded) {
  std::vector<float> p = {0.1f, 0.6f, 0.0f, 0.3f}, logp(4);
  for (int k = 0; k < 4; ++k) logp[k] = std::log(p[k]);
  Rng rng(42), again(42);
  std::vector<int> counts(4, 0);
  const int n = 20000;
  for (int i = 0; i < n; ++i) {
    const int32_t a = categorical_sample(logp.data(), 4, rng);
    EXPECT_EQ(a, categorical_sample(logp.data(), 4, again));
    ++counts[a];
  }
  EXPECT_EQ(counts[2], 0);
  for (int k : {0, 1, 3}) EXPECT_NEAR(counts[k] / static_cast<double>(n), p[k], 0.015);
  EXPECT_EQ(categorical_argmax(logp.data(), 4), 1);
  std::vector<float> tie = {1.0f, 3.0f, 3.0f};
  EXPECT_EQ(categorical_argmax(tie.data(), 3), 1);
}

// A logit of -1e9 (an action the task masks) has probability exactly 0: it adds nothing to
// the entropy, gets no gradient, and no uniform draws it, not even at the ends of [0, 1).
TEST(Categorical, MaskedEntriesAreNeverDrawnAndGetNoGradient) {
  std::vector<float> z = {-1e9f, 0.5f, -1e9f, -0.2f, -1e9f}, logp = zeros(5), ent = zeros(1);
  categorical_forward(view(logp, {1, 5}), TensorView(), view(ent, {1}), view(z, {1, 5}), {});
  for (int k : {0, 2, 4}) EXPECT_EQ(std::exp(logp[k]), 0.0f);
  const double p1 = 1.0 / (1.0 + std::exp(-0.7));
  EXPECT_NEAR(ent[0], -(p1 * std::log(p1) + (1 - p1) * std::log(1 - p1)), 1e-6);
  for (double u : {0.0, 0.25, 0.5, 0.999999, std::nextafter(1.0, 0.0)}) {
    const int32_t a = categorical_sample(logp.data(), 5, u);
    EXPECT_TRUE(a == 1 || a == 3) << "u " << u << " drew " << a;
  }
  EXPECT_EQ(categorical_sample(logp.data(), 5, 0.0), 1);
  EXPECT_EQ(categorical_sample(logp.data(), 5, std::nextafter(1.0, 0.0)), 3);
  std::vector<float> dz = zeros(5), c_lp = {0.7f}, c_h = {-0.4f};
  const std::vector<int32_t> act = {3};
  categorical_backward(view(dz, {1, 5}), view(c_lp, {1}), view(c_h, {1}), view(logp, {1, 5}), act);
  for (int k : {0, 2, 4}) EXPECT_EQ(dz[k], 0.0f);
  EXPECT_NE(dz[1], 0.0f);
}

TEST(Ppo, PolicyAndValueTermsAndTheirGradients) {
  const float eps = 0.2f;
  // Samples inside and outside the clip range, with both signs of the advantage.
  std::vector<float> logp = {0.0f, 0.5f, -0.5f, 0.05f, 0.4f, -0.4f},
                     old = {0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f},
                     adv = {1.0f, 1.0f, -1.0f, -2.0f, -1.0f, 1.0f};
  const int64_t N = 6;
  auto loss = zeros(N), w = random_vector(N, 5);
  auto fpol = [&] {
    ppo_policy_loss_forward(view(loss, {N}), view(logp, {N}), view(old, {N}), view(adv, {N}), eps);
    return weighted_sum(loss, w);
  };
  fpol();
  EXPECT_FLOAT_EQ(loss[0], -1.0f);
  EXPECT_NEAR(loss[1], -1.2f, 1e-6);  // clipped at 1 + eps
  auto dlogp = zeros(N);
  ppo_policy_loss_backward(view(dlogp, {N}), view(w, {N}), view(logp, {N}), view(old, {N}),
                           view(adv, {N}), eps);
  EXPECT_EQ(dlogp[1], 0.0f);  // A > 0, ratio > 1 + eps
  EXPECT_EQ(dlogp[2], 0.0f);  // A < 0, ratio < 1 - eps
  testing::GradcheckOptions opt;
  opt.step = 1e-3;
  EXPECT_GRADCHECK(gradcheck("ppo policy dlogp", fpol, logp, dlogp, opt));

  std::vector<float> v = {1.0f, 1.5f, 0.5f, 0.9f, 2.0f}, vold = {1.0f, 1.0f, 1.0f, 1.0f, 1.0f},
                     ret = {2.0f, 0.0f, 0.0f, 1.2f, 3.5f};
  const int64_t M = 5;
  auto vloss = zeros(M), vw = random_vector(M, 6);
  auto fval = [&] {
    ppo_value_loss_forward(view(vloss, {M}), view(v, {M}), view(vold, {M}), view(ret, {M}), eps);
    return weighted_sum(vloss, vw);
  };
  fval();
  EXPECT_FLOAT_EQ(vloss[0], 1.0f);
  // v = 1.5 clipped to 1.2; (1.5-0)^2 = 2.25 > 1.44: the unclipped term wins.
  EXPECT_FLOAT_EQ(vloss[1], 2.25f);
  auto dv = zeros(M);
  ppo_value_loss_backward(view(dv, {M}), view(vw, {M}), view(v, {M}), view(vold, {M}),
                          view(ret, {M}), eps);
  EXPECT_GRADCHECK(gradcheck("ppo value dvalue", fval, v, dv, opt));
  // Sample 4: v = 2.0 is clipped to 1.2 and (1.2 - 3.5)^2 > (2 - 3.5)^2: clipped branch, no grad.
  EXPECT_EQ(dv[4], 0.0f);
}

TEST(Dropout, SeededMaskScalesKeptValuesAndRoutesGradient) {
  const int64_t n = 10000;
  auto x = random_vector(n, 7), y = zeros(n), mask = zeros(n), y2 = zeros(n), mask2 = zeros(n);
  dropout_forward(view(y, {n}), view(mask, {n}), view(x, {n}), 0.1f, 99);
  dropout_forward(view(y2, {n}), view(mask2, {n}), view(x, {n}), 0.1f, 99);
  EXPECT_EQ(mask, mask2);
  int dropped = 0;
  for (int64_t i = 0; i < n; ++i) {
    if (mask[i] == 0.0f) {
      ++dropped;
      EXPECT_EQ(y[i], 0.0f);
    } else {
      EXPECT_FLOAT_EQ(mask[i], 1.0f / 0.9f);
      EXPECT_FLOAT_EQ(y[i], x[i] / 0.9f);
    }
  }
  EXPECT_NEAR(dropped / static_cast<double>(n), 0.1, 0.01);
  dropout_forward(view(y2, {n}), view(mask2, {n}), view(x, {n}), 0.1f, 100);
  EXPECT_NE(mask, mask2);
  auto dy = random_vector(n, 8), dx = zeros(n);
  dropout_backward(view(dx, {n}), view(dy, {n}), view(mask, {n}));
  for (int64_t i = 0; i < n; i += 97) EXPECT_FLOAT_EQ(dx[i], dy[i] * mask[i]);
  dropout_forward(view(y2, {n}), view(mask2, {n}), view(x, {n}), 0.0f, 1);
  EXPECT_EQ(y2, x);
}

}  // namespace
}  // namespace vlmhrl::model
