// The three-level blocking shared by the SIMD kernel sets (docs/engine.md): B is packed in
// kc x nc blocks of Isa::kNR-column panels, A in mc x kc blocks of Isa::kMR-row panels, and a
// register-tile micro-kernel runs over the panels. The K blocking depends on K only and every
// C element is accumulated in the same order in any tile, so results are bitwise identical
// for any thread count.
//
// An Isa supplies kMR, kNR, kKC, kMC, kNC, kDirectBMaxM, kDirectBMaxFloats, a Tail (what a
// kernel needs to mask a partial tile of `cols` columns) made by tail(cols), the packing
// pack_a_block / pack_b_block, and run(rows, direct, ...), the micro-kernel of `rows` rows
// (direct: reading B [K,N] in place instead of a packed panel).
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>

#include "vlmhrl/model/arena.h"

namespace vlmhrl::model::gemm_detail {

// The calling thread's packing buffers (grow-only).
struct PackBuffers {
  FloatBuffer a, b;
  float* get_a(size_t n) {
    if (a.size() < n) a = FloatBuffer(n);
    return a.data();
  }
  float* get_b(size_t n) {
    if (b.size() < n) b = FloatBuffer(n);
    return b.data();
  }
};

inline PackBuffers& pack_buffers() {
  thread_local PackBuffers b;
  return b;
}

// dst[0:width] = src[0:n], then zeros: one k of a partial panel.
inline void copy_padded(float* dst, const float* src, int64_t n, int64_t width) {
  for (int64_t i = 0; i < n; ++i) dst[i] = src[i];
  for (int64_t i = n; i < width; ++i) dst[i] = 0.0f;
}

// C = beta C for a product with nothing to add (K == 0 or alpha == 0).
inline void scale_c(int64_t m, int64_t n, float beta, float* C, int64_t ldc) {
  for (int64_t i = 0; i < m; ++i) {
    float* c = C + i * ldc;
    for (int64_t j = 0; j < n; ++j) c[j] = beta == 0.0f ? 0.0f : beta * c[j];
  }
}

template <class Isa>
void packed_block(bool ta, bool tb, int64_t m, int64_t n, int64_t K, float alpha, const float* A,
                  int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  constexpr int64_t MR = Isa::kMR, NR = Isa::kNR, MC = Isa::kMC, NC = Isa::kNC;
  if (K == 0 || alpha == 0.0f) {
    scale_c(m, n, beta, C, ldc);
    return;
  }
  // K blocking from K alone: nkb equal blocks of at most kKC.
  const int64_t nkb = (K + Isa::kKC - 1) / Isa::kKC;
  const int64_t kc_max = (K + nkb - 1) / nkb;
  PackBuffers& buf = pack_buffers();
  float* bp = buf.get_b(static_cast<size_t>(kc_max * ((std::min(n, NC) + NR - 1) / NR * NR)));
  float* ap = buf.get_a(static_cast<size_t>(kc_max * ((std::min(m, MC) + MR - 1) / MR * MR)));
  if (m <= MC) {
    // All rows fit one packed A block: pack each B panel right before its use, so it goes
    // from the source straight into L1 (no round trip of a large packed B block via L3).
    for (int64_t pc = 0; pc < K; pc += kc_max) {
      const int64_t kc = std::min(kc_max, K - pc);
      const int mode = pc > 0 ? 1 : (beta == 0.0f ? 0 : (beta == 1.0f ? 1 : 2));
      Isa::pack_a_block(ta, A, lda, 0, m, pc, kc, ap);
      for (int64_t jr = 0; jr < n; jr += NR) {
        const int64_t cols = std::min(NR, n - jr);
        const typename Isa::Tail tail = Isa::tail(cols);
        const bool direct =
            !tb && m <= Isa::kDirectBMaxM && K * ldb <= Isa::kDirectBMaxFloats && cols == NR;
        if (!direct) Isa::pack_b_block(tb, B, ldb, pc, kc, jr, cols, bp);
        const float* b = direct ? B + pc * ldb + jr : bp;
        for (int64_t ir = 0; ir < m; ir += MR) {
          const int64_t rows = std::min(MR, m - ir);
          Isa::run(rows, direct, kc, ap + ir * kc, b, ldb, C + ir * ldc + jr, ldc, tail, alpha,
                   mode, beta);
        }
      }
    }
    return;
  }
  for (int64_t jc = 0; jc < n; jc += NC) {
    const int64_t nc = std::min(NC, n - jc);
    for (int64_t pc = 0; pc < K; pc += kc_max) {
      const int64_t kc = std::min(kc_max, K - pc);
      Isa::pack_b_block(tb, B, ldb, pc, kc, jc, nc, bp);
      const int mode = pc > 0 ? 1 : (beta == 0.0f ? 0 : (beta == 1.0f ? 1 : 2));
      for (int64_t ic = 0; ic < m; ic += MC) {
        const int64_t mc = std::min(MC, m - ic);
        Isa::pack_a_block(ta, A, lda, ic, mc, pc, kc, ap);
        for (int64_t jr = 0; jr < nc; jr += NR) {
          const int64_t cols = std::min(NR, nc - jr);
          const typename Isa::Tail tail = Isa::tail(cols);
          for (int64_t ir = 0; ir < mc; ir += MR) {
            const int64_t rows = std::min(MR, mc - ir);
            Isa::run(rows, false, kc, ap + ir * kc, bp + jr * kc, NR, C + (ic + ir) * ldc + jc + jr,
                     ldc, tail, alpha, mode, beta);
          }
        }
      }
    }
  }
}

}  // namespace vlmhrl::model::gemm_detail
