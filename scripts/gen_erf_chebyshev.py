#!/usr/bin/env python3
"""Prints the Chebyshev coefficients of erf on [0, 4] that model/src/ops/transcendental.h
evaluates (Clenshaw's recurrence in u = x / 2 - 1). Interpolation at M Chebyshev nodes of
the first kind is within a few units of the last coefficient of the best polynomial of the
same degree; the printed tail says how far the truncation is from erf.
  scripts/gen_erf_chebyshev.py [DEGREE]   (default 22)"""
import math
import sys

DEGREE = int(sys.argv[1]) if len(sys.argv) > 1 else 22
LO, HI, M = 0.0, 4.0, 256

nodes = [math.cos(math.pi * (k + 0.5) / M) for k in range(M)]
values = [math.erf(LO + (HI - LO) * (u + 1.0) / 2.0) for u in nodes]
coef = [2.0 / M * sum(v * math.cos(math.pi * j * (k + 0.5) / M) for k, v in enumerate(values))
        for j in range(DEGREE + 8)]
coef[0] /= 2.0  # the recurrence below adds c0 once, not half of 2 c0

print(f"// erf on [{LO:g}, {HI:g}], degree {DEGREE}; first dropped terms: " +
      ", ".join(f"{abs(c):.1e}" for c in coef[DEGREE + 1:DEGREE + 4]))
print(f"constexpr float kErfChebyshev[{DEGREE + 1}] = {{")
for j in range(DEGREE + 1):
    print(f"    {coef[j]:.9e}f,")
print("};")
