// The AVX-512 kernel set (VLMHRL_NATIVE builds on AVX-512 hosts): a 12x32 register tile
// (24 zmm accumulators) over panels of 12 rows of A and 32 columns of B, run by the shared
// blocking (blocking.h).
#include "isa.h"

#if defined(__AVX512F__)

#include <immintrin.h>

#include <algorithm>
#include <cstdint>

#include "blocking.h"

namespace vlmhrl::model::gemm_detail {

namespace {

constexpr int64_t kMR = 12;    // rows per A panel / micro-tile
constexpr int64_t kNR = 32;    // columns per B panel / micro-tile (two zmm)
constexpr int64_t kKC = 256;   // most k per block: a B panel (kc x 32) stays in L1
constexpr int64_t kMC = 384;   // rows per packed A block (L2)
constexpr int64_t kNC = 3072;  // columns per packed B block

// In-place transpose of a 16x16 tile held in 16 registers: afterwards r[i] holds column i.
inline void transpose16(__m512 r[16]) {
  __m512 t[16];
  for (int i = 0; i < 8; ++i) {
    t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  for (int i = 0; i < 4; ++i) {
    r[4 * i + 0] = _mm512_shuffle_ps(t[4 * i + 0], t[4 * i + 2], _MM_SHUFFLE(1, 0, 1, 0));
    r[4 * i + 1] = _mm512_shuffle_ps(t[4 * i + 0], t[4 * i + 2], _MM_SHUFFLE(3, 2, 3, 2));
    r[4 * i + 2] = _mm512_shuffle_ps(t[4 * i + 1], t[4 * i + 3], _MM_SHUFFLE(1, 0, 1, 0));
    r[4 * i + 3] = _mm512_shuffle_ps(t[4 * i + 1], t[4 * i + 3], _MM_SHUFFLE(3, 2, 3, 2));
  }
  for (int i = 0; i < 4; ++i) {
    t[i] = _mm512_shuffle_f32x4(r[i], r[i + 4], 0x88);
    t[i + 4] = _mm512_shuffle_f32x4(r[i], r[i + 4], 0xdd);
    t[i + 8] = _mm512_shuffle_f32x4(r[i + 8], r[i + 12], 0x88);
    t[i + 12] = _mm512_shuffle_f32x4(r[i + 8], r[i + 12], 0xdd);
  }
  for (int i = 0; i < 4; ++i) {
    r[i] = _mm512_shuffle_f32x4(t[i], t[i + 8], 0x88);
    r[i + 4] = _mm512_shuffle_f32x4(t[i + 4], t[i + 12], 0x88);
    r[i + 8] = _mm512_shuffle_f32x4(t[i], t[i + 8], 0xdd);
    r[i + 12] = _mm512_shuffle_f32x4(t[i + 4], t[i + 12], 0xdd);
  }
}

// Packs op(A)[i0:i0+mc, k0:k0+kc] into panels of kMR rows: panel p holds, for each k, the kMR
// values of rows p*kMR.. (zero beyond mc). Only values move, so the products are the same
// bits however the packing is done.
void pack_a(bool ta, const float* A, int64_t lda, int64_t i0, int64_t mc, int64_t k0, int64_t kc,
            float* dst) {
  constexpr __mmask16 kPanelLanes = (1u << kMR) - 1;
  for (int64_t p = 0; p < mc; p += kMR) {
    const int64_t rows = std::min(kMR, mc - p);
    float* d = dst + p * kc;
    if (ta) {  // A stored [K, M]: the kMR values of one k are contiguous, one masked move
      const __mmask16 take = static_cast<__mmask16>((1u << rows) - 1);  // zero past the panel
      for (int64_t k = 0; k < kc; ++k) {
        const float* s = A + (k0 + k) * lda + i0 + p;
        _mm512_mask_storeu_ps(d + k * kMR, kPanelLanes, _mm512_maskz_loadu_ps(take, s));
      }
      continue;
    }
    // A stored [M, K]: 16 k of the panel's rows at a time, transposed in registers (rows past
    // the panel's end are zero lanes), each k's kMR lanes stored with a mask.
    int64_t k = 0;
    for (; k + 16 <= kc; k += 16) {
      __m512 r[16];
      for (int64_t c = 0; c < 16; ++c) {
        r[c] = c < rows ? _mm512_loadu_ps(A + (i0 + p + c) * lda + k0 + k) : _mm512_setzero_ps();
      }
      transpose16(r);
      for (int kk = 0; kk < 16; ++kk) _mm512_mask_storeu_ps(d + (k + kk) * kMR, kPanelLanes, r[kk]);
    }
    for (int64_t r = 0; r < rows; ++r) {
      const float* s = A + (i0 + p + r) * lda + k0;
      for (int64_t kk = k; kk < kc; ++kk) d[kk * kMR + r] = s[kk];
    }
    for (int64_t r = rows; r < kMR; ++r) {
      for (int64_t kk = k; kk < kc; ++kk) d[kk * kMR + r] = 0.0f;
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
          _mm512_store_ps(d + k * kNR, _mm512_loadu_ps(s));
          _mm512_store_ps(d + k * kNR + 16, _mm512_loadu_ps(s + 16));
        }
      } else {
        for (int64_t k = 0; k < kc; ++k) {
          const float* s = B + (k0 + k) * ldb + j0 + q;
          float* o = d + k * kNR;
          copy_padded(o, s, cols, kNR);
        }
      }
    } else if (cols == kNR) {
      // B stored [N, K]: transpose 16x16 tiles in registers (16 rows, 16 k at a time).
      int64_t k = 0;
      for (; k + 16 <= kc; k += 16) {
        for (int64_t h = 0; h < 2; ++h) {
          __m512 r[16];
          const float* s = B + (j0 + q + 16 * h) * ldb + k0 + k;
          for (int c = 0; c < 16; ++c) r[c] = _mm512_loadu_ps(s + c * ldb);
          transpose16(r);
          for (int kk = 0; kk < 16; ++kk) _mm512_store_ps(d + (k + kk) * kNR + 16 * h, r[kk]);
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

// C[R rows, 32 cols (mask)] (op)= alpha * Apanel * Bpanel, R <= kMR.
// beta_mode: 0 overwrite, 1 accumulate, 2 C = beta C + alpha acc. kDirect: b is B itself
// (stored [K,N], k-th row at b + k * ldbk, 32 columns), not a packed panel; the arithmetic is
// the same.
template <int R, bool kDirect>
void micro_kernel(int64_t kc, const float* __restrict a, const float* __restrict b, int64_t ldbk,
                  float* c, int64_t ldc, __mmask16 m0, __mmask16 m1, float alpha, int beta_mode,
                  float beta) {
  __m512 acc0[R], acc1[R];
#pragma GCC unroll 12
  for (int r = 0; r < R; ++r) {  // the C tile is read or written after the k loop
    _mm_prefetch(reinterpret_cast<const char*>(c + r * ldc), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(c + r * ldc + 16), _MM_HINT_T0);
    acc0[r] = _mm512_setzero_ps();
    acc1[r] = _mm512_setzero_ps();
  }
#pragma GCC unroll 2
  for (int64_t k = 0; k < kc; ++k) {
    const __m512 b0 = kDirect ? _mm512_loadu_ps(b + k * ldbk) : _mm512_load_ps(b + k * kNR);
    const __m512 b1 =
        kDirect ? _mm512_loadu_ps(b + k * ldbk + 16) : _mm512_load_ps(b + k * kNR + 16);
    const float* ak = a + k * kMR;
#pragma GCC unroll 12
    for (int r = 0; r < R; ++r) {
      const __m512 av = _mm512_set1_ps(ak[r]);
      acc0[r] = _mm512_fmadd_ps(av, b0, acc0[r]);
      acc1[r] = _mm512_fmadd_ps(av, b1, acc1[r]);
    }
  }
  const __m512 va = _mm512_set1_ps(alpha);
  const __m512 vb = _mm512_set1_ps(beta);
#pragma GCC unroll 12
  for (int r = 0; r < R; ++r) {
    float* cr = c + r * ldc;
    __m512 x0 = _mm512_mul_ps(acc0[r], va), x1 = _mm512_mul_ps(acc1[r], va);
    if (beta_mode == 1) {
      x0 = _mm512_add_ps(x0, _mm512_maskz_loadu_ps(m0, cr));
      x1 = _mm512_add_ps(x1, _mm512_maskz_loadu_ps(m1, cr + 16));
    } else if (beta_mode == 2) {
      x0 = _mm512_fmadd_ps(_mm512_maskz_loadu_ps(m0, cr), vb, x0);
      x1 = _mm512_fmadd_ps(_mm512_maskz_loadu_ps(m1, cr + 16), vb, x1);
    }
    _mm512_mask_storeu_ps(cr, m0, x0);
    _mm512_mask_storeu_ps(cr + 16, m1, x1);
  }
}

using Kernel = void (*)(int64_t, const float*, const float*, int64_t, float*, int64_t, __mmask16,
                        __mmask16, float, int, float);

constexpr Kernel kKernels[kMR + 1] = {nullptr,
                                      micro_kernel<1, false>,
                                      micro_kernel<2, false>,
                                      micro_kernel<3, false>,
                                      micro_kernel<4, false>,
                                      micro_kernel<5, false>,
                                      micro_kernel<6, false>,
                                      micro_kernel<7, false>,
                                      micro_kernel<8, false>,
                                      micro_kernel<9, false>,
                                      micro_kernel<10, false>,
                                      micro_kernel<11, false>,
                                      micro_kernel<12, false>};
constexpr Kernel kDirectKernels[kMR + 1] = {nullptr,
                                            micro_kernel<1, true>,
                                            micro_kernel<2, true>,
                                            micro_kernel<3, true>,
                                            micro_kernel<4, true>,
                                            micro_kernel<5, true>,
                                            micro_kernel<6, true>,
                                            micro_kernel<7, true>,
                                            micro_kernel<8, true>,
                                            micro_kernel<9, true>,
                                            micro_kernel<10, true>,
                                            micro_kernel<11, true>,
                                            micro_kernel<12, true>};

// Products with few rows (a few new tokens through the LM on a cached proposal) read a B
// [K,N] that lies in L2 in place, as on AVX2 below: each B panel serves at most two row
// panels, so packing it costs more than the products (the packing was 13% of a served
// proposal's CPU in a profile of vlmhrl-server under vlmhrl-bench-serve).
constexpr int64_t kDirectBMaxM = 2 * kMR;
constexpr int64_t kDirectBMaxFloats = int64_t{1} << 17;  // 512 KiB

struct Isa {
  static constexpr int64_t kMR = ::vlmhrl::model::gemm_detail::kMR,
                           kNR = ::vlmhrl::model::gemm_detail::kNR;
  static constexpr int64_t kKC = ::vlmhrl::model::gemm_detail::kKC,
                           kMC = ::vlmhrl::model::gemm_detail::kMC,
                           kNC = ::vlmhrl::model::gemm_detail::kNC;
  static constexpr int64_t kDirectBMaxM = ::vlmhrl::model::gemm_detail::kDirectBMaxM;
  static constexpr int64_t kDirectBMaxFloats = ::vlmhrl::model::gemm_detail::kDirectBMaxFloats;
  struct Tail {
    __mmask16 m0, m1;  // the two zmm halves of a 32-column tile
  };
  static Tail tail(int64_t cols) {
    return {
        static_cast<__mmask16>(cols >= 16 ? 0xFFFF : (1u << cols) - 1),
        static_cast<__mmask16>(cols >= 32 ? 0xFFFF : (cols <= 16 ? 0 : (1u << (cols - 16)) - 1))};
  }
  static void pack_a_block(bool ta, const float* A, int64_t lda, int64_t i0, int64_t mc, int64_t k0,
                           int64_t kc, float* dst) {
    pack_a(ta, A, lda, i0, mc, k0, kc, dst);
  }
  static void pack_b_block(bool tb, const float* B, int64_t ldb, int64_t k0, int64_t kc, int64_t j0,
                           int64_t nc, float* dst) {
    pack_b(tb, B, ldb, k0, kc, j0, nc, dst);
  }
  static void run(int64_t rows, bool direct, int64_t kc, const float* a, const float* b,
                  int64_t ldb, float* c, int64_t ldc, Tail t, float alpha, int mode, float beta) {
    (direct ? kDirectKernels : kKernels)[rows](kc, a, b, ldb, c, ldc, t.m0, t.m1, alpha, mode,
                                               beta);
  }
};

}  // namespace

void gemm_block(bool ta, bool tb, int64_t m, int64_t n, int64_t K, float alpha, const float* A,
                int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  packed_block<Isa>(ta, tb, m, n, K, alpha, A, lda, B, ldb, beta, C, ldc);
}

Split split_panels() {
  return {Isa::kMR, Isa::kNR};
}

}  // namespace vlmhrl::model::gemm_detail

#endif
