// Conv2d 3x3, stride 1, padding 1, with bias, as im2col + GEMM (docs/design/backward.md §5.12).
// See ops.h for the conventions.
#pragma once

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// cols [N*H*W, C*9] = im2col of inp [N,C,H,W]: row (n,i,j), column (c,u,v) holds
// inp[n, c, i+u-1, j+v-1] (0 outside the image).
void im2col_3x3(TensorView cols, TensorView inp);
// out [N,O,H,W] = conv(inp, weight [O,C,3,3]) + bias [O] (bias may be empty).
// cols [N*H*W, C*9] is written (the im2col cache for backward).
void conv2d_3x3_forward(TensorView out, TensorView cols, TensorView inp, TensorView weight,
                        TensorView bias);
// cols: as written by the forward (or recomputed with im2col_3x3).
// dinp += col2im(dout W); dweight += dout^T cols; dbias += sums of dout per channel.
void conv2d_3x3_backward(TensorView dinp, TensorView dweight, TensorView dbias, TensorView dout,
                         TensorView cols, TensorView weight);

}  // namespace vlmhrl::model
