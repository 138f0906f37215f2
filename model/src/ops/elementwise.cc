// Residual add, FiLM and the gated residual (docs/design/backward.md §5.11,
// §5.13).
#include "vlmhrl/model/ops/elementwise.h"

#include <cmath>

#include "map_parallel.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

void residual_forward(TensorView out, TensorView a, TensorView b) {
  check_present("residual_forward", "a", a);
  check_numel("residual_forward", "b", b, a.numel());
  check_numel("residual_forward", "out", out, a.numel());
  float* y = out.data;
  const float *x = a.data, *z = b.data;
  detail::map_parallel(a.numel(), 8192, [=](int64_t i) { y[i] = x[i] + z[i]; });
}

void residual_backward(TensorView da, TensorView db, TensorView dout) {
  check_present("residual_backward", "dout", dout);
  if (!da.empty()) check_numel("residual_backward", "da", da, dout.numel());
  if (!db.empty()) check_numel("residual_backward", "db", db, dout.numel());
  detail::map_parallel(dout.numel(), 8192, [&](int64_t i) {
    if (!da.empty()) da.data[i] += dout.data[i];
    if (!db.empty()) db.data[i] += dout.data[i];
  });
}

namespace {
// v [N,S...,C]: returns S (the number of positions) after checking gamma/beta [N,C].
int64_t check_film(const char* op, TensorView v, TensorView y, TensorView gamma, TensorView beta) {
  check_present(op, "v", v);
  if (!(v.ndim >= 3)) fail_arg(op, "v must be [N,S,C] or [N,H,W,C], got " + v.str());
  check_same_shape(op, "out/dout", y, "v", v);
  const int64_t N = v.shape[0], C = v.shape[v.ndim - 1];
  check_shape(op, "gamma", gamma, {N, C});
  if (!beta.empty()) check_shape(op, "beta", beta, {N, C});
  return v.numel() / (N * C);
}
}  // namespace

// out[n, s, c] = v[n, s, c] gamma[n, c] + beta[n, c]
void film_forward(TensorView out, TensorView v, TensorView gamma, TensorView beta) {
  const int64_t S = check_film("film_forward", v, out, gamma, beta);
  const int64_t N = v.shape[0], C = gamma.shape[1];
  parallel_for(N * S, 64, [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      const float* g = gamma.data + (r / S) * C;
      const float* b = beta.empty() ? nullptr : beta.data + (r / S) * C;
      const float* x = v.data + r * C;
      float* o = out.data + r * C;
      if (b) {
        for (int64_t c = 0; c < C; ++c) o[c] = x[c] * g[c] + b[c];
      } else {
        for (int64_t c = 0; c < C; ++c) o[c] = x[c] * g[c];
      }
    }
  });
}

// dv = dout gamma; dgamma = sum_s dout v; dbeta = sum_s dout. Images split across threads.
void film_backward(TensorView dv, TensorView dgamma, TensorView dbeta, TensorView dout,
                   TensorView v, TensorView gamma) {
  const int64_t S = check_film("film_backward", v, dout, gamma, TensorView());
  if (!dv.empty()) check_same_shape("film_backward", "dv", dv, "v", v);
  if (!dgamma.empty()) check_same_shape("film_backward", "dgamma", dgamma, "gamma", gamma);
  if (!dbeta.empty()) check_same_shape("film_backward", "dbeta", dbeta, "gamma", gamma);
  const int64_t N = v.shape[0], C = gamma.shape[1];
  parallel_for(N, 1, [&](int64_t n0, int64_t n1) {
    for (int64_t n = n0; n < n1; ++n) {
      const float* ga = gamma.data + n * C;
      for (int64_t s = 0; s < S; ++s) {
        const int64_t r = (n * S + s) * C;
        const float* g = dout.data + r;
        if (!dv.empty()) {
          float* d = dv.data + r;
          for (int64_t c = 0; c < C; ++c) d[c] += g[c] * ga[c];
        }
        if (!dgamma.empty()) {
          float* d = dgamma.data + n * C;
          const float* x = v.data + r;
          for (int64_t c = 0; c < C; ++c) d[c] += g[c] * x[c];
        }
        if (!dbeta.empty()) {
          float* d = dbeta.data + n * C;
          for (int64_t c = 0; c < C; ++c) d[c] += g[c];
        }
      }
    }
  });
}

// out = x + tanh(alpha) f.
void gated_residual_forward(TensorView out, TensorView x, TensorView f, TensorView alpha) {
  check_present("gated_residual_forward", "x", x);
  check_numel("gated_residual_forward", "f", f, x.numel());
  check_numel("gated_residual_forward", "out", out, x.numel());
  check_numel("gated_residual_forward", "alpha", alpha, 1);
  const float g = std::tanh(alpha.data[0]);
  float* y = out.data;
  const float *xs = x.data, *fs = f.data;
  detail::map_parallel(x.numel(), 8192, [=](int64_t i) { y[i] = xs[i] + g * fs[i]; });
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
  detail::map_parallel(n, 8192, [&](int64_t i) {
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
