// Conv2d 3x3, stride 1, padding 1, channel-last, as im2col + one GEMM over the whole batch
// (docs/design/backward.md §5.12).
//   cols [N*H*W, 9C];  out [N*H*W, O] = cols W^T + b   (W the weight as an [O, 9C] matrix).
//   Backward: dW += dout^T cols; dcols = dout W; dinp += col2im(dcols).
#include "vlmhrl/model/ops/conv.h"

#include <cstring>

#include "../scratch.h"
#include "vlmhrl/model/ops/linear.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

namespace {

struct ConvDims {
  int64_t N, H, W, C, O;
  int64_t rows() const { return N * H * W; }
  int64_t k() const { return 9 * C; }
};

// The weight's shape for the layout: [O,C,3,3] or [O,3,3,C].
ConvDims check_conv(const char* op, TensorView y, TensorView cols, TensorView weight,
                    TensorView bias, ConvLayout layout) {
  int64_t O = 0, C = 0;
  if (layout == ConvLayout::kOIHW) {
    check_shape(op, "weight", weight, {-1, -1, 3, 3});
    O = weight.shape[0], C = weight.shape[1];
  } else {
    check_shape(op, "weight", weight, {-1, 3, 3, -1});
    O = weight.shape[0], C = weight.shape[3];
  }
  check_shape(op, "out/dout", y, {-1, -1, -1, O});
  const ConvDims d{y.shape[0], y.shape[1], y.shape[2], C, O};
  check_shape(op, "cols", cols, {d.rows(), 9 * C});
  if (!bias.empty()) check_numel(op, "bias", bias, O);
  return d;
}

TensorView as_matrix(TensorView weight, const ConvDims& d) {
  return TensorView(weight.data, {d.O, d.k()});
}

// Calls move(uv, cell) for the 9 neighbours uv = u*3+v of output row r; cell is the input
// cell's row in [N*H*W, C], or -1 outside the image (the zero padding).
template <class Move>
void for_each_neighbour(const ConvDims& d, int64_t r, Move move) {
  const int64_t p = r % (d.H * d.W), n = r / (d.H * d.W), i = p / d.W, j = p % d.W;
  for (int64_t u = 0; u < 3; ++u) {
    for (int64_t v = 0; v < 3; ++v) {
      const int64_t ii = i + u - 1, jj = j + v - 1;
      const bool inside = ii >= 0 && ii < d.H && jj >= 0 && jj < d.W;
      move(u * 3 + v, inside ? (n * d.H + ii) * d.W + jj : -1);
    }
  }
}

// One cell's C channels into a cols row (zeros for padding). The models' widths are
// compile-time sizes here, so the copy is a few inlined vector moves instead of a library call
// per neighbour (9 per output cell).
template <int64_t Width>
inline void copy_cell_fixed(float* dst, const float* src) {
  if (src) {
    std::memcpy(dst, src, Width * sizeof(float));
  } else {
    std::memset(dst, 0, Width * sizeof(float));
  }
}
inline void copy_cell(float* dst, const float* src, int64_t C) {
  switch (C) {
    case 64:
      return copy_cell_fixed<64>(dst, src);
    case 128:
      return copy_cell_fixed<128>(dst, src);
    case 256:
      return copy_cell_fixed<256>(dst, src);
    default:
      if (src) {
        std::memcpy(dst, src, static_cast<size_t>(C) * sizeof(float));
      } else {
        std::memset(dst, 0, static_cast<size_t>(C) * sizeof(float));
      }
  }
}

}  // namespace

void im2col_3x3(TensorView cols, TensorView inp, ConvLayout layout) {
  check_shape("im2col_3x3", "inp", inp, {-1, -1, -1, -1});
  const ConvDims d{inp.shape[0], inp.shape[1], inp.shape[2], inp.shape[3], 0};
  check_shape("im2col_3x3", "cols", cols, {d.rows(), d.k()});
  const int64_t C = d.C;
  parallel_for(d.rows(), 64, [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      float* row = cols.data + r * d.k();
      for_each_neighbour(d, r, [&](int64_t uv, int64_t cell) {
        const float* src = cell < 0 ? nullptr : inp.data + cell * C;
        if (layout == ConvLayout::kOHWI) {
          copy_cell(row + uv * C, src, C);
        } else {
          for (int64_t c = 0; c < C; ++c) row[c * 9 + uv] = src ? src[c] : 0.0f;
        }
      });
    }
  });
}

void conv2d_3x3_forward(TensorView out, TensorView cols, TensorView inp, TensorView weight,
                        TensorView bias, ConvLayout layout) {
  const auto d = check_conv("conv2d_3x3_forward", out, cols, weight, bias, layout);
  check_shape("conv2d_3x3_forward", "inp", inp, {d.N, d.H, d.W, d.C});
  im2col_3x3(cols, inp, layout);
  linear_forward(TensorView(out.data, {d.rows(), d.O}), cols, as_matrix(weight, d), bias);
}

void conv2d_3x3_backward(TensorView dinp, TensorView dweight, TensorView dbias, TensorView dout,
                         TensorView cols, TensorView weight, ConvLayout layout) {
  const char* op = "conv2d_3x3_backward";
  const auto d = check_conv(op, dout, cols, weight, dbias, layout);
  if (!dinp.empty()) check_shape(op, "dinp", dinp, {d.N, d.H, d.W, d.C});
  if (!dweight.empty()) check_same_shape(op, "dweight", dweight, "weight", weight);
  const int64_t M = d.rows(), K = d.k(), C = d.C;
  const TensorView dy(dout.data, {M, d.O});
  const TensorView W = as_matrix(weight, d);
  linear_backward({}, dweight.empty() ? TensorView() : as_matrix(dweight, d), dbias, dy, cols, W);
  if (dinp.empty()) return;
  float* dcols = detail::scratch_floats(0, static_cast<size_t>(M * K));
  linear_backward_input_set(TensorView(dcols, {M, K}), dy, W);
  // col2im: each image's cells gather from the (up to 9) output cells that read them; images
  // are independent, so the batch splits across threads without races.
  const int64_t HW = d.H * d.W;
  parallel_for(d.N, 1, [&](int64_t n0, int64_t n1) {
    for (int64_t r = n0 * HW; r < n1 * HW; ++r) {
      const float* row = dcols + r * K;
      for_each_neighbour(d, r, [&](int64_t uv, int64_t cell) {
        if (cell < 0) return;
        float* dst = dinp.data + cell * C;
        if (layout == ConvLayout::kOHWI) {
          const float* src = row + uv * C;
          for (int64_t c = 0; c < C; ++c) dst[c] += src[c];
        } else {
          for (int64_t c = 0; c < C; ++c) dst[c] += row[c * 9 + uv];
        }
      });
    }
  });
}

namespace {
// Calls f(i, j) for every weight element: i its index in [O,C,3,3], j in [O,3,3,C]. Checks
// both shapes against the PyTorch-layout one.
template <class F>
void for_each_oihw_ohwi(const char* op, TensorView oihw, TensorView ohwi, F f) {
  check_shape(op, "weight/dweight", oihw, {-1, -1, 3, 3});
  const int64_t O = oihw.shape[0], C = oihw.shape[1];
  check_shape(op, "ohwi", ohwi, {O, 3, 3, C});
  for (int64_t o = 0; o < O; ++o)
    for (int64_t c = 0; c < C; ++c)
      for (int64_t uv = 0; uv < 9; ++uv) f((o * C + c) * 9 + uv, (o * 9 + uv) * C + c);
}
}  // namespace

void conv3x3_repack_ohwi(TensorView ohwi, TensorView weight) {
  for_each_oihw_ohwi("conv3x3_repack_ohwi", weight, ohwi,
                     [&](int64_t i, int64_t j) { ohwi.data[j] = weight.data[i]; });
}

void conv3x3_add_ohwi_grad(TensorView dweight, TensorView dohwi) {
  if (dweight.empty()) return;
  for_each_oihw_ohwi("conv3x3_add_ohwi_grad", dweight, dohwi,
                     [&](int64_t i, int64_t j) { dweight.data[i] += dohwi.data[j]; });
}

}  // namespace vlmhrl::model
