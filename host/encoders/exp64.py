"""exp(x) in float64 by a fixed sequence of operations, the same in numpy and in C.

The thermoreceptor's tuning curve needs exp, and a trial must give the same spikes on every
machine. numpy's exp may differ in the last bit between CPUs and builds (its SIMD paths);
this one is plain multiplies and adds, which IEEE 754 rounds the same everywhere. It is
accurate to about one unit in the last place of a float64, far below the float32 rounding
the currents get:

    k = rint(x / ln 2)                              (round half to even)
    r = (x - k LN2_HI) - k LN2_LO                   |r| <= ln 2 / 2; k LN2_HI is exact
    p = sum over j = 0..13 of r^j / j!              Horner's rule, from j = 13 down
    exp(x) = p 2^k                                  exact (2^k is a normal number)

with x < -700 giving 0 (exp(-700) is 1e-304), x > 709 giving inf, and NaN staying NaN.
"""

from fractions import Fraction
from math import factorial

import numpy as np

INV_LN2 = 1.4426950408889634  # 1 / ln 2, rounded to float64
LN2_HI = 0.6931471803691238  # ln 2 to 32 bits: k LN2_HI is exact for |k| < 2^20
LN2_LO = 1.9082149292705877e-10  # ln 2 - LN2_HI
LOW, HIGH = -700.0, 709.0  # 0 below LOW, inf above HIGH
DEGREE = 13
COEFFICIENTS = tuple(float(Fraction(1, factorial(j))) for j in range(DEGREE + 1))  # 1 / j!


def exp64(x):
    """exp of a float64 array (or scalar) by the operations of the module docstring."""
    x = np.asarray(x, dtype=np.float64)
    inside = np.clip(x, LOW, HIGH)
    with np.errstate(invalid="ignore"):
        k = np.rint(inside * INV_LN2)
        r = (inside - k * LN2_HI) - k * LN2_LO
        p = np.full_like(r, COEFFICIENTS[DEGREE])
        for c in COEFFICIENTS[DEGREE - 1 :: -1]:
            p = p * r + c
        y = np.ldexp(p, np.where(np.isnan(k), 0, k).astype(np.int64))
    y = np.where(x < LOW, 0.0, np.where(x > HIGH, np.inf, y))
    return np.where(np.isnan(x), x, y)
