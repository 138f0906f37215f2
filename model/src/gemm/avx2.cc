// The AVX2 + FMA kernel set (the portable x86-64-v3 build, Zen 2): a 6x16 register tile
// (12 ymm accumulators) run by the shared blocking (blocking.h), and an unpacked path for
// products with one row or a few columns.
#include "isa.h"

#if !defined(__AVX512F__) && defined(__AVX2__) && defined(__FMA__)

#include <immintrin.h>

#include <algorithm>
#include <cstdint>

#include "blocking.h"

namespace vlmhrl::model::gemm_detail {

namespace {

// AVX2 + FMA (x86-64-v3, Zen 2): the same three-level blocking with a 6x16 register tile
// (12 ymm accumulators, two B vectors and one broadcast A value per k). A B micro-panel
// (kc x 16, 16 KiB at kc 256) stays in the 32 KiB L1 while the A panels stream from the
// packed A block in L2 (mc x kc, 240 KiB at 240 x 256 of the 512 KiB L2).
constexpr int64_t kMR = 6;  // rows per A panel / micro-tile
constexpr int64_t kNV = 2;  // ymm vectors per micro-tile row
constexpr int64_t kNR = 8 * kNV;
constexpr int64_t kKC = 256;   // most k per block
constexpr int64_t kMC = 240;   // rows per packed A block (L2)
constexpr int64_t kNC = 3072;  // columns per packed B block (L3)

// In-place transpose of an 8x8 tile held in 8 registers: afterwards r[i] holds column i.
inline void transpose8(__m256 r[8]) {
  __m256 t[8];
  for (int i = 0; i < 4; ++i) {
    t[2 * i] = _mm256_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm256_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  for (int i = 0; i < 2; ++i) {
    r[4 * i + 0] = _mm256_shuffle_ps(t[4 * i + 0], t[4 * i + 2], _MM_SHUFFLE(1, 0, 1, 0));
    r[4 * i + 1] = _mm256_shuffle_ps(t[4 * i + 0], t[4 * i + 2], _MM_SHUFFLE(3, 2, 3, 2));
    r[4 * i + 2] = _mm256_shuffle_ps(t[4 * i + 1], t[4 * i + 3], _MM_SHUFFLE(1, 0, 1, 0));
    r[4 * i + 3] = _mm256_shuffle_ps(t[4 * i + 1], t[4 * i + 3], _MM_SHUFFLE(3, 2, 3, 2));
  }
  for (int i = 0; i < 4; ++i) {
    t[i] = _mm256_permute2f128_ps(r[i], r[i + 4], 0x20);
    t[i + 4] = _mm256_permute2f128_ps(r[i], r[i + 4], 0x31);
  }
  for (int i = 0; i < 8; ++i) r[i] = t[i];
}

// Packs op(A)[i0:i0+mc, k0:k0+kc] into panels of kMR rows: panel p holds, for each k, the kMR
// values of rows p*kMR.. (zero beyond mc).
void pack_a(bool ta, const float* A, int64_t lda, int64_t i0, int64_t mc, int64_t k0, int64_t kc,
            float* dst) {
  static_assert(kMR == 6, "the transposing path stores 6 values per k");
  for (int64_t p = 0; p < mc; p += kMR) {
    const int64_t rows = std::min(kMR, mc - p);
    float* d = dst + p * kc;
    if (ta && rows == kMR) {  // A stored [K, M]: the 6 values of one k are contiguous (4 + 2)
      for (int64_t k = 0; k < kc; ++k) {
        const float* s = A + (k0 + k) * lda + i0 + p;
        float* o = d + k * kMR;
        _mm_storeu_ps(o, _mm_loadu_ps(s));
        _mm_storel_pi(reinterpret_cast<__m64*>(o + 4),
                      _mm_loadl_pi(_mm_setzero_ps(), reinterpret_cast<const __m64*>(s + 4)));
      }
    } else if (ta) {
      for (int64_t k = 0; k < kc; ++k) {
        const float* s = A + (k0 + k) * lda + i0 + p;
        float* o = d + k * kMR;
        copy_padded(o, s, rows, kMR);
      }
    } else if (rows == kMR) {
      // A stored [M, K]: transpose 8 k of the 6 rows at a time (2 zero rows pad the tile).
      const float* s = A + (i0 + p) * lda + k0;
      int64_t k = 0;
      for (; k + 8 <= kc; k += 8) {
        __m256 r[8];
        for (int i = 0; i < kMR; ++i) r[i] = _mm256_loadu_ps(s + i * lda + k);
        for (int i = kMR; i < 8; ++i) r[i] = _mm256_setzero_ps();
        transpose8(r);
        // r[kk] holds the rows' values at k + kk. An 8-wide store spills 2 zeros into the next
        // k's slot, which the next store overwrites; the last one is stored as 4 + 2.
        for (int kk = 0; kk < 7; ++kk) _mm256_storeu_ps(d + (k + kk) * kMR, r[kk]);
        float* o = d + (k + 7) * kMR;
        _mm_storeu_ps(o, _mm256_castps256_ps128(r[7]));
        _mm_storel_pi(reinterpret_cast<__m64*>(o + 4), _mm256_extractf128_ps(r[7], 1));
      }
      for (; k < kc; ++k) {
        for (int64_t r = 0; r < kMR; ++r) d[k * kMR + r] = s[r * lda + k];
      }
    } else {
      for (int64_t r = 0; r < rows; ++r) {
        const float* s = A + (i0 + p + r) * lda + k0;
        for (int64_t k = 0; k < kc; ++k) d[k * kMR + r] = s[k];
      }
      for (int64_t r = rows; r < kMR; ++r) {
        for (int64_t k = 0; k < kc; ++k) d[k * kMR + r] = 0.0f;
      }
    }
  }
}

// Packs op(B)[k0:k0+kc, j0:j0+nc] into panels of kNR columns: panel q holds, for each k, the
// kNR values of columns q*kNR.. (zero beyond nc).
void pack_b(bool tb, const float* B, int64_t ldb, int64_t k0, int64_t kc, int64_t j0, int64_t nc,
            float* dst) {
  for (int64_t q = 0; q < nc; q += kNR) {
    const int64_t cols = std::min(kNR, nc - q);
    float* d = dst + q * kc;
    if (!tb) {  // B stored [K, N]: one k's columns are contiguous
      if (cols == kNR) {
        for (int64_t k = 0; k < kc; ++k) {
          const float* s = B + (k0 + k) * ldb + j0 + q;
          for (int v = 0; v < kNV; ++v)
            _mm256_store_ps(d + k * kNR + 8 * v, _mm256_loadu_ps(s + 8 * v));
        }
      } else {
        for (int64_t k = 0; k < kc; ++k) {
          const float* s = B + (k0 + k) * ldb + j0 + q;
          float* o = d + k * kNR;
          copy_padded(o, s, cols, kNR);
        }
      }
    } else if (cols == kNR) {
      // B stored [N, K]: transpose 8x8 tiles in registers (8 columns, 8 k at a time).
      int64_t k = 0;
      for (; k + 8 <= kc; k += 8) {
        for (int64_t h = 0; h < kNV; ++h) {
          __m256 r[8];
          const float* s = B + (j0 + q + 8 * h) * ldb + k0 + k;
          for (int c = 0; c < 8; ++c) r[c] = _mm256_loadu_ps(s + c * ldb);
          transpose8(r);
          for (int kk = 0; kk < 8; ++kk) _mm256_store_ps(d + (k + kk) * kNR + 8 * h, r[kk]);
        }
      }
      for (int64_t c = 0; c < kNR; ++c) {
        const float* s = B + (j0 + q + c) * ldb + k0;
        for (int64_t kk = k; kk < kc; ++kk) d[kk * kNR + c] = s[kk];
      }
    } else {
      for (int64_t c = 0; c < kNR; ++c) {
        if (c >= cols) {
          for (int64_t k = 0; k < kc; ++k) d[k * kNR + c] = 0.0f;
          continue;
        }
        const float* s = B + (j0 + q + c) * ldb + k0;
        for (int64_t k = 0; k < kc; ++k) d[k * kNR + c] = s[k];
      }
    }
  }
}

// Lane masks for partial tiles: kMaskTable + 8 - n enables the first n lanes (0 <= n <= 8).
alignas(64) constexpr int32_t kMaskTable[16] = {-1, -1, -1, -1, -1, -1, -1, -1,
                                                0,  0,  0,  0,  0,  0,  0,  0};

inline __m256i lane_mask(int64_t n) {
  n = std::clamp<int64_t>(n, 0, 8);
  return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(kMaskTable + 8 - n));
}

// The C update after a k block. beta_mode 0: alpha acc; 1: alpha acc + C (one FMA); 2: beta C +
// alpha acc. Written with FMAs where there is an add, so the compiler has no separate multiply
// and add that it could contract into an FMA differently in different functions.
inline __m256 apply_c(__m256 acc, __m256 va, __m256 vb, int beta_mode, __m256 cv) {
  if (beta_mode == 1) return _mm256_fmadd_ps(acc, va, cv);
  const __m256 x = _mm256_mul_ps(acc, va);
  return beta_mode == 2 ? _mm256_fmadd_ps(cv, vb, x) : x;
}

// C[R rows, cols <= kNR] (op)= alpha * Apanel * Bpanel, R <= kMR. Full and partial tiles do
// the same arithmetic per element (partial ones only mask the C loads and stores). kDirect:
// b is B itself (stored [K,N], k-th row at b + k * ldbk, kNR columns), not a packed panel; the
// arithmetic is the same.
template <int R, bool kDirect>
void micro_kernel(int64_t kc, const float* __restrict a, const float* __restrict b, int64_t ldbk,
                  float* c, int64_t ldc, int64_t cols, float alpha, int beta_mode, float beta) {
  const int64_t sb = kDirect ? ldbk : kNR;
  __m256 acc[R][kNV];
#pragma GCC unroll 6
  for (int r = 0; r < R; ++r) {  // the C tile is read or written after the k loop
    _mm_prefetch(reinterpret_cast<const char*>(c + r * ldc), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(c + r * ldc + kNR - 1), _MM_HINT_T0);
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) acc[r][v] = _mm256_setzero_ps();
  }
#pragma GCC unroll 4
  for (int64_t k = 0; k < kc; ++k) {
    __m256 bv[kNV];
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) {
      bv[v] = kDirect ? _mm256_loadu_ps(b + k * sb + 8 * v) : _mm256_load_ps(b + k * kNR + 8 * v);
    }
    const float* ak = a + k * kMR;
#pragma GCC unroll 6
    for (int r = 0; r < R; ++r) {
      const __m256 av = _mm256_broadcast_ss(ak + r);
#pragma GCC unroll 4
      for (int v = 0; v < kNV; ++v) acc[r][v] = _mm256_fmadd_ps(av, bv[v], acc[r][v]);
    }
  }
  const __m256 va = _mm256_set1_ps(alpha);
  const __m256 vb = _mm256_set1_ps(beta);
  if (cols == kNR) {
#pragma GCC unroll 6
    for (int r = 0; r < R; ++r) {
      float* cr = c + r * ldc;
#pragma GCC unroll 4
      for (int v = 0; v < kNV; ++v) {
        const __m256 cv = beta_mode == 0 ? _mm256_setzero_ps() : _mm256_loadu_ps(cr + 8 * v);
        _mm256_storeu_ps(cr + 8 * v, apply_c(acc[r][v], va, vb, beta_mode, cv));
      }
    }
    return;
  }
  __m256i mask[kNV];
  for (int v = 0; v < kNV; ++v) mask[v] = lane_mask(cols - 8 * v);
#pragma GCC unroll 6
  for (int r = 0; r < R; ++r) {
    float* cr = c + r * ldc;
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) {
      const __m256 cv =
          beta_mode == 0 ? _mm256_setzero_ps() : _mm256_maskload_ps(cr + 8 * v, mask[v]);
      _mm256_maskstore_ps(cr + 8 * v, mask[v], apply_c(acc[r][v], va, vb, beta_mode, cv));
    }
  }
}

using Kernel = void (*)(int64_t, const float*, const float*, int64_t, float*, int64_t, int64_t,
                        float, int, float);
constexpr Kernel kKernels[kMR + 1] = {nullptr,
                                      micro_kernel<1, false>,
                                      micro_kernel<2, false>,
                                      micro_kernel<3, false>,
                                      micro_kernel<4, false>,
                                      micro_kernel<5, false>,
                                      micro_kernel<6, false>};
constexpr Kernel kDirectKernels[kMR + 1] = {nullptr,
                                            micro_kernel<1, true>,
                                            micro_kernel<2, true>,
                                            micro_kernel<3, true>,
                                            micro_kernel<4, true>,
                                            micro_kernel<5, true>,
                                            micro_kernel<6, true>};

// Products with few rows (a few new tokens through the LM on a cached proposal) read B [K,N]
// in place when it lies in L2: each B panel serves at most two row panels, so packing it (one
// more read and a write of the whole matrix) cost more than the products: 7 x 128 x 384 ran at
// 38 against 28 GFLOP/s (vlmhrl-bench-gemm, 1 thread). A B beyond L2 (GPT-2's 768 x 2304) ran
// about 20% slower in place, its strided rows defeating the prefetcher, so it is still packed.
constexpr int64_t kDirectBMaxM = 2 * kMR;
constexpr int64_t kDirectBMaxFloats = int64_t{1} << 17;  // 512 KiB: the L2 of a Zen 2 core

struct Isa {
  static constexpr int64_t kMR = ::vlmhrl::model::gemm_detail::kMR,
                           kNR = ::vlmhrl::model::gemm_detail::kNR;
  static constexpr int64_t kKC = ::vlmhrl::model::gemm_detail::kKC,
                           kMC = ::vlmhrl::model::gemm_detail::kMC,
                           kNC = ::vlmhrl::model::gemm_detail::kNC;
  static constexpr int64_t kDirectBMaxM = ::vlmhrl::model::gemm_detail::kDirectBMaxM;
  static constexpr int64_t kDirectBMaxFloats = ::vlmhrl::model::gemm_detail::kDirectBMaxFloats;
  using Tail = int64_t;  // the kernels mask by column count
  static Tail tail(int64_t cols) { return cols; }
  static void pack_a_block(bool ta, const float* A, int64_t lda, int64_t i0, int64_t mc, int64_t k0,
                           int64_t kc, float* dst) {
    pack_a(ta, A, lda, i0, mc, k0, kc, dst);
  }
  static void pack_b_block(bool tb, const float* B, int64_t ldb, int64_t k0, int64_t kc, int64_t j0,
                           int64_t nc, float* dst) {
    pack_b(tb, B, ldb, k0, kc, j0, nc, dst);
  }
  static void run(int64_t rows, bool direct, int64_t kc, const float* a, const float* b,
                  int64_t ldb, float* c, int64_t ldc, Tail cols, float alpha, int mode,
                  float beta) {
    (direct ? kDirectKernels : kKernels)[rows](kc, a, b, ldb, c, ldc, cols, alpha, mode, beta);
  }
};

// Products with one row or at most 4 columns of C (M == 1: batch-1 inference, one token;
// N <= 4: value heads, small action heads) run unpacked: they are bound by reading the matrix
// operand, which packing would read and write once more (and a B panel of a few columns would be
// padded to 16). gemm() takes this path from the whole product's M and N, so every thread count
// takes it for the same products, and each C element is computed the same way wherever it lies
// (lane by lane, the same reduction for every lane), so results stay bitwise identical for any
// thread count.
constexpr int64_t kRowPathMaxN = 4;  // up to 4 columns (action logits) one by one
constexpr int64_t kRowKUnroll = 4;   // B [K,N]: k per pass over the accumulators

// The C update of 8 (masked: the first cols) elements at c[0], c[inc_c], ...
inline void update_c8(float* c, int64_t inc_c, int64_t cols, __m256 acc, __m256 va, __m256 vb,
                      int mode) {
  const __m256i m = lane_mask(cols);
  if (inc_c == 1) {
    const __m256 cv = mode == 0 ? _mm256_setzero_ps() : _mm256_maskload_ps(c, m);
    _mm256_maskstore_ps(c, m, apply_c(acc, va, vb, mode, cv));
    return;
  }
  alignas(32) float t[8] = {};
  if (mode != 0) {
    for (int64_t i = 0; i < cols; ++i) t[i] = c[i * inc_c];
  }
  _mm256_store_ps(t, apply_c(acc, va, vb, mode, _mm256_load_ps(t)));
  for (int64_t i = 0; i < cols; ++i) c[i * inc_c] = t[i];
}

// c[0:n] (op)= alpha * a . op(B)[:, 0:n], a[k] at a[k * inc_a], c[j] at c[j * inc_c]. Needs
// K > 0 and alpha != 0.
void gemm_row(bool tb, int64_t n, int64_t K, float alpha, const float* a, int64_t inc_a,
              const float* B, int64_t ldb, float beta, float* c, int64_t inc_c) {
  const __m256 va = _mm256_set1_ps(alpha), vb = _mm256_set1_ps(beta);
  const int mode = beta == 0.0f ? 0 : (beta == 1.0f ? 1 : 2);
  PackBuffers& buf = pack_buffers();
  if (!tb) {
    // B stored [K, N]: stream its rows; the accumulators (acc, in L1) are loaded and stored
    // once per kRowKUnroll rows. Per element: one FMA per k in order, then the C update.
    const int64_t n8 = n / 8 * 8;
    const __m256i tail = lane_mask(n - n8);
    float* acc = buf.get_b(static_cast<size_t>((n + 7) / 8 * 8));
    for (int64_t j = 0; j < n; j += 8) _mm256_store_ps(acc + j, _mm256_setzero_ps());
    int64_t k = 0;
    for (; k + kRowKUnroll <= K; k += kRowKUnroll) {
      __m256 av[kRowKUnroll];
      const float* row[kRowKUnroll];
      for (int u = 0; u < kRowKUnroll; ++u) {
        av[u] = _mm256_broadcast_ss(a + (k + u) * inc_a);
        row[u] = B + (k + u) * ldb;
      }
      int64_t j = 0;
      for (; j < n8; j += 8) {
        __m256 s = _mm256_load_ps(acc + j);
        for (int u = 0; u < kRowKUnroll; ++u) {
          s = _mm256_fmadd_ps(av[u], _mm256_loadu_ps(row[u] + j), s);
        }
        _mm256_store_ps(acc + j, s);
      }
      if (j < n) {
        __m256 s = _mm256_load_ps(acc + j);
        for (int u = 0; u < kRowKUnroll; ++u) {
          s = _mm256_fmadd_ps(av[u], _mm256_maskload_ps(row[u] + j, tail), s);
        }
        _mm256_store_ps(acc + j, s);
      }
    }
    for (; k < K; ++k) {
      const __m256 av = _mm256_broadcast_ss(a + k * inc_a);
      const float* row = B + k * ldb;
      for (int64_t j = 0; j < n; j += 8) {
        const __m256 b = j < n8 ? _mm256_loadu_ps(row + j) : _mm256_maskload_ps(row + j, tail);
        _mm256_store_ps(acc + j, _mm256_fmadd_ps(av, b, _mm256_load_ps(acc + j)));
      }
    }
    for (int64_t j = 0; j < n; j += 8) {
      update_c8(c + j * inc_c, inc_c, std::min<int64_t>(8, n - j), _mm256_load_ps(acc + j), va, vb,
                mode);
    }
    return;
  }
  // B stored [N, K]: dot products with contiguous rows, 8 columns at a time: 8 lanes of
  // partial sums over k (k mod 8 per lane), then a fixed reduction.
  const float* ac = a;
  if (inc_a != 1) {
    float* t = buf.get_a(static_cast<size_t>(K));
    for (int64_t k = 0; k < K; ++k) t[k] = a[k * inc_a];
    ac = t;
  }
  const int64_t k8 = K / 8 * 8;
  const __m256i ktail = lane_mask(K - k8);
  for (int64_t j0 = 0; j0 < n; j0 += 8) {
    const int64_t cols = std::min<int64_t>(8, n - j0);
    __m256 s[8];
    for (int i = 0; i < 8; ++i) s[i] = _mm256_setzero_ps();
    for (int64_t k = 0; k < k8; k += 8) {
      const __m256 av = _mm256_loadu_ps(ac + k);
      for (int i = 0; i < 8; ++i) {
        if (i < cols) s[i] = _mm256_fmadd_ps(_mm256_loadu_ps(B + (j0 + i) * ldb + k), av, s[i]);
      }
    }
    if (k8 < K) {
      const __m256 av = _mm256_maskload_ps(ac + k8, ktail);
      for (int i = 0; i < 8; ++i) {
        if (i < cols) {
          s[i] = _mm256_fmadd_ps(_mm256_maskload_ps(B + (j0 + i) * ldb + k8, ktail), av, s[i]);
        }
      }
    }
    const __m256 t01 = _mm256_hadd_ps(s[0], s[1]), t23 = _mm256_hadd_ps(s[2], s[3]);
    const __m256 t45 = _mm256_hadd_ps(s[4], s[5]), t67 = _mm256_hadd_ps(s[6], s[7]);
    const __m256 u0 = _mm256_hadd_ps(t01, t23), u1 = _mm256_hadd_ps(t45, t67);
    const __m256 sum =
        _mm256_add_ps(_mm256_permute2f128_ps(u0, u1, 0x20), _mm256_permute2f128_ps(u0, u1, 0x31));
    update_c8(c + j0 * inc_c, inc_c, cols, sum, va, vb, mode);
  }
}

// One thread's share C[0:m, 0:n] of a product with m == 1 or n <= kRowPathMaxN. A column of C
// is a row of C^T = op(B)^T op(A)^T.
void row_block(bool ta, bool tb, int64_t m, int64_t n, int64_t K, float alpha, const float* A,
               int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  if (K == 0 || alpha == 0.0f) {
    scale_c(m, n, beta, C, ldc);
  } else if (m == 1) {
    gemm_row(tb, n, K, alpha, A, ta ? lda : 1, B, ldb, beta, C, 1);
  } else {  // column j: a = op(B)[:, j]; op(A)^T is stored [M, K] (B^T-like) unless ta
    for (int64_t j = 0; j < n; ++j) {
      gemm_row(!ta, m, K, alpha, tb ? B + j * ldb : B + j, tb ? 1 : ldb, A, lda, beta, C + j, ldc);
    }
  }
}

}  // namespace

void gemm_block(bool ta, bool tb, int64_t m, int64_t n, int64_t K, float alpha, const float* A,
                int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  packed_block<Isa>(ta, tb, m, n, K, alpha, A, lda, B, ldb, beta, C, ldc);
}

Split split_panels() {
  return {Isa::kMR, Isa::kNR};
}

bool takes_row_path(int64_t M, int64_t N) {
  return M == 1 || N <= kRowPathMaxN;
}

void gemm_row_block(bool ta, bool tb, int64_t m, int64_t n, int64_t K, float alpha, const float* A,
                    int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  row_block(ta, tb, m, n, K, alpha, A, lda, B, ldb, beta, C, ldc);
}

}  // namespace vlmhrl::model::gemm_detail

#endif
