// Inverted dropout with a counter-based mask: element i is kept iff hash(seed, i) >= p.
#include "vlmhrl/model/ops/dropout.h"

#include "vlmhrl/model/rng.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

void dropout_forward(TensorView out, TensorView mask, TensorView inp, float p, uint64_t seed) {
  const char* op = "dropout_forward";
  check_present(op, "inp", inp);
  check_numel(op, "out", out, inp.numel());
  check_numel(op, "mask", mask, inp.numel());
  if (!(p >= 0.0f && p < 1.0f)) fail_arg(op, "p must lie in [0, 1), got " + std::to_string(p));
  const float keep = 1.0f / (1.0f - p);
  // Compare 24-bit uniforms with p quantised the same way.
  const auto threshold = static_cast<uint64_t>(static_cast<double>(p) * 16777216.0);
  parallel_for(inp.numel(), 4096, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      uint64_t st = seed ^ (static_cast<uint64_t>(i) * 0xd1342543de82ef95ULL);
      const uint64_t u = splitmix64(st) >> 40;
      const float m = u < threshold ? 0.0f : keep;
      mask.data[i] = m;
      out.data[i] = inp.data[i] * m;
    }
  });
}

void dropout_backward(TensorView dinp, TensorView dout, TensorView mask) {
  if (dinp.empty()) return;
  check_present("dropout_backward", "dout", dout);
  check_numel("dropout_backward", "mask", mask, dout.numel());
  check_numel("dropout_backward", "dinp", dinp, dout.numel());
  parallel_for(dout.numel(), 8192, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) dinp.data[i] += dout.data[i] * mask.data[i];
  });
}

}  // namespace vlmhrl::model
