// Elementwise activations: gelu (erf and tanh forms), relu, tanh (docs/design/backward.md
// §5.3, §5.14).
#include "vlmhrl/model/ops/activation.h"

#include <cmath>
#include <type_traits>

#include "map_parallel.h"
#include "vlmhrl/model/ops/transcendental.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

namespace {

constexpr float kSqrt2OverPi = 0.7978845608028654f;
constexpr float kGeluC = 0.044715f;
constexpr float kInvSqrt2 = 0.7071067811865476f;
constexpr float kInvSqrt2Pi = 0.3989422804014327f;

void check_unary(const char* op, TensorView a, const char* an, TensorView b, const char* bn) {
  check_present(op, an, a);
  check_numel(op, bn, b, a.numel());
}

// The term under the GELU's 0.5 (1 + .): tanh(k (x + c x^3)) or erf(x / sqrt 2), by the
// vectorizable functions (libm's calls were most of a forward's GELU time).
inline float gelu_term(float v, GeluKind kind) {
  return kind == GeluKind::kTanh ? fastmath::tanh(kSqrt2OverPi * (v + kGeluC * v * v * v))
                                 : fastmath::erf(v * kInvSqrt2);
}

}  // namespace

void gelu_forward(TensorView out, TensorView inp, GeluKind kind, TensorView t) {
  check_unary("gelu_forward", inp, "inp", out, "out");
  if (!t.empty()) check_numel("gelu_forward", "t", t, inp.numel());
  const float* x = inp.data;
  float* y = out.data;
  float* tt = t.data;
  // The kind and whether t is kept are compile-time, so each loop is branch-free and vectorizes.
  auto run = [&](auto k, auto keep_t) {
    detail::map_parallel(inp.numel(), 4096, [&](int64_t i) {
      const float v = x[i];
      const float e = gelu_term(v, decltype(k)::value);
      if constexpr (decltype(keep_t)::value) tt[i] = e;
      y[i] = 0.5f * v * (1.0f + e);
    });
  };
  using Tanh = std::integral_constant<GeluKind, GeluKind::kTanh>;
  using Erf = std::integral_constant<GeluKind, GeluKind::kErf>;
  if (kind == GeluKind::kTanh) {
    tt ? run(Tanh{}, std::true_type{}) : run(Tanh{}, std::false_type{});
  } else {
    tt ? run(Erf{}, std::true_type{}) : run(Erf{}, std::false_type{});
  }
}

// tanh form: y' = 0.5 (1 + t) + 0.5 x (1 - t^2) k (1 + 3 c x^2), t = tanh(k (x + c x^3)).
// erf form:  y' = Phi(x) + x phi(x) = 0.5 (1 + erf(x / sqrt 2)) + x exp(-x^2 / 2) / sqrt(2 pi).
// kSet: dx = dy y' (dx may alias dy); otherwise dx += dy y'.
template <bool kSet>
void gelu_backward_impl(const char* op, TensorView dinp, TensorView dout, TensorView inp,
                        GeluKind kind, TensorView t) {
  if (dinp.empty()) return;
  check_unary(op, inp, "inp", dout, "dout");
  check_numel(op, "dinp", dinp, inp.numel());
  if (!t.empty()) check_numel(op, "t", t, inp.numel());
  const float* x = inp.data;
  const float* g = dout.data;
  const float* tt = t.data;
  float* dx = dinp.data;
  auto put = [&](int64_t i, float d) {
    if constexpr (kSet) {
      dx[i] = g[i] * d;
    } else {
      dx[i] += g[i] * d;
    }
  };
  // The stored term when t is given, else recomputed; compile-time, so each loop vectorizes.
  auto term = [&](auto has_t, int64_t i, auto k) {
    if constexpr (decltype(has_t)::value) {
      return tt[i];
    } else {
      return gelu_term(x[i], decltype(k)::value);
    }
  };
  using Tanh = std::integral_constant<GeluKind, GeluKind::kTanh>;
  using Erf = std::integral_constant<GeluKind, GeluKind::kErf>;
  auto run = [&](auto has_t) {
    if (kind == GeluKind::kTanh) {
      detail::map_parallel(inp.numel(), 4096, [&](int64_t i) {
        const float v = x[i], e = term(has_t, i, Tanh{});
        put(i, 0.5f * (1.0f + e) +
                   0.5f * v * (1.0f - e * e) * kSqrt2OverPi * (1.0f + 3.0f * kGeluC * v * v));
      });
    } else {
      detail::map_parallel(inp.numel(), 4096, [&](int64_t i) {
        const float v = x[i], e = term(has_t, i, Erf{});
        put(i, 0.5f * (1.0f + e) + v * kInvSqrt2Pi * fastmath::exp(-0.5f * v * v));
      });
    }
  };
  tt ? run(std::true_type{}) : run(std::false_type{});
}

void gelu_backward(TensorView dinp, TensorView dout, TensorView inp, GeluKind kind, TensorView t) {
  gelu_backward_impl<false>("gelu_backward", dinp, dout, inp, kind, t);
}

void gelu_backward_set(TensorView dinp, TensorView dout, TensorView inp, GeluKind kind,
                       TensorView t) {
  gelu_backward_impl<true>("gelu_backward_set", dinp, dout, inp, kind, t);
}

void relu_forward(TensorView out, TensorView inp) {
  check_unary("relu_forward", inp, "inp", out, "out");
  float* y = out.data;
  const float* x = inp.data;
  detail::map_parallel(inp.numel(), 4096, [=](int64_t i) {
    const float v = x[i];
    y[i] = v > 0.0f ? v : 0.0f;
  });
}

// dx = dy [y > 0] (y > 0 exactly where x > 0).
void relu_backward(TensorView dinp, TensorView dout, TensorView out) {
  if (dinp.empty()) return;
  check_unary("relu_backward", out, "out", dout, "dout");
  check_numel("relu_backward", "dinp", dinp, out.numel());
  float* dx = dinp.data;
  const float *dy = dout.data, *y = out.data;
  detail::map_parallel(out.numel(), 4096, [=](int64_t i) {
    const float g = dy[i];  // loaded unconditionally, so the select vectorizes
    dx[i] += y[i] > 0.0f ? g : 0.0f;
  });
}

void relu_backward_set(TensorView dinp, TensorView dout, TensorView out) {
  check_unary("relu_backward_set", out, "out", dout, "dout");
  check_numel("relu_backward_set", "dinp", dinp, out.numel());
  float* dx = dinp.data;
  const float *dy = dout.data, *y = out.data;
  detail::map_parallel(out.numel(), 4096, [=](int64_t i) {
    const float g = dy[i];
    dx[i] = y[i] > 0.0f ? g : 0.0f;
  });
}

void tanh_forward(TensorView out, TensorView inp) {
  check_unary("tanh_forward", inp, "inp", out, "out");
  detail::map_parallel(inp.numel(), 4096, [&](int64_t i) { out.data[i] = std::tanh(inp.data[i]); });
}

// dx = dy (1 - y^2).
void tanh_backward(TensorView dinp, TensorView dout, TensorView out) {
  if (dinp.empty()) return;
  check_unary("tanh_backward", out, "out", dout, "dout");
  check_numel("tanh_backward", "dinp", dinp, out.numel());
  detail::map_parallel(out.numel(), 4096, [&](int64_t i) {
    const float y = out.data[i];
    dinp.data[i] += dout.data[i] * (1.0f - y * y);
  });
}

}  // namespace vlmhrl::model
