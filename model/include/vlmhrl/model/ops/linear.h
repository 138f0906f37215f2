// Linear layers (docs/design/backward.md §5.1). See ops.h for the conventions.
#pragma once

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// kOutIn: PyTorch nn.Linear, weight [OC, IC], y = x W^T + b.
// kInOut: Hugging Face Conv1D (GPT-2 checkpoints), weight [IC, OC], y = x W + b.
enum class WeightLayout { kOutIn, kInOut };

// out [..., OC] = inp [..., IC] * W (+ bias [OC]; an empty bias means none).
void linear_forward(TensorView out, TensorView inp, TensorView weight, TensorView bias,
                    WeightLayout layout = WeightLayout::kOutIn);
// dinp += dout W^(T);  dweight += dout^T inp (kOutIn) or inp^T dout (kInOut);
// dbias += column sums of dout. Any gradient may be empty (skipped).
void linear_backward(TensorView dinp, TensorView dweight, TensorView dbias, TensorView dout,
                     TensorView inp, TensorView weight, WeightLayout layout = WeightLayout::kOutIn);
// dinp = dout W^(T), overwriting dinp (an exception to the += convention, for a fresh buffer
// that would otherwise be zeroed first: it saves the memset and a read of the zeros). The
// values are those of linear_backward into a zeroed dinp.
void linear_backward_input_set(TensorView dinp, TensorView dout, TensorView weight,
                               WeightLayout layout = WeightLayout::kOutIn);

}  // namespace vlmhrl::model
