// The matrix product over Eigen (single-threaded per call), split across the pool along the
// larger of M and N. Eigen's cache blocking over K is chosen from the full K and the panel
// sizes, so a given C element is computed the same way for a fixed thread count.
#include "vlmhrl/model/gemm.h"

#include <Eigen/Core>
#include <algorithm>
#include <stdexcept>

#include "vlmhrl/model/threads.h"

namespace vlmhrl::model {

namespace {

using Stride = Eigen::OuterStride<>;
using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ColMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor>;
using CMapR = Eigen::Map<const RowMat, 0, Stride>;
using CMapC = Eigen::Map<const ColMat, 0, Stride>;
using MapR = Eigen::Map<RowMat, 0, Stride>;

// C block [m, n] = alpha op(A) op(B) + beta C, one thread.
void gemm_block(bool ta, bool tb, int64_t m, int64_t n, int64_t k, float alpha, const float* A,
                int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  MapR c(C, m, n, Stride(ldc));
  if (beta == 0.0f) {
    c.setZero();
  } else if (beta != 1.0f) {
    c *= beta;
  }
  if (k == 0 || alpha == 0.0f) return;
  // A row-major [m,k] with stride lda; A^T: A stored [k,m] row-major = [m,k] col-major.
  if (!ta && !tb) {
    c.noalias() += alpha * (CMapR(A, m, k, Stride(lda)) * CMapR(B, k, n, Stride(ldb)));
  } else if (!ta && tb) {
    c.noalias() += alpha * (CMapR(A, m, k, Stride(lda)) * CMapC(B, k, n, Stride(ldb)));
  } else if (ta && !tb) {
    c.noalias() += alpha * (CMapC(A, m, k, Stride(lda)) * CMapR(B, k, n, Stride(ldb)));
  } else {
    c.noalias() += alpha * (CMapC(A, m, k, Stride(lda)) * CMapC(B, k, n, Stride(ldb)));
  }
}

}  // namespace

void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
          int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  if (M < 0 || N < 0 || K < 0) throw std::invalid_argument("gemm: negative size");
  if (M == 0 || N == 0) return;
  const double flops = 2.0 * static_cast<double>(M) * N * K;
  const int threads = flops < 2e5 ? 1 : num_threads();
  if (threads <= 1) {
    gemm_block(trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
    return;
  }
  // Split along N in multiples of 16 columns when N is wide enough, else along M.
  if (N >= 32 * threads || N >= M) {
    const int64_t blocks = (N + 15) / 16;
    parallel_for(blocks, 1, [&](int64_t b0, int64_t b1) {
      const int64_t n0 = b0 * 16, n1 = std::min(N, b1 * 16);
      const float* Bp = trans_b ? B + n0 * ldb : B + n0;
      gemm_block(trans_a, trans_b, M, n1 - n0, K, alpha, A, lda, Bp, ldb, beta, C + n0, ldc);
    });
  } else {
    const int64_t blocks = (M + 7) / 8;
    parallel_for(blocks, 1, [&](int64_t b0, int64_t b1) {
      const int64_t m0 = b0 * 8, m1 = std::min(M, b1 * 8);
      const float* Ap = trans_a ? A + m0 : A + m0 * lda;
      gemm_block(trans_a, trans_b, m1 - m0, N, K, alpha, Ap, lda, B, ldb, beta, C + m0 * ldc, ldc);
    });
  }
}

}  // namespace vlmhrl::model
