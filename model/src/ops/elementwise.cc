// Residual add, elementwise multiply, FiLM and the gated residual (docs/design/backward.md §5.11,
// §5.13).
#include "vlmhrl/model/ops/elementwise.h"

#include <cmath>

#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

namespace {
template <class F>
void map_parallel(int64_t n, F f) {
  parallel_for(n, 8192, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) f(i);
  });
}
}  // namespace

void residual_forward(TensorView out, TensorView a, TensorView b) {
  check_present("residual_forward", "a", a);
  check_numel("residual_forward", "b", b, a.numel());
  check_numel("residual_forward", "out", out, a.numel());
  map_parallel(a.numel(), [&](int64_t i) { out.data[i] = a.data[i] + b.data[i]; });
}

void residual_backward(TensorView da, TensorView db, TensorView dout) {
  check_present("residual_backward", "dout", dout);
  if (!da.empty()) check_numel("residual_backward", "da", da, dout.numel());
  if (!db.empty()) check_numel("residual_backward", "db", db, dout.numel());
  map_parallel(dout.numel(), [&](int64_t i) {
    if (!da.empty()) da.data[i] += dout.data[i];
    if (!db.empty()) db.data[i] += dout.data[i];
  });
}

void mul_forward(TensorView out, TensorView a, TensorView b) {
  check_present("mul_forward", "a", a);
  check_numel("mul_forward", "b", b, a.numel());
  check_numel("mul_forward", "out", out, a.numel());
  map_parallel(a.numel(), [&](int64_t i) { out.data[i] = a.data[i] * b.data[i]; });
}

void mul_backward(TensorView da, TensorView db, TensorView dout, TensorView a, TensorView b) {
  check_present("mul_backward", "dout", dout);
  check_numel("mul_backward", "a", a, dout.numel());
  check_numel("mul_backward", "b", b, dout.numel());
  if (!da.empty()) check_numel("mul_backward", "da", da, dout.numel());
  if (!db.empty()) check_numel("mul_backward", "db", db, dout.numel());
  map_parallel(dout.numel(), [&](int64_t i) {
    if (!da.empty()) da.data[i] += dout.data[i] * b.data[i];
    if (!db.empty()) db.data[i] += dout.data[i] * a.data[i];
  });
}

namespace {
// v [N,C,S...]: returns S (the spatial size) after checking gamma/beta [N,C].
int64_t check_film(const char* op, TensorView v, TensorView y, TensorView gamma, TensorView beta) {
  check_present(op, "v", v);
  if (!(v.ndim >= 3)) fail_arg(op, "v must be [N,C,H,W] or [N,C,S], got " + v.str());
  check_same_shape(op, "out/dout", y, "v", v);
  check_shape(op, "gamma", gamma, {v.shape[0], v.shape[1]});
  if (!beta.empty()) check_shape(op, "beta", beta, {v.shape[0], v.shape[1]});
  return v.numel() / (v.shape[0] * v.shape[1]);
}
}  // namespace

// out[nc, s] = v[nc, s] gamma[nc] + beta[nc]
void film_forward(TensorView out, TensorView v, TensorView gamma, TensorView beta) {
  const int64_t S = check_film("film_forward", v, out, gamma, beta);
  const int64_t NC = v.shape[0] * v.shape[1];
  parallel_for(NC, 64, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      const float g = gamma.data[i], bt = beta.empty() ? 0.0f : beta.data[i];
      for (int64_t s = 0; s < S; ++s) out.data[i * S + s] = v.data[i * S + s] * g + bt;
    }
  });
}

// dv = dout gamma; dgamma = sum_s dout v; dbeta = sum_s dout.
void film_backward(TensorView dv, TensorView dgamma, TensorView dbeta, TensorView dout,
                   TensorView v, TensorView gamma) {
  const int64_t S = check_film("film_backward", v, dout, gamma, TensorView());
  if (!dv.empty()) check_same_shape("film_backward", "dv", dv, "v", v);
  if (!dgamma.empty()) check_same_shape("film_backward", "dgamma", dgamma, "gamma", gamma);
  if (!dbeta.empty()) check_same_shape("film_backward", "dbeta", dbeta, "gamma", gamma);
  const int64_t NC = v.shape[0] * v.shape[1];
  parallel_for(NC, 64, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      const float* g = dout.data + i * S;
      const float* x = v.data + i * S;
      float sg = 0.0f, sgx = 0.0f;
      for (int64_t s = 0; s < S; ++s) {
        sg += g[s];
        sgx += g[s] * x[s];
      }
      if (!dv.empty()) {
        for (int64_t s = 0; s < S; ++s) dv.data[i * S + s] += g[s] * gamma.data[i];
      }
      if (!dgamma.empty()) dgamma.data[i] += sgx;
      if (!dbeta.empty()) dbeta.data[i] += sg;
    }
  });
}

void gated_residual_forward(TensorView out, TensorView x, TensorView f, TensorView alpha) {
  check_present("gated_residual_forward", "x", x);
  check_numel("gated_residual_forward", "f", f, x.numel());
  check_numel("gated_residual_forward", "out", out, x.numel());
  check_numel("gated_residual_forward", "alpha", alpha, 1);
  const float g = std::tanh(alpha.data[0]);
  map_parallel(x.numel(), [&](int64_t i) { out.data[i] = x.data[i] + g * f.data[i]; });
}

// dx += dout; df += tanh(a) dout; dalpha += (1 - tanh^2 a) sum(dout f).
void gated_residual_backward(TensorView dx, TensorView df, TensorView dalpha, TensorView dout,
                             TensorView f, TensorView alpha) {
  check_present("gated_residual_backward", "dout", dout);
  check_numel("gated_residual_backward", "f", f, dout.numel());
  check_numel("gated_residual_backward", "alpha", alpha, 1);
  if (!dx.empty()) check_numel("gated_residual_backward", "dx", dx, dout.numel());
  if (!df.empty()) check_numel("gated_residual_backward", "df", df, dout.numel());
  if (!dalpha.empty()) check_numel("gated_residual_backward", "dalpha", dalpha, 1);
  const float g = std::tanh(alpha.data[0]);
  const int64_t n = dout.numel();
  map_parallel(n, [&](int64_t i) {
    if (!dx.empty()) dx.data[i] += dout.data[i];
    if (!df.empty()) df.data[i] += g * dout.data[i];
  });
  if (!dalpha.empty()) {
    double s = 0.0;  // one sequential sum: reproducible with any thread count
    for (int64_t i = 0; i < n; ++i) s += static_cast<double>(dout.data[i]) * f.data[i];
    dalpha.data[0] += static_cast<float>((1.0 - static_cast<double>(g) * g) * s);
  }
}

}  // namespace vlmhrl::model
