// Softmax and log-softmax over the last dimension (docs/design/backward.md §5.4, §5.16). The row
// max is subtracted first. See ops.h for the conventions.
#pragma once

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

void softmax_forward(TensorView out, TensorView inp);
// dinp += out * (dout - rowsum(dout * out)).
void softmax_backward(TensorView dinp, TensorView dout, TensorView out);
void log_softmax_forward(TensorView out, TensorView inp);
// dinp += dout - exp(out) * rowsum(dout).
void log_softmax_backward(TensorView dinp, TensorView dout, TensorView out);

}  // namespace vlmhrl::model
