"""Call-free elementary functions of the compiled core: ``exp(-x)`` and ``log(1 + u)``.

The barrier laws need ``sigmoid(z) = 1 / (1 + exp(-z))`` at every stage and
``log(1 + exp(-|z|))`` in their Lyapunov term. A call into the C library cannot be
vectorised, so a loop over many scenarios containing one runs one lane at a time. These
versions are plain arithmetic (no calls, no table), which LLVM vectorises across lanes, and
both the one-scenario and the many-lane kernels use them, so both give bit-identical results.

* :func:`exp_neg`: ``exp(-x) = 2^-n exp(-r)`` with ``x = n ln 2 + r``, ``|r| <= ln 2 / 2``
  (Cody-Waite: ``ln 2`` split in two parts), ``exp(-r)`` by its Taylor polynomial of degree 13
  (truncation below 5e-18 relative) and ``2^-n`` as an exact product of the powers
  ``2^-(2^i)`` selected by the bits of ``n``. Accuracy within 2 ulp of the C library for the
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
    that calls it stays innermost and vectorisable.
    """
    xx = _X_MAX if x > _X_MAX else x  # NaN stays NaN (the comparison is false)
    n = np.floor(xx * _INV_LN2 + 0.5)
    r = (xx - n * _LN2_HI) - n * _LN2_LO
    # exp(-r) = sum (-r)^k / k!, k <= 13, by Horner
    y = -r
    p = 1.0 / 6227020800.0
    p = p * y + 1.0 / 479001600.0
    p = p * y + 1.0 / 39916800.0
    p = p * y + 1.0 / 3628800.0
    p = p * y + 1.0 / 362880.0
    p = p * y + 1.0 / 40320.0
    p = p * y + 1.0 / 5040.0
    p = p * y + 1.0 / 720.0
    p = p * y + 1.0 / 120.0
    p = p * y + 1.0 / 24.0
    p = p * y + 1.0 / 6.0
    p = p * y + 0.5
    p = p * y + 1.0
    p = p * y + 1.0
    # 2^-n for 0 <= n <= 1077: the product of 2^-(2^i) over the set bits i of n (exact)
    m = n if n == n else 0.0  # NaN: any scale will do
    h = np.floor(0.5 * m)
    f0 = 0.5 if m - 2.0 * h > 0.5 else 1.0
    m = h
    h = np.floor(0.5 * m)
    f1 = 0.25 if m - 2.0 * h > 0.5 else 1.0
    m = h
    h = np.floor(0.5 * m)
    f2 = 0.0625 if m - 2.0 * h > 0.5 else 1.0
    m = h
    h = np.floor(0.5 * m)
    f3 = 0.00390625 if m - 2.0 * h > 0.5 else 1.0
    m = h
    h = np.floor(0.5 * m)
    f4 = 1.52587890625e-05 if m - 2.0 * h > 0.5 else 1.0
    m = h
    h = np.floor(0.5 * m)
    f5 = 2.3283064365386963e-10 if m - 2.0 * h > 0.5 else 1.0
    m = h
    h = np.floor(0.5 * m)
    f6 = 5.421010862427522e-20 if m - 2.0 * h > 0.5 else 1.0
    m = h
    h = np.floor(0.5 * m)
    f7 = 2.938735877055719e-39 if m - 2.0 * h > 0.5 else 1.0
    m = h
    h = np.floor(0.5 * m)
    f8 = 8.636168555094445e-78 if m - 2.0 * h > 0.5 else 1.0
    m = h
    h = np.floor(0.5 * m)
    f9 = 7.458340731200207e-155 if m - 2.0 * h > 0.5 else 1.0
    m = h
    h = np.floor(0.5 * m)
    f10 = _TWO_M1024 if m - 2.0 * h > 0.5 else 1.0
    m = h
    scale = f0 * f1 * f2 * f3 * f4 * f5 * f6 * f7 * f8 * f9 * f10
    return p * scale


@jit(inline="always")
def log1p_unit(u):  # type: ignore[no-untyped-def]
    """``log(1 + u)`` for ``-1/2 <= u <= 1``, without library calls: ``2 atanh(u / (2 + u))``."""
    s = u / (2.0 + u)
    s2 = s * s
    p = 1.0 / 37.0
    p = p * s2 + 1.0 / 35.0
    p = p * s2 + 1.0 / 33.0
    p = p * s2 + 1.0 / 31.0
    p = p * s2 + 1.0 / 29.0
    p = p * s2 + 1.0 / 27.0
    p = p * s2 + 1.0 / 25.0
    p = p * s2 + 1.0 / 23.0
    p = p * s2 + 1.0 / 21.0
    p = p * s2 + 1.0 / 19.0
    p = p * s2 + 1.0 / 17.0
    p = p * s2 + 1.0 / 15.0
    p = p * s2 + 1.0 / 13.0
    p = p * s2 + 1.0 / 11.0
    p = p * s2 + 1.0 / 9.0
    p = p * s2 + 1.0 / 7.0
    p = p * s2 + 1.0 / 5.0
    p = p * s2 + 1.0 / 3.0
    p = p * s2 + 1.0 / 1.0
    return 2.0 * s * p
