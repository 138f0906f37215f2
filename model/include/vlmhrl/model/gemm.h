// The engine's matrix product, row-major, BLAS-like:
//   C[M,N] = alpha * op(A)[M,K] * op(B)[K,N] + beta * C
// op(A) = A ([M,K], row stride lda) or A^T (A stored [K,M], row stride lda); likewise B.
// Threaded over the pool (threads.h); each element of C is computed in the same order
// whatever the thread count. beta == 0 overwrites C without reading it.
#pragma once

#include <cstdint>

namespace vlmhrl::model {

void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
          int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc);

}  // namespace vlmhrl::model
