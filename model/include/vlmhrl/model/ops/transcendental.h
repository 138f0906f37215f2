// Transcendental functions written so that the compiler vectorizes the loops calling them
// (branch-free arithmetic and selects, no std::fmin, std::fma), for the activations whose libm
// calls dominated a forward. Every element gets the same bits whatever its position in a vector,
// its thread or the host's vector width: the arithmetic is the same sequence of IEEE operations
// (std::fma is one rounding on every x86-64-v3 host), so thread determinism holds.
// Accuracy against double precision (tests/model/transcendental_test.cc): erf and tanh
// within 2.5e-7 absolute (worst found 2.3e-7 and 1.2e-7), exp within 2 ulp (1 found).
// A NaN argument gives NaN.
#pragma once

#include <bit>
#include <cmath>
#include <cstdint>

namespace vlmhrl::model::fastmath {

// e^y for y in [-87, 88]: y = n ln2 + r with |r| <= ln2 / 2, e^r by its Taylor polynomial
// of degree 7 (truncation below 6e-9 relative), 2^n put into the exponent bits.
inline float exp(float y) {
  constexpr float kLog2e = 1.44269504f;
  constexpr float kLn2Hi = 0.693145752f;  // ln2 split so that n * kLn2Hi is exact
  constexpr float kLn2Lo = 1.42860677e-6f;
  constexpr float kRound = 12582912.0f;  // 1.5 * 2^23: adding it rounds to an integer
  y = y < -87.0f ? -87.0f : (y > 88.0f ? 88.0f : y);
  const float n = std::fma(y, kLog2e, kRound) - kRound;
  float r = std::fma(-n, kLn2Hi, y);
  r = std::fma(-n, kLn2Lo, r);
  float p = 1.0f / 5040.0f;
  p = std::fma(p, r, 1.0f / 720.0f);
  p = std::fma(p, r, 1.0f / 120.0f);
  p = std::fma(p, r, 1.0f / 24.0f);
  p = std::fma(p, r, 1.0f / 6.0f);
  p = std::fma(p, r, 0.5f);
  p = std::fma(p, r, 1.0f);
  p = std::fma(p, r, 1.0f);
  const std::int32_t bits = (static_cast<std::int32_t>(n) + 127) << 23;
  return p * std::bit_cast<float>(bits);
}

// tanh x = 1 - 2 / (e^(2|x|) + 1) with x's sign; |x| >= 9 gives +-1 (as in float).
inline float tanh(float x) {
  const float a = std::fabs(x) > 9.0f ? 9.0f : std::fabs(x);  // NaN stays NaN
  return std::copysign(1.0f - 2.0f / (fastmath::exp(2.0f * a) + 1.0f), x);
}

// Chebyshev coefficients of erf on [0, 4], degree 20 (scripts/gen_erf_chebyshev.py 20; the
// first dropped terms are 5.0e-10, 1.7e-10, 7.0e-11).
constexpr float kErfChebyshev[21] = {
    7.721829758e-01f,  3.963414764e-01f,  -2.561704268e-01f, 1.137026636e-01f,  -2.434002767e-02f,
    -7.727253652e-03f, 8.681788707e-03f,  -2.832392780e-03f, -2.097939273e-04f, 5.371537204e-04f,
    -1.710148764e-04f, -1.622768666e-05f, 2.810177463e-05f,  -6.482128814e-06f, -1.515573039e-06f,
    1.140805873e-06f,  -1.241266237e-07f, -8.770060613e-08f, 3.200576569e-08f,  1.356661143e-09f,
    -3.154470685e-09f,
};

// erf x: Clenshaw's recurrence for the series above in u = |x| / 2 - 1, with x's sign;
// |x| >= 4 gives +-1 (erf 4 = 1 - 1.5e-8 rounds to 1 in float).
inline float erf(float x) {
  const float u = (std::fabs(x) > 4.0f ? 4.0f : std::fabs(x)) * 0.5f - 1.0f;  // NaN stays NaN
  const float u2 = 2.0f * u;
  float b1 = 0.0f, b2 = 0.0f;
#pragma GCC unroll 32
  for (int k = 20; k >= 1; --k) {
    const float b0 = std::fma(u2, b1, kErfChebyshev[k] - b2);
    b2 = b1;
    b1 = b0;
  }
  return std::copysign(std::fma(u, b1, kErfChebyshev[0] - b2), x);
}

}  // namespace vlmhrl::model::fastmath
