"""Call-free elementary functions of the compiled core: ``exp(-x)`` and ``log(1 + u)``.

The barrier laws need ``sigmoid(z) = 1 / (1 + exp(-z))`` at every stage and
``log(1 + exp(-|z|))`` in their Lyapunov term. A call into the C library cannot be
vectorised, so a loop over many scenarios containing one runs one lane at a time. These
versions are plain arithmetic (no calls, no table), which LLVM vectorises across lanes; the
many-lane kernel (:mod:`dualarm.core.lanes`) uses them, the one-scenario kernel keeps the C
library's, which is faster one value at a time.

* :func:`exp_neg`: ``exp(-x) = 2^-n exp(-r)`` with ``x = n ln 2 + r``, ``|r| <= ln 2 / 2``
  (Cody-Waite: ``ln 2`` split in two parts), ``exp(-r)`` by its Taylor polynomial of degree 13
  (truncation below 5e-18 relative; Estrin's scheme) and ``2^-n`` as the exact product of two
  normal powers of two, each written straight into the exponent bits of a float (a bit cast,
  which vectorises; ``2^-n`` alone is subnormal beyond ``n = 1022``). Within 2 ulp of the
  correctly rounded value in the normal range, within 2 of the spacing of subnormal results;
  ``exp(-x) = 0`` from ``x = 744.79`` (the C library's from 745.13: the results in between
  are the smallest subnormal, 5e-324).
* :func:`log1p_unit`: ``log(1 + u) = 2 atanh(s)``, ``|s| = |u / (2 + u)| <= 1/3`` for
  ``-1/2 <= u <= 1``, by its odd series to ``s^37`` (truncation below 1e-19 relative).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from dualarm.core.jit import jit

_LN2_HI = 6.93147180369123816490e-01  # ln 2 to 32 bits: n * _LN2_HI is exact for n < 2^20
_LN2_LO = 1.90821492927058770002e-10  # ln 2 - _LN2_HI
_INV_LN2 = 1.44269504088896338700e00
_X_MAX = 746.0  # exp(-746) underflows to 0


@intrinsic
def fma(typingctx, a, b, c):  # type: ignore[no-untyped-def]
    """``a b + c`` with one rounding (``llvm.fma``: one instruction on processors with FMA).

    Written out where it is used, so every compiled copy of the code (scalar or vector,
    compiled in the process or loaded from numba's cache) rounds the same way; letting LLVM
    fuse products and sums itself (fast-math ``contract``) did not: code compiled in a
    process and the same code loaded from the cache gave results 1 ulp apart.
    """
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.fma(*args)
    return sig, codegen


@intrinsic
def _f64_of_bits(typingctx, bits):  # type: ignore[no-untyped-def]
    """The float64 whose IEEE-754 bit pattern is the int64 ``bits`` (a bit cast)."""
    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


@jit(inline="always")
def exp_neg(x):  # type: ignore[no-untyped-def]
    """``exp(-x)`` for ``x >= 0`` (``+inf`` gives 0, NaN gives NaN), without library calls.

    Straight-line code (no inner loop, no library call), so that a loop over lanes that calls
    it stays innermost and vectorisable; the polynomial by Estrin's scheme, so that one call
    is a short dependency chain too. ``2^-n`` costs a conversion, two shifts and two bit
    casts (it was a product of eleven powers selected by the bits of ``n``, extracted with
    22 floors: a fifth of the lane kernel's arithmetic).
    """
    xx = _X_MAX if x > _X_MAX else x  # NaN stays NaN (the comparison is false)
    n = np.floor(xx * _INV_LN2 + 0.5)
    r = (xx - n * _LN2_HI) - n * _LN2_LO
    # exp(-r) = sum_k (-r)^k / k!, k <= 13 (Estrin: pairs, then powers y^2, y^4, y^8)
    y = -r
    y2 = y * y
    y4 = y2 * y2
    y8 = y4 * y4
    e0 = 1.0 + y
    e2 = fma(0.16666666666666666, y, 0.5)
    e4 = fma(0.008333333333333333, y, 0.041666666666666664)
    e6 = fma(0.0001984126984126984, y, 0.001388888888888889)
    e8 = fma(2.7557319223985893e-06, y, 2.48015873015873e-05)
    e10 = fma(2.505210838544172e-08, y, 2.755731922398589e-07)
    e12 = fma(1.6059043836821613e-10, y, 2.08767569878681e-09)
    f0 = fma(e2, y2, e0)
    f4 = fma(e6, y2, e4)
    f8 = fma(e10, y2, e8)
    f12 = e12
    p = fma(fma(f12, y4, f8), y8, fma(f4, y4, f0))
    # 2^-n for 0 <= n <= 1077 as the exact product 2^-h 2^-(n - h), h = floor(n / 2) (both
    # normal numbers), each built from its exponent bits
    m = n if n == n else 0.0  # NaN: any scale will do
    k = np.int64(m)
    h = k >> 1
    scale = _f64_of_bits((1023 - h) << 52) * _f64_of_bits((1023 - (k - h)) << 52)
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
    g0 = fma(0.3333333333333333, w, 1.0)
    g2 = fma(0.14285714285714285, w, 0.2)
    g4 = fma(0.09090909090909091, w, 0.1111111111111111)
    g6 = fma(0.06666666666666667, w, 0.07692307692307693)
    g8 = fma(0.05263157894736842, w, 0.058823529411764705)
    g10 = fma(0.043478260869565216, w, 0.047619047619047616)
    g12 = fma(0.037037037037037035, w, 0.04)
    g14 = fma(0.03225806451612903, w, 0.034482758620689655)
    g16 = fma(0.02857142857142857, w, 0.030303030303030304)
    h0 = fma(g2, w2, g0)
    h4 = fma(g6, w2, g4)
    h8 = fma(g10, w2, g8)
    h12 = fma(g14, w2, g12)
    p = fma(g16, w16, fma(fma(h12, w4, h8), w8, fma(h4, w4, h0)))
    return 2.0 * s * p
