// Conv2d 3x3, stride 1, padding 1, channel-last, by Winograd's F(m x m, 3x3), m = 2 or 4.
//
// Each m x m block of outputs is computed from the n x n block of inputs around it (n = m + 2)
// with n^2 products per (input, output) channel pair: the input block and the kernel are
// carried into an n x n transform space, where the convolution is an elementwise product, i.e.
// n^2 independent [blocks, C] x [C, O] matrix products over the whole batch, then carried back.
//   U = G g G^T (per kernel g, once per weight change), V = B^T d B (per input block),
//   Y = A^T (U . V) A (per output block).
// F(2x2, 3x3): G = [[1,0,0],[1/2,1/2,1/2],[1/2,-1/2,1/2],[0,0,1]], B^T = [[1,0,-1,0],
//   [0,1,1,0],[0,-1,1,0],[0,1,0,-1]], A^T = [[1,1,1,0],[0,1,-1,-1]].
// F(4x4, 3x3): the points 0, 1, -1, 2, -2 and infinity (the matrices are in winograd.cc).
// On a 7x7 map the blocks cover 8x8 outputs (the last row and column are dropped): F(2x2)
// spends 16 x 16 = 256 products per channel pair, F(4x4) 4 x 36 = 144, against im2col's
// 49 x 9 = 441. They compute the same function as conv2d_3x3_forward, rounded differently
// (F(2x2) within a few ulp of the outputs' scale, F(4x4) within a few tens;
// tests/model/winograd_test.cc). The input gradient is the same kind of convolution
// (winograd_3x3_weight_input_grad), and the weight gradient goes through the same transforms
// (winograd_3x3_weight_grad). The tile of a transformed weight is its number of points.
#pragma once

#include "vlmhrl/model/ops/conv.h"
#include "vlmhrl/model/tensor.h"

namespace vlmhrl::model {

enum class WinogradTile { kF2x2 = 0, kF4x4 = 1 };
// The transform points of a tile: 16 or 36 (the first dimension of its u).
constexpr int64_t winograd_points(WinogradTile t) {
  return t == WinogradTile::kF2x2 ? 16 : 36;
}
// The tile both networks' convolutions use (skills/, the Flamingo vision trunk) on a batch of
// `images` 7x7 maps of `channels` channels: F(4x4) has 1.78x fewer products, but
// - a single map (a robot's step, a new image of a served proposal) is bound by reading the
//   transformed weight, which F(4x4) makes 2.25x larger (36 points against 16): there F(2x2)
//   is faster (55 against 59 us for a 128x128 kernel set on one Zen 5 core; from 2 maps on
//   F(4x4) is, 68 against 112);
// - its transform is 4x the weight (F(2x2)'s 1.8x): past 256 channels (the 768 of the
//   distilgpt2 preset's trunk: 85 MB a layer) F(2x2) keeps the memory where it was.
inline constexpr int64_t kWinogradF4MaxChannels = 256;
constexpr WinogradTile network_winograd_tile(int64_t images, int64_t channels) {
  return images == 1 || channels > kWinogradF4MaxChannels ? WinogradTile::kF2x2
                                                          : WinogradTile::kF4x4;
}

// u [P, C, O] (P = 16 or 36 points: the tile) = the transform of weight ([O,C,3,3] or [O,3,3,C] as
// `layout` says).
void winograd_3x3_weight(TensorView u, TensorView weight, ConvLayout layout);

// u [P, O, C]: the transform of the weight flipped in space with its channels swapped, so
// that winograd_3x3_forward(dinp, dout, u, {}, true) adds the input gradient of the
// convolution by `weight` (dinp += conv_transpose(dout, weight)).
void winograd_3x3_weight_input_grad(TensorView u, TensorView weight, ConvLayout layout);

// dweight [O,C,3,3] += the weight gradient of out = conv(inp, weight) given dout [N,H,W,O],
// through the transforms of `tile` (G^T (sum over blocks of (B^T d B) . (A g A^T)) G); dbias [O] +=
// the sums of dout. Either may be empty.
void winograd_3x3_weight_grad(TensorView dweight, TensorView dbias, TensorView inp, TensorView dout,
                              WinogradTile tile);

// out [N,H,W,O] = conv(inp [N,H,W,C], the weight u transforms) + bias [O] (may be empty), or
// out += conv(...) when accumulate (no bias then).
void winograd_3x3_forward(TensorView out, TensorView inp, TensorView u, TensorView bias,
                          bool accumulate = false);

}  // namespace vlmhrl::model
