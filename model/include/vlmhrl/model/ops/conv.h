// Conv2d 3x3, stride 1, padding 1, with bias, on channel-last images, as im2col + GEMM
// (docs/design/backward.md §5.12). See ops.h for the conventions.
//
// Images are [N,H,W,C] (cell-major, channels last): the output rows are then already the
// tokens the Flamingo resampler reads, and no transposes are needed. The weight, seen as the
// [O, 9C] matrix the product reads, comes in one of two layouts, which fix the column order of
// im2col:
//   kOIHW  PyTorch's [O,C,3,3]: column c*9 + u*3 + v (a strided gather per cell);
//   kOHWI  [O,3,3,C]: column (u*3+v)*C + c (one contiguous copy per neighbour), for an owner
//          that keeps a repacked copy of a PyTorch-layout weight (conv3x3_repack_ohwi).
#pragma once

#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

enum class ConvLayout { kOIHW, kOHWI };

// cols [N*H*W, 9C] = im2col of inp [N,H,W,C]: row (n,i,j) holds inp[n, i+u-1, j+v-1, c] (0
// outside the image) at the layout's column for (c, u, v).
void im2col_3x3(TensorView cols, TensorView inp, ConvLayout layout);
// out [N,H,W,O] = conv(inp [N,H,W,C], weight) + bias [O] (bias may be empty).
// cols [N*H*W, 9C] is written (the im2col cache for backward).
void conv2d_3x3_forward(TensorView out, TensorView cols, TensorView inp, TensorView weight,
                        TensorView bias, ConvLayout layout = ConvLayout::kOIHW);
// cols: as written by the forward (or recomputed with im2col_3x3).
// dinp += col2im(dout W); dweight (the weight's layout) += dout^T cols; dbias += sums of dout
// per channel.
void conv2d_3x3_backward(TensorView dinp, TensorView dweight, TensorView dbias, TensorView dout,
                         TensorView cols, TensorView weight, ConvLayout layout = ConvLayout::kOIHW);

// ohwi [O,3,3,C] = weight [O,C,3,3] reordered; the gradient's way back:
// dweight [O,C,3,3] += dohwi [O,3,3,C] reordered.
void conv3x3_repack_ohwi(TensorView ohwi, TensorView weight);
void conv3x3_add_ohwi_grad(TensorView dweight, TensorView dohwi);

}  // namespace vlmhrl::model
