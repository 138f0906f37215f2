// LayerNorm over the last dimension (docs/design/backward.md §5.2).
#include "vlmhrl/model/ops/layernorm.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "../scratch.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

namespace {

// sum_c f(c) over [0, n) in 8 partial sums (lane l takes c = l mod 8), combined pairwise in a
// fixed order: the compiler vectorizes it (a single running sum is one add chain of n
// latencies, most of the op's time at C = 768), and the order does not depend on threads.
template <class F>
float lane_sum(int64_t n, F f) {
  float acc[8] = {};
  int64_t c = 0;
  for (; c + 8 <= n; c += 8) {
    for (int l = 0; l < 8; ++l) acc[l] += f(c + l);
  }
  for (int l = 0; c < n; ++c, ++l) acc[l] += f(c);
  return ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]));
}

void check_ln(const char* op, TensorView x, TensorView y, TensorView weight, TensorView bias,
              TensorView mean, TensorView rstd) {
  check_same_shape(op, "inp", x, "out/dout", y);
  if (!weight.empty()) check_numel(op, "weight", weight, x.cols());
  if (!bias.empty()) check_numel(op, "bias", bias, x.cols());
  check_numel(op, "mean", mean, x.rows());
  check_numel(op, "rstd", rstd, x.rows());
}
}  // namespace

// Per row of C: mean, biased variance, rstd = 1/sqrt(var + eps), out = xhat * w + b.
void layernorm_forward(TensorView out, TensorView mean, TensorView rstd, TensorView inp,
                       TensorView weight, TensorView bias, float eps) {
  check_ln("layernorm_forward", inp, out, weight, bias, mean, rstd);
  const int64_t R = inp.rows(), C = inp.cols();
  parallel_for(R, 16, [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      const float* x = inp.data + r * C;
      float* y = out.data + r * C;
      const float m = lane_sum(C, [&](int64_t c) { return x[c]; }) / static_cast<float>(C);
      const float v =
          lane_sum(C, [&](int64_t c) { return (x[c] - m) * (x[c] - m); }) / static_cast<float>(C);
      const float s = 1.0f / std::sqrt(v + eps);
      for (int64_t c = 0; c < C; ++c) {
        const float xh = (x[c] - m) * s;
        y[c] = xh * (weight.empty() ? 1.0f : weight.data[c]) + (bias.empty() ? 0.0f : bias.data[c]);
      }
      mean.data[r] = m;
      rstd.data[r] = s;
    }
  });
}

// g = w * dout; dinp += rstd (g - mean(g) - xhat mean(g xhat)); dw += dout xhat; db += dout.
// Parameter gradients are summed per row chunk in scratch rows, then added in chunk order.
void layernorm_backward(TensorView dinp, TensorView dweight, TensorView dbias, TensorView dout,
                        TensorView inp, TensorView weight, TensorView mean, TensorView rstd) {
  check_ln("layernorm_backward", inp, dout, weight, TensorView(), mean, rstd);
  if (!dweight.empty()) check_numel("layernorm_backward", "dweight", dweight, inp.cols());
  if (!dinp.empty()) check_same_shape("layernorm_backward", "dinp", dinp, "inp", inp);
  if (!dbias.empty()) check_numel("layernorm_backward", "dbias", dbias, inp.cols());
  const int64_t R = inp.rows(), C = inp.cols();
  // A fixed number of row chunks (not the thread count), so the sums are reproducible with any
  // number of threads. One partial [2, C] per chunk; chunk k covers rows [R k/T, R (k+1)/T).
  const int64_t T = std::clamp<int64_t>((R + 63) / 64, 1, 8);
  float* partial = detail::scratch_floats(0, static_cast<size_t>(2 * C * T));
  std::memset(partial, 0, sizeof(float) * static_cast<size_t>(2 * C * T));
  const bool params = !dweight.empty() || !dbias.empty();
  parallel_for(T, 1, [&](int64_t k0, int64_t k1) {
    for (int64_t k = k0; k < k1; ++k) {
      float* pw = partial + 2 * C * k;
      float* pb = pw + C;
      for (int64_t r = R * k / T; r < R * (k + 1) / T; ++r) {
        const float* x = inp.data + r * C;
        const float* g = dout.data + r * C;
        const float m = mean.data[r], s = rstd.data[r];
        float mg, mgx;
        auto means = [&](auto gw) {
          mg = lane_sum(C, gw) / static_cast<float>(C);
          mgx = lane_sum(C, [&](int64_t c) { return gw(c) * ((x[c] - m) * s); }) /
                static_cast<float>(C);
        };
        if (weight.empty()) {
          means([&](int64_t c) { return g[c]; });
        } else {
          means([&](int64_t c) { return g[c] * weight.data[c]; });
        }
        if (params) {
          for (int64_t c = 0; c < C; ++c) {
            pw[c] += g[c] * ((x[c] - m) * s);
            pb[c] += g[c];
          }
        }
        if (!dinp.empty()) {
          float* dx = dinp.data + r * C;
          for (int64_t c = 0; c < C; ++c) {
            const float xh = (x[c] - m) * s;
            const float gw = g[c] * (weight.empty() ? 1.0f : weight.data[c]);
            dx[c] += s * (gw - mg - xh * mgx);
          }
        }
      }
    }
  });
  for (int64_t k = 0; k < T; ++k) {
    const float* pw = partial + 2 * C * k;
    if (!dweight.empty()) {
      for (int64_t c = 0; c < C; ++c) dweight.data[c] += pw[c];
    }
    if (!dbias.empty()) {
      for (int64_t c = 0; c < C; ++c) dbias.data[c] += pw[C + c];
    }
  }
}

}  // namespace vlmhrl::model
