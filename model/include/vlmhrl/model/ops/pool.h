// Global spatial max-pool (BabyAI's MaxPool2d(7, stride 2) on 7x7 maps, docs/design/backward.md
// §5.14). See ops.h for the conventions.
#pragma once

#include <cstdint>
#include <span>

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// out [N,C] = max over the S positions of channel-last inp [N,S,C] (or [N,H,W,C]); argmax
// [N*C] (cache) holds the winning position, the first one on ties.
void maxpool_global_forward(TensorView out, std::span<int32_t> argmax, TensorView inp);
// dinp[n,argmax,c] += dout[n,c].
void maxpool_global_backward(TensorView dinp, TensorView dout, std::span<const int32_t> argmax);

}  // namespace vlmhrl::model
