// Finite-difference gradient checks for the engine's ops and for whole networks.
//
// Usage: write the forward as a function that reads the current inputs and parameters and
// returns a scalar loss in double (weighted_sum(out, w) with fixed random weights w makes
// dout = w); run the backward once with dout = w to get the analytic gradients; then
// gradcheck() perturbs every (or a random subset of) coordinate(s) of one buffer by +-h,
// recomputes the loss, and compares the central difference with the analytic gradient.
// The ops run in float; the loss and the differences are taken in double, and the step is
// the float-rounded (x+h) - (x-h), so the estimate's error is dominated by float rounding of
// the forward (about 1e-7 |L| / h) plus O(h^2) truncation.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model::testing {

inline std::vector<float> random_vector(size_t n, uint64_t seed, float lo = -1.0f,
                                        float hi = 1.0f) {
  Rng rng(seed);
  std::vector<float> v(n);
  for (float& x : v) x = rng.uniform(lo, hi);
  return v;
}

inline std::vector<float> zeros(size_t n) {
  return std::vector<float>(n, 0.0f);
}

inline TensorView view(std::vector<float>& v, std::initializer_list<int64_t> dims) {
  TensorView t(v.data(), dims);
  if (static_cast<size_t>(t.numel()) != v.size()) {
    throw std::invalid_argument("view: " + std::to_string(v.size()) + " floats for shape " +
                                t.str());
  }
  return t;
}

// sum_i out[i] * w[i], in double.
inline double weighted_sum(const float* out, const float* w, size_t n) {
  double s = 0.0;
  for (size_t i = 0; i < n; ++i) s += static_cast<double>(out[i]) * w[i];
  return s;
}
inline double weighted_sum(const std::vector<float>& out, const std::vector<float>& w) {
  return weighted_sum(out.data(), w.data(), std::min(out.size(), w.size()));
}

struct GradcheckOptions {
  double step = 1e-2;  // h, absolute (inputs of order 1)
  double atol = 2e-3;
  double rtol = 2e-2;
  size_t max_checks = 0;  // 0 = every coordinate; else this many random coordinates
  uint64_t seed = 12345;
};

struct GradcheckResult {
  bool ok = true;
  size_t checked = 0;
  double max_abs_err = 0.0;
  double max_rel_err = 0.0;
  std::string message;  // the worst coordinate, or the first failing ones
};

// loss(): recomputes the forward from the current contents of x (and everything else).
// analytic: the backward's gradient of loss w.r.t. x (n values). x is restored on return.
inline GradcheckResult gradcheck(const std::string& name, const std::function<double()>& loss,
                                 float* x, size_t n, const float* analytic,
                                 const GradcheckOptions& opt = {}) {
  std::vector<size_t> idx(n);
  std::iota(idx.begin(), idx.end(), size_t{0});
  if (opt.max_checks > 0 && opt.max_checks < n) {
    Rng rng(opt.seed);
    for (size_t i = 0; i < opt.max_checks; ++i) {
      std::swap(idx[i], idx[i + rng.below(n - i)]);
    }
    idx.resize(opt.max_checks);
  }
  GradcheckResult r;
  std::ostringstream fails;
  int nfail = 0;
  for (size_t i : idx) {
    const float x0 = x[i];
    const float xp = static_cast<float>(x0 + opt.step);
    const float xm = static_cast<float>(x0 - opt.step);
    x[i] = xp;
    const double lp = loss();
    x[i] = xm;
    const double lm = loss();
    x[i] = x0;
    const double num = (lp - lm) / (static_cast<double>(xp) - static_cast<double>(xm));
    const double ana = analytic[i];
    const double err = std::abs(num - ana);
    const double rel = err / std::max(1e-12, std::max(std::abs(num), std::abs(ana)));
    ++r.checked;
    r.max_abs_err = std::max(r.max_abs_err, err);
    if (err > opt.atol) r.max_rel_err = std::max(r.max_rel_err, rel);
    if (err > opt.atol + opt.rtol * std::abs(num)) {
      r.ok = false;
      if (nfail++ < 5) {
        fails << " [" << i << "] numeric " << num << " analytic " << ana << ";";
      }
    }
  }
  std::ostringstream msg;
  msg << name << ": " << r.checked << " coordinates, max abs err " << r.max_abs_err;
  if (!r.ok) msg << ", " << nfail << " failing:" << fails.str();
  r.message = msg.str();
  return r;
}

inline GradcheckResult gradcheck(const std::string& name, const std::function<double()>& loss,
                                 std::vector<float>& x, const std::vector<float>& analytic,
                                 const GradcheckOptions& opt = {}) {
  if (x.size() != analytic.size()) {
    GradcheckResult r;
    r.ok = false;
    r.message = name + ": " + std::to_string(x.size()) + " values but " +
                std::to_string(analytic.size()) + " gradients";
    return r;
  }
  return gradcheck(name, loss, x.data(), x.size(), analytic.data(), opt);
}

}  // namespace vlmhrl::model::testing

// EXPECT_GRADCHECK(gradcheck(...)): fails the test with the result's message.
#define EXPECT_GRADCHECK(expr)                               \
  do {                                                       \
    const auto gc_result_ = (expr);                          \
    EXPECT_TRUE(gc_result_.ok) << gc_result_.message;        \
    EXPECT_GT(gc_result_.checked, 0u) << gc_result_.message; \
  } while (0)
