// Softmax and log-softmax over the last dimension (docs/design/backward.md §5.4, §5.16).
#include "vlmhrl/model/ops/softmax.h"

#include <cmath>

#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

namespace {
template <class F>
void rows_parallel(TensorView t, F f) {
  const int64_t C = t.cols();
  parallel_for(t.rows(), C >= 256 ? 4 : 64, [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) f(r, C);
  });
}
}  // namespace

void softmax_forward(TensorView out, TensorView inp) {
  check_same_shape("softmax_forward", "out", out, "inp", inp);
  rows_parallel(inp, [&](int64_t r, int64_t C) {
    const float* x = inp.data + r * C;
    float* y = out.data + r * C;
    float m = x[0];
    for (int64_t c = 1; c < C; ++c) m = std::max(m, x[c]);
    float s = 0.0f;
    for (int64_t c = 0; c < C; ++c) {
      y[c] = std::exp(x[c] - m);
      s += y[c];
    }
    const float inv = 1.0f / s;
    for (int64_t c = 0; c < C; ++c) y[c] *= inv;
  });
}

// dx = y (dy - sum(dy y)).
void softmax_backward(TensorView dinp, TensorView dout, TensorView out) {
  if (dinp.empty()) return;
  check_same_shape("softmax_backward", "dout", dout, "out", out);
  check_same_shape("softmax_backward", "dinp", dinp, "out", out);
  rows_parallel(out, [&](int64_t r, int64_t C) {
    const float* y = out.data + r * C;
    const float* g = dout.data + r * C;
    float* dx = dinp.data + r * C;
    float s = 0.0f;
    for (int64_t c = 0; c < C; ++c) s += g[c] * y[c];
    for (int64_t c = 0; c < C; ++c) dx[c] += y[c] * (g[c] - s);
  });
}

// y = x - max - log(sum(exp(x - max))).
void log_softmax_forward(TensorView out, TensorView inp) {
  check_same_shape("log_softmax_forward", "out", out, "inp", inp);
  rows_parallel(inp, [&](int64_t r, int64_t C) {
    const float* x = inp.data + r * C;
    float* y = out.data + r * C;
    float m = x[0];
    for (int64_t c = 1; c < C; ++c) m = std::max(m, x[c]);
    float s = 0.0f;
    for (int64_t c = 0; c < C; ++c) s += std::exp(x[c] - m);
    const float ls = std::log(s);
    for (int64_t c = 0; c < C; ++c) y[c] = (x[c] - m) - ls;
  });
}

// dx = dy - exp(y) sum(dy).
void log_softmax_backward(TensorView dinp, TensorView dout, TensorView out) {
  if (dinp.empty()) return;
  check_same_shape("log_softmax_backward", "dout", dout, "out", out);
  check_same_shape("log_softmax_backward", "dinp", dinp, "out", out);
  rows_parallel(out, [&](int64_t r, int64_t C) {
    const float* y = out.data + r * C;
    const float* g = dout.data + r * C;
    float* dx = dinp.data + r * C;
    float s = 0.0f;
    for (int64_t c = 0; c < C; ++c) s += g[c];
    for (int64_t c = 0; c < C; ++c) dx[c] += g[c] - std::exp(y[c]) * s;
  });
}

}  // namespace vlmhrl::model
