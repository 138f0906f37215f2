// The engine's matrix product (model/include/vlmhrl/model/gemm.h): argument checks and the
// split across threads. The products themselves are the kernel set's (isa.h): with AVX-512
// (VLMHRL_NATIVE builds on these machines) our packed GEMM with a 12x32 register tile, with
// AVX2 + FMA (the portable x86-64-v3 build, Zen 2) the same blocking with a 6x16 tile, with
// neither Eigen's product.
//
// Threads split the larger of M and N at panel boundaries and work independently. The K
// blocking depends on K only, and every C element is accumulated in the same order in any
// tile, so results are bitwise identical for any thread count.
#include <algorithm>
#include <cstdint>
#include <stdexcept>

#include "isa.h"
#include "vlmhrl/model/gemm.h"
#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

using gemm_detail::gemm_block;
using gemm_detail::Split;
using gemm_detail::split_panels;

void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
          int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  if (M < 0 || N < 0 || K < 0) throw std::invalid_argument("gemm: negative size");
  if (M == 0 || N == 0) return;
  const double flops = 2.0 * static_cast<double>(M) * N * K;
  const int threads = flops < 4e5 ? 1 : num_threads();
#if defined(VLMHRL_GEMM_ROW_PATH)
  using gemm_detail::gemm_row_block;
  if (gemm_detail::takes_row_path(M, N)) {  // split N (M == 1) or M at multiples of 8
    if (threads <= 1) {
      gemm_row_block(trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
    } else if (M == 1) {
      parallel_for((N + 7) / 8, 1, [&](int64_t b0, int64_t b1) {
        const int64_t n0 = b0 * 8, n1 = std::min(N, b1 * 8);
        const float* Bp = trans_b ? B + n0 * ldb : B + n0;
        gemm_row_block(trans_a, trans_b, 1, n1 - n0, K, alpha, A, lda, Bp, ldb, beta, C + n0, ldc);
      });
    } else {
      parallel_for((M + 7) / 8, 1, [&](int64_t b0, int64_t b1) {
        const int64_t m0 = b0 * 8, m1 = std::min(M, b1 * 8);
        const float* Ap = trans_a ? A + m0 : A + m0 * lda;
        gemm_row_block(trans_a, trans_b, m1 - m0, N, K, alpha, Ap, lda, B, ldb, beta, C + m0 * ldc,
                       ldc);
      });
    }
    return;
  }
#endif
  if (threads <= 1) {
    gemm_block(trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
    return;
  }
  // Split whichever of M, N has more panels, at panel boundaries.
  const Split s = split_panels();
  const int64_t npan = (N + s.n - 1) / s.n, mpan = (M + s.m - 1) / s.m;
  if (npan >= mpan || mpan < threads) {
    parallel_for(npan, 1, [&](int64_t b0, int64_t b1) {
      const int64_t n0 = b0 * s.n, n1 = std::min(N, b1 * s.n);
      const float* Bp = trans_b ? B + n0 * ldb : B + n0;
      gemm_block(trans_a, trans_b, M, n1 - n0, K, alpha, A, lda, Bp, ldb, beta, C + n0, ldc);
    });
  } else {
    parallel_for(mpan, 1, [&](int64_t b0, int64_t b1) {
      const int64_t m0 = b0 * s.m, m1 = std::min(M, b1 * s.m);
      const float* Ap = trans_a ? A + m0 : A + m0 * lda;
      gemm_block(trans_a, trans_b, m1 - m0, N, K, alpha, Ap, lda, B, ldb, beta, C + m0 * ldc, ldc);
    });
  }
}

}  // namespace vlmhrl::model
