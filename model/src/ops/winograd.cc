// Winograd F(m x m, 3x3) for m = 2 and 4: see ops/winograd.h for the transforms.
//   weight [O,C,3,3] -> u [P, C, O]   (P = n^2 transform points, n = m + 2)
//   inp [N,H,W,C] -> v [P, T, C]      (T = N * ceil(H/m) * ceil(W/m) blocks)
//   m[x] [T, O] = v[x] u[x] for the P transform points x
//   m -> out [N,H,W,O] (+ bias)
// Every transform is a row of one of the small matrices applied to n vectors of channels:
// `combine` does one such row over all channels at once, with its zero coefficients dropped,
// so each line vectorises over the channels.
#include "vlmhrl/model/ops/winograd.h"

#include <algorithm>
#include <array>
#include <stdexcept>
#include <string>
#include <utility>

#include "../scratch.h"
#include "vlmhrl/model/gemm.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

namespace {

// The transform matrices of F(m x m, 3x3) (n = m + 2 inputs per side): B^T [n,n], G [n,3],
// A^T [m,n] (the weight gradient uses A and G^T, read as their columns).
template <int M>
struct Tile;

template <>
struct Tile<2> {
  static constexpr int n = 4;
  static constexpr float BT[4][4] = {{1, 0, -1, 0}, {0, 1, 1, 0}, {0, -1, 1, 0}, {0, 1, 0, -1}};
  static constexpr float G[4][3] = {{1, 0, 0}, {0.5f, 0.5f, 0.5f}, {0.5f, -0.5f, 0.5f}, {0, 0, 1}};
  static constexpr float AT[2][4] = {{1, 1, 1, 0}, {0, 1, -1, -1}};
};

// Interpolation points 0, 1, -1, 2, -2 and infinity.
template <>
struct Tile<4> {
  static constexpr int n = 6;
  static constexpr float BT[6][6] = {{4, 0, -5, 0, 1, 0},  {0, -4, -4, 1, 1, 0},
                                     {0, 4, -4, -1, 1, 0}, {0, -2, -1, 2, 1, 0},
                                     {0, 2, -1, -2, 1, 0}, {0, 4, 0, -5, 0, 1}};
  static constexpr float G[6][3] = {{1.0f / 4, 0, 0},
                                    {-1.0f / 6, -1.0f / 6, -1.0f / 6},
                                    {-1.0f / 6, 1.0f / 6, -1.0f / 6},
                                    {1.0f / 24, 1.0f / 12, 1.0f / 6},
                                    {1.0f / 24, -1.0f / 12, 1.0f / 6},
                                    {0, 0, 1}};
  static constexpr float AT[4][6] = {
      {1, 1, 1, 1, 1, 0}, {0, 1, -1, 2, -2, 0}, {0, 1, 1, 4, 4, 0}, {0, 1, -1, 8, -8, 1}};
};

// One row of a transform matrix, its nonzero terms only, plus an optional extra term of
// coefficient 1 (the bias).
constexpr int kMaxTerms = 7;
struct Row {
  int count = 0;
  int index[kMaxTerms] = {};
  float coef[kMaxTerms] = {};
};
template <int S>
constexpr Row row_of(const float (&m)[S]) {
  Row r;
  for (int s = 0; s < S; ++s) {
    if (m[s] != 0.0f) {
      r.index[r.count] = s;
      r.coef[r.count++] = m[s];
    }
  }
  return r;
}

// o (+)= sum_k c[k] r[k][.] over n floats, K terms.
template <int K, bool Accumulate>
inline void combine_terms(float* __restrict o, const float* const (&r)[kMaxTerms],
                          const float (&c)[kMaxTerms], int64_t n) {
  for (int64_t i = 0; i < n; ++i) {
    float acc = c[0] * r[0][i];
    for (int k = 1; k < K; ++k) acc += c[k] * r[k][i];
    o[i] = Accumulate ? o[i] + acc : acc;
  }
}

// combine_terms for K = 1 .. kMaxTerms, by K - 1.
template <bool Accumulate, size_t... K>
constexpr auto term_kernels(std::index_sequence<K...>) {
  return std::array{&combine_terms<static_cast<int>(K) + 1, Accumulate>...};
}

// o (+)= the row applied to in[index] (and + extra, when given), over n floats.
template <bool Accumulate = false>
void combine(float* o, const Row& row, const float* const* in, int64_t n,
             const float* extra = nullptr) {
  const float* r[kMaxTerms];
  float c[kMaxTerms];
  int k = 0;
  for (; k < row.count; ++k) {
    r[k] = in[row.index[k]];
    c[k] = row.coef[k];
  }
  if (extra != nullptr) {
    r[k] = extra;
    c[k++] = 1.0f;
  }
  if (k == 0) throw std::logic_error("winograd: a transform row without terms");
  static constexpr auto kernels =
      term_kernels<Accumulate>(std::make_index_sequence<static_cast<size_t>(kMaxTerms)>());
  kernels[static_cast<size_t>(k - 1)](o, r, c, n);
}

// The rows of a matrix, and of its transpose, as term lists.
template <int R>
struct Rows {
  Row of[R];
};
template <int R, int S>
constexpr Rows<R> rows_of(const float (&m)[R][S]) {
  Rows<R> out;
  for (int i = 0; i < R; ++i) out.of[i] = row_of(m[i]);
  return out;
}
template <int R, int S>
constexpr Rows<S> columns_of(const float (&m)[R][S]) {
  Rows<S> out;
  for (int j = 0; j < S; ++j) {
    float col[R] = {};
    for (int i = 0; i < R; ++i) col[i] = m[i][j];
    out.of[j] = row_of(col);
  }
  return out;
}

// The blocks of m x m outputs of a [N,H,W,.] map.
struct Blocks {
  int64_t N, H, W, C, O, m, bh, bw;
  int64_t count() const { return N * bh * bw; }
  // The S x S cells of block t whose top-left cell is (m bi + from, m bj + from), in the
  // [N,H,W,width] map at base; a cell outside the map is `outside`.
  template <int S, class F>
  void cells(int64_t t, int from, F* base, int64_t width, F* outside, F* (&cell)[S][S]) const {
    const int64_t img = t / (bh * bw), bi = (t / bw) % bh, bj = t % bw;
    for (int i = 0; i < S; ++i) {
      for (int j = 0; j < S; ++j) {
        const int64_t y = m * bi + i + from, x = m * bj + j + from;
        const bool inside = y >= 0 && y < H && x >= 0 && x < W;
        cell[i][j] = inside ? base + ((img * H + y) * W + x) * width : outside;
      }
    }
  }
};

Blocks blocks_of(TensorView inp, int64_t O, int m) {
  return {inp.shape[0],
          inp.shape[1],
          inp.shape[2],
          inp.shape[3],
          O,
          m,
          (inp.shape[1] + m - 1) / m,
          (inp.shape[2] + m - 1) / m};
}

// The 3x3 kernel of (o, c) in either layout.
inline float kernel_at(TensorView w, ConvLayout layout, int64_t C, int64_t o, int64_t c, int u,
                       int v) {
  return layout == ConvLayout::kOIHW ? w.data[((o * C + c) * 3 + u) * 3 + v]
                                     : w.data[((o * 3 + u) * 3 + v) * C + c];
}

// u[x][i][j] = (G g G^T)[x] with g the kernel of pair (i, j) that kernel(i, j, r, s) reads.
// The kernels are first laid out as 9 planes [rows, cols] (one per kernel tap), so both
// products with G are combinations of whole planes and vectorise: t[p][s] = sum_r G[p][r]
// g[r][s] (n x 3 planes), U[p][q] = sum_s t[p][s] G[q][s].
template <int M, class Kernel>
void transform_kernels(float* u, int64_t rows, int64_t cols, Kernel kernel) {
  using T = Tile<M>;
  constexpr int n = T::n;
  static constexpr auto g_rows = rows_of(T::G);
  const int64_t plane = rows * cols;
  float* taps = detail::scratch_floats(0, static_cast<size_t>(9 * plane));
  parallel_for(rows, 8, [&](int64_t i0, int64_t i1) {
    for (int64_t i = i0; i < i1; ++i)
      for (int64_t j = 0; j < cols; ++j)
        for (int r = 0; r < 3; ++r)
          for (int q = 0; q < 3; ++q) taps[(r * 3 + q) * plane + i * cols + j] = kernel(i, j, r, q);
  });
  constexpr int64_t kChunk = 1024;  // elements of a plane per task: t stays in L1/L2
  parallel_for((plane + kChunk - 1) / kChunk, 1, [&](int64_t c0, int64_t c1) {
    float* t = detail::scratch_floats(3, static_cast<size_t>(n * 3 * kChunk));
    for (int64_t chunk = c0; chunk < c1; ++chunk) {
      const int64_t e0 = chunk * kChunk, len = std::min(kChunk, plane - e0);
      for (int s = 0; s < 3; ++s) {  // t = G g
        const float* col[3] = {taps + s * plane + e0, taps + (3 + s) * plane + e0,
                               taps + (6 + s) * plane + e0};
        for (int p = 0; p < n; ++p) combine(t + (p * 3 + s) * kChunk, g_rows.of[p], col, len);
      }
      for (int p = 0; p < n; ++p) {  // U = t G^T
        const float* trow[3] = {t + p * 3 * kChunk, t + (p * 3 + 1) * kChunk,
                                t + (p * 3 + 2) * kChunk};
        for (int q = 0; q < n; ++q) combine(u + (p * n + q) * plane + e0, g_rows.of[q], trow, len);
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

// The tile whose transform has u.shape[0] points.
int tile_of(const char* op, TensorView u) {
  if (u.ndim >= 1 && u.shape[0] == 16) return 2;
  if (u.ndim >= 1 && u.shape[0] == 36) return 4;
  throw std::invalid_argument(std::string(op) + ": u has " +
                              (u.ndim >= 1 ? std::to_string(u.shape[0]) : std::string("no")) +
                              " transform points; F(2x2, 3x3) has 16 and F(4x4, 3x3) 36");
}

template <class Kernel>
void transform_weight(const char* op, TensorView u, int64_t rows, int64_t cols, Kernel kernel) {
  const int m = tile_of(op, u);
  check_shape(op, "u", u, {m == 2 ? 16 : 36, rows, cols});
  if (m == 2)
    transform_kernels<2>(u.data, rows, cols, kernel);
  else
    transform_kernels<4>(u.data, rows, cols, kernel);
}

}  // namespace

void winograd_3x3_weight(TensorView u, TensorView weight, ConvLayout layout) {
  const auto [O, C] = weight_dims("winograd_3x3_weight", weight, layout);
  transform_weight("winograd_3x3_weight", u, C, O, [&, C = C](int64_t c, int64_t o, int r, int q) {
    return kernel_at(weight, layout, C, o, c, r, q);
  });
}

void winograd_3x3_weight_input_grad(TensorView u, TensorView weight, ConvLayout layout) {
  const auto [O, C] = weight_dims("winograd_3x3_weight_input_grad", weight, layout);
  transform_weight("winograd_3x3_weight_input_grad", u, O, C,
                   [&, C = C](int64_t o, int64_t c, int r, int q) {
                     return kernel_at(weight, layout, C, o, c, 2 - r, 2 - q);
                   });
}

namespace {

// v[x][t][c] = (B^T d B)[x] for block t's n x n inputs d of inp [N,H,W,C] (zero outside the
// image, read from pad); v is [P, T, C].
template <int M>
void transform_input(float* v, TensorView inp, const Blocks& b, const float* pad) {
  using T = Tile<M>;
  constexpr int n = T::n;
  static constexpr auto bt = rows_of(T::BT);
  const int64_t count = b.count(), C = b.C;
  parallel_for(count, 4, [&](int64_t t0, int64_t t1) {
    float* sc = detail::scratch_floats(3, static_cast<size_t>(n * n * C));  // s = B^T d
    for (int64_t t = t0; t < t1; ++t) {
      const float* cell[n][n];
      b.cells<n, const float>(t, -1, inp.data, C, pad, cell);
      const int64_t plane = count * C;  // from one transform point to the next
      for (int j = 0; j < n; ++j) {
        const float* col[n];
        for (int k = 0; k < n; ++k) col[k] = cell[k][j];
        for (int i = 0; i < n; ++i) combine(sc + (i * n + j) * C, bt.of[i], col, C);
      }
      for (int i = 0; i < n; ++i) {  // V = s B
        const float* srow[n];
        for (int k = 0; k < n; ++k) srow[k] = sc + (i * n + k) * C;
        for (int j = 0; j < n; ++j) combine(v + (i * n + j) * plane + t * C, bt.of[j], srow, C);
      }
    }
  });
}

// out (+)= A^T m A (+ shift) for each block's inside outputs; m is [P, T, O].
template <int M>
void transform_output(TensorView out, const float* mm, const Blocks& b, const float* shift,
                      bool accumulate) {
  using T = Tile<M>;
  constexpr int n = T::n;
  static constexpr auto at = rows_of(T::AT);
  const int64_t count = b.count(), O = b.O;
  parallel_for(count, 4, [&](int64_t t0, int64_t t1) {
    // s = A^T p, [m][n][O], then the sink of the outputs beyond the map.
    float* sc = detail::scratch_floats(3, static_cast<size_t>((M * n + 1) * O));
    const int64_t plane = count * O;
    for (int64_t t = t0; t < t1; ++t) {
      const float* p = mm + t * O;
      for (int j = 0; j < n; ++j) {
        const float* col[n];
        for (int k = 0; k < n; ++k) col[k] = p + (k * n + j) * plane;
        for (int i = 0; i < M; ++i) combine(sc + (i * n + j) * O, at.of[i], col, O);
      }
      float* dst[M][M];
      b.cells<M, float>(t, 0, out.data, O, sc + M * n * O, dst);
      for (int i = 0; i < M; ++i) {  // Y = s A (+ shift)
        const float* srow[n];
        for (int k = 0; k < n; ++k) srow[k] = sc + (i * n + k) * O;
        for (int j = 0; j < M; ++j) {
          if (accumulate)
            combine<true>(dst[i][j], at.of[j], srow, O);
          else
            combine(dst[i][j], at.of[j], srow, O, shift);
        }
      }
    }
  });
}

template <int M>
void forward_tile(TensorView out, TensorView inp, TensorView u, TensorView bias, bool accumulate) {
  constexpr int P = Tile<M>::n * Tile<M>::n;
  const Blocks b = blocks_of(inp, u.shape[2], M);
  const int64_t T = b.count(), C = b.C;
  float* v = detail::scratch_floats(0, static_cast<size_t>(P * T * C));
  float* mm = detail::scratch_floats(1, static_cast<size_t>(P * T * b.O));
  // The padding reads zeros from here, and each thread drops the outputs beyond the map into
  // its own sink, so the channel loops run without branches and vectorise.
  float* pad = detail::scratch_floats(2, static_cast<size_t>(std::max(C, b.O)));
  std::fill(pad, pad + std::max(C, b.O), 0.0f);
  transform_input<M>(v, inp, b, pad);
  for (int x = 0; x < P; ++x) {
    gemm(false, false, T, b.O, C, 1.0f, v + x * T * C, C, u.data + x * C * b.O, b.O, 0.0f,
         mm + x * T * b.O, b.O);
  }
  transform_output<M>(out, mm, b, bias.empty() ? pad : bias.data, accumulate);
}

}  // namespace

void winograd_3x3_forward(TensorView out, TensorView inp, TensorView u, TensorView bias,
                          bool accumulate) {
  const char* op = "winograd_3x3_forward";
  check_shape(op, "inp", inp, {-1, -1, -1, -1});
  const int m = tile_of(op, u);
  check_shape(op, "u", u, {m == 2 ? 16 : 36, inp.shape[3], -1});
  check_shape(op, "out", out, {inp.shape[0], inp.shape[1], inp.shape[2], u.shape[2]});
  if (!bias.empty()) check_numel(op, "bias", bias, u.shape[2]);
  if (accumulate && !bias.empty())
    throw std::invalid_argument(std::string(op) + ": accumulate takes no bias");
  if (m == 2)
    forward_tile<2>(out, inp, u, bias, accumulate);
  else
    forward_tile<4>(out, inp, u, bias, accumulate);
}

namespace {

template <int M>
void weight_grad_tile(TensorView dweight, TensorView inp, TensorView dout) {
  using T = Tile<M>;
  constexpr int n = T::n, P = n * n;
  static constexpr auto a = columns_of(T::AT);  // the rows of A [n, m]
  const Blocks b = blocks_of(inp, dout.shape[3], M);
  const int64_t C = b.C, O = b.O, count = b.count();
  float* v = detail::scratch_floats(0, static_cast<size_t>(P * count * C));
  float* yh = detail::scratch_floats(1, static_cast<size_t>(P * count * O));
  float* pad = detail::scratch_floats(2, static_cast<size_t>(std::max(C, O)));
  std::fill(pad, pad + std::max(C, O), 0.0f);
  transform_input<M>(v, inp, b, pad);

  // yh[x][t][o] = (A g A^T)[x] for block t's m x m output gradients g (zero beyond the map).
  parallel_for(count, 4, [&](int64_t t0, int64_t t1) {
    float* sc = detail::scratch_floats(3, static_cast<size_t>(n * M * O));  // s = A g, [n][m]
    const int64_t plane = count * O;
    for (int64_t t = t0; t < t1; ++t) {
      const float* g[M][M];
      b.cells<M, const float>(t, 0, dout.data, O, pad, g);
      for (int j = 0; j < M; ++j) {
        const float* col[M];
        for (int k = 0; k < M; ++k) col[k] = g[k][j];
        for (int i = 0; i < n; ++i) combine(sc + (i * M + j) * O, a.of[i], col, O);
      }
      for (int i = 0; i < n; ++i) {  // (s A^T)
        const float* srow[M];
        for (int k = 0; k < M; ++k) srow[k] = sc + (i * M + k) * O;
        for (int j = 0; j < n; ++j) combine(yh + (i * n + j) * plane + t * O, a.of[j], srow, O);
      }
    }
  });

  // du[x] [C, O] = v[x]^T yh[x]: the gradient of the transformed weight, summed over blocks.
  float* du = detail::scratch_floats(3, static_cast<size_t>(P * C * O));
  for (int x = 0; x < P; ++x) {
    gemm(true, false, C, O, count, 1.0f, v + x * count * C, C, yh + x * count * O, O, 0.0f,
         du + x * C * O, O);
  }

  // dweight[o][c] += G^T du G (the weight transform's transpose), over whole [C, O] planes as
  // in transform_kernels: t[r][q] = sum_p G[p][r] du[p][q] (3 x n), dg[r][s] = sum_q t[r][q]
  // G[q][s] (9 taps), then added into dweight's [O, C, 3, 3] layout.
  static constexpr auto gt = columns_of(T::G);  // the rows of G^T
  const int64_t plane = C * O;
  float* taps = detail::scratch_floats(0, static_cast<size_t>(9 * plane));  // v is spent
  constexpr int64_t kChunk = 1024;
  parallel_for((plane + kChunk - 1) / kChunk, 1, [&](int64_t c0, int64_t c1) {
    float* t = detail::scratch_floats(2, static_cast<size_t>(3 * n * kChunk));  // pad is spent
    for (int64_t chunk = c0; chunk < c1; ++chunk) {
      const int64_t e0 = chunk * kChunk, len = std::min(kChunk, plane - e0);
      for (int q = 0; q < n; ++q) {  // t = G^T du
        const float* col[n];
        for (int k = 0; k < n; ++k) col[k] = du + (k * n + q) * plane + e0;
        for (int r = 0; r < 3; ++r) combine(t + (r * n + q) * kChunk, gt.of[r], col, len);
      }
      for (int r = 0; r < 3; ++r) {  // dg = t G
        const float* trow[n];
        for (int k = 0; k < n; ++k) trow[k] = t + (r * n + k) * kChunk;
        for (int q = 0; q < 3; ++q) combine(taps + (r * 3 + q) * plane + e0, gt.of[q], trow, len);
      }
    }
  });
  parallel_for(O, 8, [&](int64_t o0, int64_t o1) {
    for (int64_t o = o0; o < o1; ++o)
      for (int64_t c = 0; c < C; ++c) {
        float* dw = dweight.data + (o * C + c) * 9;
        for (int k = 0; k < 9; ++k) dw[k] += taps[k * plane + c * O + o];
      }
  });
}

}  // namespace

void winograd_3x3_weight_grad(TensorView dweight, TensorView dbias, TensorView inp, TensorView dout,
                              WinogradTile tile) {
  const char* op = "winograd_3x3_weight_grad";
  check_shape(op, "inp", inp, {-1, -1, -1, -1});
  check_shape(op, "dout", dout, {inp.shape[0], inp.shape[1], inp.shape[2], -1});
  const int64_t C = inp.shape[3], O = dout.shape[3];
  if (!dweight.empty()) check_shape(op, "dweight", dweight, {O, C, 3, 3});
  if (!dbias.empty()) {
    check_numel(op, "dbias", dbias, O);
    const int64_t rows = inp.shape[0] * inp.shape[1] * inp.shape[2];
    for (int64_t r = 0; r < rows; ++r) {
      const float* __restrict g = dout.data + r * O;
      float* __restrict db = dbias.data;
      for (int64_t o = 0; o < O; ++o) db[o] += g[o];
    }
  }
  if (dweight.empty()) return;
  if (tile == WinogradTile::kF2x2)
    weight_grad_tile<2>(dweight, inp, dout);
  else
    weight_grad_tile<4>(dweight, inp, dout);
}

}  // namespace vlmhrl::model
