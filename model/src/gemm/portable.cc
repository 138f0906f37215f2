// The portable kernel set (neither AVX-512 nor AVX2 + FMA): Eigen's product.
#include "isa.h"

#if !defined(__AVX512F__) && !(defined(__AVX2__) && defined(__FMA__))

#include <Eigen/Core>

namespace vlmhrl::model::gemm_detail {

namespace {
using Stride = Eigen::OuterStride<>;
using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ColMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor>;
using CMapR = Eigen::Map<const RowMat, 0, Stride>;
using CMapC = Eigen::Map<const ColMat, 0, Stride>;
using MapR = Eigen::Map<RowMat, 0, Stride>;
}  // namespace

void gemm_block(bool ta, bool tb, int64_t m, int64_t n, int64_t k, float alpha, const float* A,
                int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  MapR c(C, m, n, Stride(ldc));
  if (beta == 0.0f) {
    c.setZero();
  } else if (beta != 1.0f) {
    c *= beta;
  }
  if (k == 0 || alpha == 0.0f) return;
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

Split split_panels() {
  return {8, 16};
}

}  // namespace vlmhrl::model::gemm_detail

#endif
