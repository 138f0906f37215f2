// Global max-pool over H*W with PyTorch's first-index tie-break (docs/design/backward.md §5.14).
#include "vlmhrl/model/ops/pool.h"

#include <string>

namespace vlmhrl::model {

void maxpool_global_forward(TensorView out, std::span<int32_t> argmax, TensorView inp) {
  const char* op = "maxpool_global_forward";
  check_shape(op, "inp", inp, {-1, -1, -1, -1});
  const int64_t NC = inp.shape[0] * inp.shape[1], S = inp.shape[2] * inp.shape[3];
  check_shape(op, "out", out, {inp.shape[0], inp.shape[1]});
  if (!(static_cast<int64_t>(argmax.size()) == NC && S > 0))
    fail_arg(op, "argmax must hold N*C = " + std::to_string(NC) + " entries");
  for (int64_t i = 0; i < NC; ++i) {
    const float* x = inp.data + i * S;
    int64_t best = 0;
    for (int64_t s = 1; s < S; ++s) {
      if (x[s] > x[best]) best = s;
    }
    out.data[i] = x[best];
    argmax[static_cast<size_t>(i)] = static_cast<int32_t>(best);
  }
}

void maxpool_global_backward(TensorView dinp, TensorView dout, std::span<const int32_t> argmax) {
  if (dinp.empty()) return;
  const char* op = "maxpool_global_backward";
  check_shape(op, "dinp", dinp, {-1, -1, -1, -1});
  const int64_t NC = dinp.shape[0] * dinp.shape[1], S = dinp.shape[2] * dinp.shape[3];
  check_shape(op, "dout", dout, {dinp.shape[0], dinp.shape[1]});
  if (!(static_cast<int64_t>(argmax.size()) == NC))
    fail_arg(op, "argmax must hold N*C = " + std::to_string(NC) + " entries");
  for (int64_t i = 0; i < NC; ++i) {
    const int32_t a = argmax[static_cast<size_t>(i)];
    if (!(a >= 0 && a < S)) fail_arg(op, "argmax entry " + std::to_string(a) + " out of range");
    dinp.data[i * S + a] += dout.data[i];
  }
}

}  // namespace vlmhrl::model
