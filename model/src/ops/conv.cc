// Conv2d 3x3, stride 1, padding 1, as im2col + one GEMM over the whole batch
// (docs/design/backward.md §5.12).
//   cols [N*H*W, C*9];  Y_nhwc [N*H*W, O] = cols W^T (+ b);  out = Y_nhwc transposed to NCHW.
//   Backward: dY_nhwc = dout transposed; dW += dY^T cols; dcols = dY W; dinp += col2im(dcols).
#include "vlmhrl/model/ops/conv.h"

#include <cstring>

#include "../scratch.h"
#include "vlmhrl/model/gemm.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

namespace {

struct ConvDims {
  int64_t N, C, H, W, O;
};

ConvDims check_conv(const char* op, TensorView inp_like, TensorView y, TensorView cols,
                    TensorView weight, TensorView bias, bool inp_is_cols) {
  check_shape(op, "weight", weight, {-1, -1, 3, 3});
  const int64_t O = weight.shape[0], C = weight.shape[1];
  check_shape(op, "out/dout", y, {-1, O, -1, -1});
  const int64_t N = y.shape[0], H = y.shape[2], W = y.shape[3];
  if (!inp_is_cols) check_shape(op, "inp", inp_like, {N, C, H, W});
  check_shape(op, "cols", cols, {N * H * W, C * 9});
  if (!bias.empty()) check_numel(op, "bias", bias, O);
  return {N, C, H, W, O};
}

}  // namespace

void im2col_3x3(TensorView cols, TensorView inp) {
  check_shape("im2col_3x3", "inp", inp, {-1, -1, -1, -1});
  const int64_t N = inp.shape[0], C = inp.shape[1], H = inp.shape[2], W = inp.shape[3];
  check_shape("im2col_3x3", "cols", cols, {N * H * W, C * 9});
  parallel_for(N * H, 8, [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      const int64_t n = r / H, i = r % H;
      for (int64_t j = 0; j < W; ++j) {
        float* row = cols.data + ((n * H + i) * W + j) * C * 9;
        for (int64_t c = 0; c < C; ++c) {
          const float* img = inp.data + (n * C + c) * H * W;
          for (int64_t u = 0; u < 3; ++u) {
            const int64_t ii = i + u - 1;
            for (int64_t v = 0; v < 3; ++v) {
              const int64_t jj = j + v - 1;
              row[c * 9 + u * 3 + v] =
                  (ii >= 0 && ii < H && jj >= 0 && jj < W) ? img[ii * W + jj] : 0.0f;
            }
          }
        }
      }
    }
  });
}

void conv2d_3x3_forward(TensorView out, TensorView cols, TensorView inp, TensorView weight,
                        TensorView bias) {
  const auto d = check_conv("conv2d_3x3_forward", inp, out, cols, weight, bias, false);
  const int64_t HW = d.H * d.W, K = d.C * 9;
  im2col_3x3(cols, inp);
  float* y = detail::scratch_floats(0, static_cast<size_t>(d.N * HW * d.O));  // [N*HW, O]
  gemm(false, true, d.N * HW, d.O, K, 1.0f, cols.data, K, weight.data, K, 0.0f, y, d.O);
  parallel_for(d.N * d.O, 16, [&](int64_t a, int64_t b) {
    for (int64_t no = a; no < b; ++no) {
      const int64_t n = no / d.O, o = no % d.O;
      const float bo = bias.empty() ? 0.0f : bias.data[o];
      float* dst = out.data + no * HW;
      const float* src = y + n * HW * d.O + o;
      for (int64_t s = 0; s < HW; ++s) dst[s] = src[s * d.O] + bo;
    }
  });
}

void conv2d_3x3_backward(TensorView dinp, TensorView dweight, TensorView dbias, TensorView dout,
                         TensorView cols, TensorView weight) {
  const auto d = check_conv("conv2d_3x3_backward", TensorView(), dout, cols, weight, dbias, true);
  if (!dinp.empty()) check_shape("conv2d_3x3_backward", "dinp", dinp, {d.N, d.C, d.H, d.W});
  if (!dweight.empty()) {
    check_same_shape("conv2d_3x3_backward", "dweight", dweight, "weight", weight);
  }
  const int64_t HW = d.H * d.W, K = d.C * 9;
  if (!dbias.empty()) {
    parallel_for(d.O, 16, [&](int64_t o0, int64_t o1) {
      for (int64_t o = o0; o < o1; ++o) {
        float s = 0.0f;
        for (int64_t n = 0; n < d.N; ++n) {
          const float* g = dout.data + (n * d.O + o) * HW;
          for (int64_t k = 0; k < HW; ++k) s += g[k];
        }
        dbias.data[o] += s;
      }
    });
  }
  if (dweight.empty() && dinp.empty()) return;
  float* dy = detail::scratch_floats(0, static_cast<size_t>(d.N * HW * d.O));  // [N*HW, O]
  parallel_for(d.N * HW, 16, [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      const int64_t n = r / HW, s = r % HW;
      for (int64_t o = 0; o < d.O; ++o) dy[r * d.O + o] = dout.data[(n * d.O + o) * HW + s];
    }
  });
  if (!dweight.empty()) {  // [O, K] += dY^T [O, N*HW] cols [N*HW, K]
    gemm(true, false, d.O, K, d.N * HW, 1.0f, dy, d.O, cols.data, K, 1.0f, dweight.data, K);
  }
  if (dinp.empty()) return;
  float* dcols = detail::scratch_floats(1, static_cast<size_t>(d.N * HW * K));
  gemm(false, false, d.N * HW, K, d.O, 1.0f, dy, d.O, weight.data, K, 0.0f, dcols, K);
  // col2im: each image's input pixels gather from the (up to 9) output positions that read
  // them; images are independent, so the batch splits across threads without races.
  parallel_for(d.N, 1, [&](int64_t n0, int64_t n1) {
    for (int64_t n = n0; n < n1; ++n) {
      for (int64_t i = 0; i < d.H; ++i) {
        for (int64_t j = 0; j < d.W; ++j) {
          const float* row = dcols + ((n * d.H + i) * d.W + j) * K;
          for (int64_t c = 0; c < d.C; ++c) {
            float* img = dinp.data + (n * d.C + c) * HW;
            for (int64_t u = 0; u < 3; ++u) {
              const int64_t ii = i + u - 1;
              if (ii < 0 || ii >= d.H) continue;
              for (int64_t v = 0; v < 3; ++v) {
                const int64_t jj = j + v - 1;
                if (jj >= 0 && jj < d.W) img[ii * d.W + jj] += row[c * 9 + u * 3 + v];
              }
            }
          }
        }
      }
    }
  });
}

}  // namespace vlmhrl::model
