// Conv2d 3x3, stride 1, padding 1, channel-last, by Winograd's F(2x2, 3x3) (forward only).
//
// Each 2x2 block of outputs is computed from the 4x4 block of inputs around it with 16
// products per (input, output) channel pair instead of 36: the input block and the kernel are
// carried into a 4x4 transform space, where the convolution is an elementwise product, i.e. 16
// independent [tiles, C] x [C, O] matrix products over the whole batch, then carried back.
//   U = G g G^T (per kernel g, once per weight change), V = B^T d B (per input block),
//   Y = A^T (U . V) A (per output block), with
//   G = [[1,0,0],[1/2,1/2,1/2],[1/2,-1/2,1/2],[0,0,1]], B^T = [[1,0,-1,0],[0,1,1,0],
//   [0,-1,1,0],[0,1,0,-1]], A^T = [[1,1,1,0],[0,1,-1,-1]].
// On a 7x7 map the 4x4 blocks of outputs cover 8x8 (the last row and column are dropped):
// 16 x 16 = 256 products per channel pair against im2col's 49 x 9 = 441 (1.72x fewer).
// It computes the same function as conv2d_3x3_forward, rounded differently (within a few
// ulp of the outputs' scale; tests/model/winograd_test.cc). The input gradient is the same
// kind of convolution (winograd_3x3_weight_input_grad), and the weight gradient goes through
// the same transforms (winograd_3x3_weight_grad).
#pragma once

#include "vlmhrl/model/ops/conv.h"
#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

// u [16, C, O] = the transform of weight ([O,C,3,3] or [O,3,3,C] as `layout` says).
void winograd_3x3_weight(TensorView u, TensorView weight, ConvLayout layout);

// u [16, O, C]: the transform of the weight flipped in space with its channels swapped, so
// that winograd_3x3_forward(dinp, dout, u, {}, true) adds the input gradient of the
// convolution by `weight` (dinp += conv_transpose(dout, weight)).
void winograd_3x3_weight_input_grad(TensorView u, TensorView weight, ConvLayout layout);

// dweight [O,C,3,3] += the weight gradient of out = conv(inp, weight) given dout [N,H,W,O],
// through the same transforms (G^T (sum over blocks of (B^T d B) . (A g A^T)) G); dbias [O] +=
// the sums of dout. Either may be empty.
void winograd_3x3_weight_grad(TensorView dweight, TensorView dbias, TensorView inp,
                              TensorView dout);

// out [N,H,W,O] = conv(inp [N,H,W,C], the weight u transforms) + bias [O] (may be empty), or
// out += conv(...) when accumulate (no bias then).
void winograd_3x3_forward(TensorView out, TensorView inp, TensorView u, TensorView bias,
                          bool accumulate = false);

}  // namespace vlmhrl::model
