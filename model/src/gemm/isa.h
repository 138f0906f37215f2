// What the matrix product's driver (driver.cc) needs from the one kernel set a build compiles:
// avx512.cc (AVX-512), avx2.cc (AVX2 + FMA) or portable.cc (neither: Eigen). Each file
// compiles to nothing unless its instruction set is the build's.
#pragma once

#include <cstdint>

namespace vlmhrl::model::gemm_detail {

// One thread's share C[0:m, 0:n] of C = alpha op(A) op(B) + beta C, with A, B and C already
// offset to the share.
void gemm_block(bool ta, bool tb, int64_t m, int64_t n, int64_t K, float alpha, const float* A,
                int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc);

#if !defined(__AVX512F__) && defined(__AVX2__) && defined(__FMA__)
// The AVX2 set (avx2.cc) runs some products unpacked (one row of C, or a few columns), chosen
// from the whole product's M and N so that every thread count takes the same path;
// gemm_row_block is their share, split at multiples of 8 rows or columns.
#define VLMHRL_GEMM_ROW_PATH 1
bool takes_row_path(int64_t M, int64_t N);
void gemm_row_block(bool ta, bool tb, int64_t m, int64_t n, int64_t K, float alpha, const float* A,
                    int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc);
#endif

// The panel sizes at which threads split M and N.
struct Split {
  int64_t m, n;
};
Split split_panels();

}  // namespace vlmhrl::model::gemm_detail
