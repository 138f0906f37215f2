// LayerNorm over the last dimension (docs/design/backward.md §5.2). See ops.h for the conventions.
#pragma once

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// out [R.., C] = (inp - mean) * rstd * weight [C] + bias [C], per row; biased variance.
// mean, rstd: caches with one entry per row (any shape with rows() elements).
void layernorm_forward(TensorView out, TensorView mean, TensorView rstd, TensorView inp,
                       TensorView weight, TensorView bias, float eps = 1e-5f);
// With g = weight * dout and xhat = (inp - mean) * rstd:
// dinp += rstd * (g - mean(g) - xhat * mean(g * xhat)); dweight += sum(dout * xhat);
// dbias += sum(dout).
void layernorm_backward(TensorView dinp, TensorView dweight, TensorView dbias, TensorView dout,
                        TensorView inp, TensorView weight, TensorView mean, TensorView rstd);

}  // namespace vlmhrl::model
