// Global max-pool over the positions of a channel-last image, with PyTorch's first-index
// tie-break (docs/design/backward.md §5.14).
#include "vlmhrl/model/ops/pool.h"

#include <string>

namespace vlmhrl::model {

namespace {
struct PoolDims {
  int64_t N, S, C;
};
PoolDims check_pool(const char* op, TensorView img, TensorView y, size_t argmax_size) {
  check_present(op, "inp/dinp", img);
  if (!(img.ndim >= 3)) fail_arg(op, "inp must be [N,S,C] or [N,H,W,C], got " + img.str());
  const int64_t N = img.shape[0], C = img.shape[img.ndim - 1];
  check_shape(op, "out/dout", y, {N, C});
  if (!(static_cast<int64_t>(argmax_size) == N * C))
    fail_arg(op, "argmax must hold N*C = " + std::to_string(N * C) + " entries");
  return {N, img.numel() / (N * C), C};
}
}  // namespace

void maxpool_global_forward(TensorView out, std::span<int32_t> argmax, TensorView inp) {
  const auto d = check_pool("maxpool_global_forward", inp, out, argmax.size());
  for (int64_t n = 0; n < d.N; ++n) {
    const float* x = inp.data + n * d.S * d.C;
    for (int64_t c = 0; c < d.C; ++c) {
      int64_t best = 0;
      float m = x[c];
      for (int64_t s = 1; s < d.S; ++s) {
        const float v = x[s * d.C + c];
        if (v > m) m = v, best = s;
      }
      out.data[n * d.C + c] = m;
      argmax[static_cast<size_t>(n * d.C + c)] = static_cast<int32_t>(best);
    }
  }
}

void maxpool_global_backward(TensorView dinp, TensorView dout, std::span<const int32_t> argmax) {
  if (dinp.empty()) return;
  const auto d = check_pool("maxpool_global_backward", dinp, dout, argmax.size());
  for (int64_t n = 0; n < d.N; ++n) {
    for (int64_t c = 0; c < d.C; ++c) {
      const int32_t a = argmax[static_cast<size_t>(n * d.C + c)];
      if (!(a >= 0 && a < d.S))
        fail_arg("maxpool_global_backward", "argmax entry " + std::to_string(a) + " out of range");
      dinp.data[(n * d.S + a) * d.C + c] += dout.data[n * d.C + c];
    }
  }
}

}  // namespace vlmhrl::model
