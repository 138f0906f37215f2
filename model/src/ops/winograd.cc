// Winograd F(2x2, 3x3): see ops/winograd.h for the transforms.
//   weight [O,C,3,3] -> u [16, C, O]
//   inp [N,H,W,C] -> v [16, T, C]  (T = N * ceil(H/2) * ceil(W/2) blocks)
//   m[x] [T, O] = v[x] u[x] for the 16 transform points x
//   m -> out [N,H,W,O] (+ bias)
#include "vlmhrl/model/ops/winograd.h"

#include <algorithm>
#include <stdexcept>
#include <string>
#include <utility>

#include "../scratch.h"
#include "vlmhrl/model/gemm.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

namespace {

struct Blocks {
  int64_t N, H, W, C, O, bh, bw;  // bh x bw blocks of 2x2 outputs per image
  int64_t count() const { return N * bh * bw; }
  // The S x S cells of block t whose top-left cell is (2 bi + from, 2 bj + from), in the
  // [N,H,W,width] map at base; a cell outside the map is `outside`.
  template <int S, class F>
  void cells(int64_t t, int from, F* base, int64_t width, F* outside, F* (&cell)[S][S]) const {
    const int64_t n = t / (bh * bw), bi = (t / bw) % bh, bj = t % bw;
    for (int i = 0; i < S; ++i) {
      for (int j = 0; j < S; ++j) {
        const int64_t y = 2 * bi + i + from, x = 2 * bj + j + from;
        const bool inside = y >= 0 && y < H && x >= 0 && x < W;
        cell[i][j] = inside ? base + ((n * H + y) * W + x) * width : outside;
      }
    }
  }
};

// The 3x3 kernel of (o, c) in either layout.
inline float kernel_at(TensorView w, ConvLayout layout, int64_t C, int64_t o, int64_t c, int u,
                       int v) {
  return layout == ConvLayout::kOIHW ? w.data[((o * C + c) * 3 + u) * 3 + v]
                                     : w.data[((o * 3 + u) * 3 + v) * C + c];
}

// o = a - b and o = a + b over n floats: the transforms' rows (vectorised).
inline void sub(float* __restrict o, const float* __restrict a, const float* __restrict b,
                int64_t n) {
  for (int64_t k = 0; k < n; ++k) o[k] = a[k] - b[k];
}
inline void add(float* __restrict o, const float* __restrict a, const float* __restrict b,
                int64_t n) {
  for (int64_t k = 0; k < n; ++k) o[k] = a[k] + b[k];
}

// u[x][i][j] = (G g G^T)[x] with g the kernel of pair (i, j) that kernel(i, j, r, s) reads.
template <class Kernel>
void transform_kernels(float* u, int64_t rows, int64_t cols, Kernel kernel) {
  parallel_for(rows, 8, [&](int64_t i0, int64_t i1) {
    for (int64_t i = i0; i < i1; ++i) {
      for (int64_t j = 0; j < cols; ++j) {
        float t[4][3];
        for (int q = 0; q < 3; ++q) {  // t = G g
          const float g0 = kernel(i, j, 0, q), g1 = kernel(i, j, 1, q), g2 = kernel(i, j, 2, q);
          t[0][q] = g0;
          t[1][q] = 0.5f * (g0 + g1 + g2);
          t[2][q] = 0.5f * (g0 - g1 + g2);
          t[3][q] = g2;
        }
        for (int p = 0; p < 4; ++p) {  // U = t G^T
          const float r[4] = {t[p][0], 0.5f * (t[p][0] + t[p][1] + t[p][2]),
                              0.5f * (t[p][0] - t[p][1] + t[p][2]), t[p][2]};
          for (int q = 0; q < 4; ++q) u[((p * 4 + q) * rows + i) * cols + j] = r[q];
        }
      }
    }
  });
}

// [O, C] of a weight in either layout.
std::pair<int64_t, int64_t> weight_dims(const char* op, TensorView weight, ConvLayout layout) {
  if (layout == ConvLayout::kOIHW) {
    check_shape(op, "weight", weight, {-1, -1, 3, 3});
    return {weight.shape[0], weight.shape[1]};
  }
  check_shape(op, "weight", weight, {-1, 3, 3, -1});
  return {weight.shape[0], weight.shape[3]};
}

// o (+)= a + b + c + d and o (+)= a - b - c + d (d: a bias, or zeros).
template <bool Accumulate>
inline void plus3(float* __restrict o, const float* __restrict a, const float* __restrict b,
                  const float* __restrict c, const float* __restrict d, int64_t n) {
  for (int64_t k = 0; k < n; ++k) {
    const float r = a[k] + b[k] + c[k] + d[k];
    o[k] = Accumulate ? o[k] + r : r;
  }
}
template <bool Accumulate>
inline void minus2(float* __restrict o, const float* __restrict a, const float* __restrict b,
                   const float* __restrict c, const float* __restrict d, int64_t n) {
  for (int64_t k = 0; k < n; ++k) {
    const float r = a[k] - b[k] - c[k] + d[k];
    o[k] = Accumulate ? o[k] + r : r;
  }
}
inline void copy(float* __restrict o, const float* __restrict a, int64_t n) {
  for (int64_t k = 0; k < n; ++k) o[k] = a[k];
}
inline void neg(float* __restrict o, const float* __restrict a, int64_t n) {
  for (int64_t k = 0; k < n; ++k) o[k] = -a[k];
}

}  // namespace

void winograd_3x3_weight(TensorView u, TensorView weight, ConvLayout layout) {
  const auto [O, C] = weight_dims("winograd_3x3_weight", weight, layout);
  check_shape("winograd_3x3_weight", "u", u, {16, C, O});
  transform_kernels(u.data, C, O, [&, C = C](int64_t c, int64_t o, int r, int q) {
    return kernel_at(weight, layout, C, o, c, r, q);
  });
}

void winograd_3x3_weight_input_grad(TensorView u, TensorView weight, ConvLayout layout) {
  const auto [O, C] = weight_dims("winograd_3x3_weight_input_grad", weight, layout);
  check_shape("winograd_3x3_weight_input_grad", "u", u, {16, O, C});
  transform_kernels(u.data, O, C, [&, C = C](int64_t o, int64_t c, int r, int q) {
    return kernel_at(weight, layout, C, o, c, 2 - r, 2 - q);
  });
}

namespace {

// v[x][t][c] = (B^T d B)[x] for block t's 4x4 inputs d of inp [N,H,W,C] (zero outside the
// image, read from pad); v is [16, T, C].
void transform_input(float* v, TensorView inp, const Blocks& b, const float* pad) {
  const int64_t T = b.count(), C = b.C;
  parallel_for(T, 4, [&](int64_t t0, int64_t t1) {
    for (int64_t t = t0; t < t1; ++t) {
      const float* cell[4][4];
      b.cells<4, const float>(t, -1, inp.data, C, pad, cell);
      // Channel-innermost passes over contiguous rows, so each line vectorises.
      float* dst = v + t * C;
      const int64_t plane = T * C;  // from one transform point to the next
      float* sc = detail::scratch_floats(3, static_cast<size_t>(16 * C));  // s = B^T d, [4][4][C]
      const auto srow = [sc, C](int i, int j) { return sc + (i * 4 + j) * C; };
      for (int j = 0; j < 4; ++j) {
        sub(srow(0, j), cell[0][j], cell[2][j], C);
        add(srow(1, j), cell[1][j], cell[2][j], C);
        sub(srow(2, j), cell[2][j], cell[1][j], C);
        sub(srow(3, j), cell[1][j], cell[3][j], C);
      }
      for (int i = 0; i < 4; ++i) {  // V = s B
        float* vi = dst + i * 4 * plane;
        sub(vi, srow(i, 0), srow(i, 2), C);
        add(vi + plane, srow(i, 1), srow(i, 2), C);
        sub(vi + 2 * plane, srow(i, 2), srow(i, 1), C);
        sub(vi + 3 * plane, srow(i, 1), srow(i, 3), C);
      }
    }
  });
}

}  // namespace

void winograd_3x3_forward(TensorView out, TensorView inp, TensorView u, TensorView bias,
                          bool accumulate) {
  const char* op = "winograd_3x3_forward";
  check_shape(op, "inp", inp, {-1, -1, -1, -1});
  const int64_t C = inp.shape[3];
  check_shape(op, "u", u, {16, C, -1});
  const Blocks b{inp.shape[0], inp.shape[1],           inp.shape[2],          C,
                 u.shape[2],   (inp.shape[1] + 1) / 2, (inp.shape[2] + 1) / 2};
  check_shape(op, "out", out, {b.N, b.H, b.W, b.O});
  if (!bias.empty()) check_numel(op, "bias", bias, b.O);
  if (accumulate && !bias.empty())
    throw std::invalid_argument(std::string(op) + ": accumulate takes no bias");
  const int64_t T = b.count();
  float* v = detail::scratch_floats(0, static_cast<size_t>(16 * T * C));
  float* m = detail::scratch_floats(1, static_cast<size_t>(16 * T * b.O));
  // The padding (and a missing bias) reads zeros from here, and each thread drops the outputs
  // beyond the map into its own sink, so the channel loops run without branches and vectorise.
  float* pad = detail::scratch_floats(2, static_cast<size_t>(std::max(C, b.O)));
  for (int64_t k = 0; k < std::max(C, b.O); ++k) pad[k] = 0.0f;

  transform_input(v, inp, b, pad);

  for (int x = 0; x < 16; ++x) {
    gemm(false, false, T, b.O, C, 1.0f, v + x * T * C, C, u.data + x * C * b.O, b.O, 0.0f,
         m + x * T * b.O, b.O);
  }

  // out = A^T m A (+ bias) for each block's inside outputs.
  const float* shift = bias.empty() ? pad : bias.data;  // what each output adds
  parallel_for(T, 4, [&](int64_t t0, int64_t t1) {
    // s = A^T p, [2][4][O], then the sink of the outputs beyond the map.
    float* sc = detail::scratch_floats(3, static_cast<size_t>(9 * b.O));
    const auto srow = [sc, &b](int i, int j) { return sc + (i * 4 + j) * b.O; };
    const int64_t plane = T * b.O;
    for (int64_t t = t0; t < t1; ++t) {
      const float* p = m + t * b.O;
      for (int j = 0; j < 4; ++j) {  // rows of A^T: [1,1,1,0], [0,1,-1,-1]
        const float* pj = p + j * plane;
        plus3<false>(srow(0, j), pj, pj + 4 * plane, pj + 8 * plane, pad, b.O);
        minus2<false>(srow(1, j), pj + 4 * plane, pj + 8 * plane, pj + 12 * plane, pad, b.O);
      }
      float* dst[2][2];
      b.cells<2, float>(t, 0, out.data, b.O, sc + 8 * b.O, dst);
      for (int i = 0; i < 2; ++i) {  // Y = s A (+ bias)
        if (accumulate) {
          plus3<true>(dst[i][0], srow(i, 0), srow(i, 1), srow(i, 2), pad, b.O);
          minus2<true>(dst[i][1], srow(i, 1), srow(i, 2), srow(i, 3), pad, b.O);
        } else {
          plus3<false>(dst[i][0], srow(i, 0), srow(i, 1), srow(i, 2), shift, b.O);
          minus2<false>(dst[i][1], srow(i, 1), srow(i, 2), srow(i, 3), shift, b.O);
        }
      }
    }
  });
}

void winograd_3x3_weight_grad(TensorView dweight, TensorView dbias, TensorView inp,
                              TensorView dout) {
  const char* op = "winograd_3x3_weight_grad";
  check_shape(op, "inp", inp, {-1, -1, -1, -1});
  check_shape(op, "dout", dout, {inp.shape[0], inp.shape[1], inp.shape[2], -1});
  const Blocks b{inp.shape[0],  inp.shape[1],           inp.shape[2],          inp.shape[3],
                 dout.shape[3], (inp.shape[1] + 1) / 2, (inp.shape[2] + 1) / 2};
  const int64_t C = b.C, O = b.O, T = b.count();
  if (!dweight.empty()) check_shape(op, "dweight", dweight, {O, C, 3, 3});
  if (!dbias.empty()) {
    check_numel(op, "dbias", dbias, O);
    const int64_t rows = b.N * b.H * b.W;
    for (int64_t r = 0; r < rows; ++r) {
      const float* __restrict g = dout.data + r * O;
      float* __restrict db = dbias.data;
      for (int64_t o = 0; o < O; ++o) db[o] += g[o];
    }
  }
  if (dweight.empty()) return;
  float* v = detail::scratch_floats(0, static_cast<size_t>(16 * T * C));
  float* yh = detail::scratch_floats(1, static_cast<size_t>(16 * T * O));
  float* pad = detail::scratch_floats(2, static_cast<size_t>(std::max(C, O)));
  for (int64_t k = 0; k < std::max(C, O); ++k) pad[k] = 0.0f;
  transform_input(v, inp, b, pad);

  // yh[x][t][o] = (A g A^T)[x] for block t's 2x2 output gradients g (zero beyond the map).
  parallel_for(T, 4, [&](int64_t t0, int64_t t1) {
    for (int64_t t = t0; t < t1; ++t) {
      const float* g[2][2];
      b.cells<2, const float>(t, 0, dout.data, O, pad, g);
      float* sc = detail::scratch_floats(3, static_cast<size_t>(8 * O));  // s = A g, [4][2][O]
      const auto srow = [sc, O](int i, int j) { return sc + (i * 2 + j) * O; };
      for (int j = 0; j < 2; ++j) {  // rows of A: [1,0], [1,1], [1,-1], [0,-1]
        copy(srow(0, j), g[0][j], O);
        add(srow(1, j), g[0][j], g[1][j], O);
        sub(srow(2, j), g[0][j], g[1][j], O);
        neg(srow(3, j), g[1][j], O);
      }
      const int64_t plane = T * O;
      float* dst = yh + t * O;
      for (int i = 0; i < 4; ++i) {  // (s A^T)
        float* yi = dst + i * 4 * plane;
        copy(yi, srow(i, 0), O);
        add(yi + plane, srow(i, 0), srow(i, 1), O);
        sub(yi + 2 * plane, srow(i, 0), srow(i, 1), O);
        neg(yi + 3 * plane, srow(i, 1), O);
      }
    }
  });

  // du[x] [C, O] = v[x]^T yh[x]: the gradient of the transformed weight, summed over blocks.
  float* du = detail::scratch_floats(3, static_cast<size_t>(16 * C * O));
  for (int x = 0; x < 16; ++x) {
    gemm(true, false, C, O, T, 1.0f, v + x * T * C, C, yh + x * T * O, O, 0.0f, du + x * C * O, O);
  }

  // dweight[o][c] += G^T du G (the weight transform's transpose).
  parallel_for(O, 8, [&](int64_t o0, int64_t o1) {
    for (int64_t o = o0; o < o1; ++o) {
      for (int64_t c = 0; c < C; ++c) {
        float mm[4][4], t[3][4];
        for (int p = 0; p < 4; ++p)
          for (int q = 0; q < 4; ++q) mm[p][q] = du[((p * 4 + q) * C + c) * O + o];
        for (int q = 0; q < 4; ++q) {  // t = G^T mm
          t[0][q] = mm[0][q] + 0.5f * (mm[1][q] + mm[2][q]);
          t[1][q] = 0.5f * (mm[1][q] - mm[2][q]);
          t[2][q] = 0.5f * (mm[1][q] + mm[2][q]) + mm[3][q];
        }
        float* dw = dweight.data + (o * C + c) * 9;
        for (int r = 0; r < 3; ++r) {  // dg = t G
          dw[r * 3 + 0] += t[r][0] + 0.5f * (t[r][1] + t[r][2]);
          dw[r * 3 + 1] += 0.5f * (t[r][1] - t[r][2]);
          dw[r * 3 + 2] += 0.5f * (t[r][1] + t[r][2]) + t[r][3];
        }
      }
    }
  });
}

}  // namespace vlmhrl::model
