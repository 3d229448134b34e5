"""Call-free elementary functions of the compiled core: ``exp(-x)`` and ``log(1 + u)``.

The barrier laws need ``sigmoid(z) = 1 / (1 + exp(-z))`` at every stage and
``log(1 + exp(-|z|))`` in their Lyapunov term. A call into the C library cannot be
vectorised, so a loop over many scenarios containing one runs one lane at a time. These
versions are plain arithmetic (no calls, no table), which LLVM vectorises across lanes; the
many-lane kernel (:mod:`dualarm.core.lanes`) uses them, the one-scenario kernel keeps the C
library's, which is faster one value at a time.

* :func:`exp_neg`: ``exp(-x) = 2^-n exp(-r)`` with ``x = n ln 2 + r``, ``|r| <= ln 2 / 2``
  (Cody-Waite: ``ln 2`` split in two parts), ``exp(-r)`` by its Taylor polynomial of degree 13
  (truncation below 5e-18 relative; Estrin's scheme) and ``2^-n`` as an exact product of the powers
  ``2^-(2^i)`` selected by the bits of ``n``. Within 2 ulp of the correctly rounded value in the
  normal range; ``exp(-x) = 0`` beyond ``x = 745.2``.
* :func:`log1p_unit`: ``log(1 + u) = 2 atanh(s)``, ``|s| = |u / (2 + u)| <= 1/3`` for
  ``-1/2 <= u <= 1``, by its odd series to ``s^37`` (truncation below 1e-19 relative).
"""

from __future__ import annotations

import numpy as np

from dualarm.core.jit import jit

_LN2_HI = 6.93147180369123816490e-01  # ln 2 to 32 bits: n * _LN2_HI is exact for n < 2^20
_LN2_LO = 1.90821492927058770002e-10  # ln 2 - _LN2_HI
_INV_LN2 = 1.44269504088896338700e00
_X_MAX = 746.0  # exp(-746) underflows to 0
_TWO_M1024 = 2.0**-1024  # subnormal, exact


@jit(inline="always")
def exp_neg(x):  # type: ignore[no-untyped-def]
    """``exp(-x)`` for ``x >= 0`` (``+inf`` gives 0, NaN gives NaN), without library calls.

    Straight-line code (no inner loop, no integer conversion), so that a loop over lanes
    that calls it stays innermost and vectorisable; the polynomial by Estrin's scheme and the
    bits of ``n`` each straight from ``n``, so that one call is a short dependency chain too.
    """
    xx = _X_MAX if x > _X_MAX else x  # NaN stays NaN (the comparison is false)
    n = np.floor(xx * _INV_LN2 + 0.5)
    r = (xx - n * _LN2_HI) - n * _LN2_LO
    # exp(-r) = sum_k (-r)^k / k!, k <= 13 (Estrin: pairs, then powers y^2, y^4, y^8)
    y = -r
    y2 = y * y
    y4 = y2 * y2
    y8 = y4 * y4
    e0 = 1.0 + 1.0 * y
    e2 = 0.5 + 0.16666666666666666 * y
    e4 = 0.041666666666666664 + 0.008333333333333333 * y
    e6 = 0.001388888888888889 + 0.0001984126984126984 * y
    e8 = 2.48015873015873e-05 + 2.7557319223985893e-06 * y
    e10 = 2.755731922398589e-07 + 2.505210838544172e-08 * y
    e12 = 2.08767569878681e-09 + 1.6059043836821613e-10 * y
    f0 = e0 + e2 * y2
    f4 = e4 + e6 * y2
    f8 = e8 + e10 * y2
    f12 = e12
    p = (f0 + f4 * y4) + (f8 + f12 * y4) * y8
    # 2^-n for 0 <= n <= 1077: the product of 2^-(2^i) over the set bits i of n (exact in
    # any order: every partial product is >= the whole); bit i = floor(n/2^i) - 2 floor(n/2^(i+1))
    m = n if n == n else 0.0  # NaN: any scale will do
    b0 = np.floor(m * 1.0) - 2.0 * np.floor(m * 0.5)
    b1 = np.floor(m * 0.5) - 2.0 * np.floor(m * 0.25)
    b2 = np.floor(m * 0.25) - 2.0 * np.floor(m * 0.125)
    b3 = np.floor(m * 0.125) - 2.0 * np.floor(m * 0.0625)
    b4 = np.floor(m * 0.0625) - 2.0 * np.floor(m * 0.03125)
    b5 = np.floor(m * 0.03125) - 2.0 * np.floor(m * 0.015625)
    b6 = np.floor(m * 0.015625) - 2.0 * np.floor(m * 0.0078125)
    b7 = np.floor(m * 0.0078125) - 2.0 * np.floor(m * 0.00390625)
    b8 = np.floor(m * 0.00390625) - 2.0 * np.floor(m * 0.001953125)
    b9 = np.floor(m * 0.001953125) - 2.0 * np.floor(m * 0.0009765625)
    b10 = np.floor(m * 0.0009765625) - 2.0 * np.floor(m * 0.00048828125)
    s0 = 0.5 if b0 > 0.5 else 1.0
    s1 = 0.25 if b1 > 0.5 else 1.0
    s2 = 0.0625 if b2 > 0.5 else 1.0
    s3 = 0.00390625 if b3 > 0.5 else 1.0
    s4 = 1.52587890625e-05 if b4 > 0.5 else 1.0
    s5 = 2.3283064365386963e-10 if b5 > 0.5 else 1.0
    s6 = 5.421010862427522e-20 if b6 > 0.5 else 1.0
    s7 = 2.938735877055719e-39 if b7 > 0.5 else 1.0
    s8 = 8.636168555094445e-78 if b8 > 0.5 else 1.0
    s9 = 7.458340731200207e-155 if b9 > 0.5 else 1.0
    s10 = _TWO_M1024 if b10 > 0.5 else 1.0
    scale = ((s0 * s1) * (s2 * s3)) * ((s4 * s5) * (s6 * s7)) * ((s8 * s9) * s10)
    return p * scale


@jit(inline="always")
def log1p_unit(u):  # type: ignore[no-untyped-def]
    """``log(1 + u)`` for ``-1/2 <= u <= 1``, without library calls: ``2 atanh(u / (2 + u))``.

    ``2 s sum_k s^(2k) / (2k + 1)``, k <= 17, by Estrin's scheme in ``w = s^2``.
    """
    s = u / (2.0 + u)
    w = s * s
    w2 = w * w
    w4 = w2 * w2
    w8 = w4 * w4
    w16 = w8 * w8
    g0 = 1.0 + 0.3333333333333333 * w
    g2 = 0.2 + 0.14285714285714285 * w
    g4 = 0.1111111111111111 + 0.09090909090909091 * w
    g6 = 0.07692307692307693 + 0.06666666666666667 * w
    g8 = 0.058823529411764705 + 0.05263157894736842 * w
    g10 = 0.047619047619047616 + 0.043478260869565216 * w
    g12 = 0.04 + 0.037037037037037035 * w
    g14 = 0.034482758620689655 + 0.03225806451612903 * w
    g16 = 0.030303030303030304 + 0.02857142857142857 * w
    h0 = g0 + g2 * w2
    h4 = g4 + g6 * w2
    h8 = g8 + g10 * w2
    h12 = g12 + g14 * w2
    p = ((h0 + h4 * w4) + (h8 + h12 * w4) * w8) + g16 * w16
    return 2.0 * s * p
