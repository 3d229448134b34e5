"""Small compiled dense solvers of the joint-velocity QP (Cholesky, range-space method).

Used by :mod:`dualarm.control.qp` (the assembler's shortcuts) and the null-space posture
task; the test oracle ``tests/fused_qp.py`` calls the same ones.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def copy_into(dst, src):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``dst[i] = src[i]`` for every entry of ``src`` (an array or a tuple; ``dst`` as long).

    Element by element: numba's slice assignment ``dst[:] = src`` compiles a broadcasting
    check whose error message (string formatting) took 2.3 s of the cascade's 8 s of
    compilation.
    """
    for i in range(len(src)):
        dst[i] = src[i]


@njit(cache=True, nogil=True)
def cholesky(H, L, n, rtol):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``H[:n, :n] = L L^T`` into the lower triangle of ``L[:n, :n]`` (``L is H``: in place).

    Pivot test: with ``rtol > 0`` pivot ``j`` must exceed ``rtol (1 + H_jj)`` (relative, for
    a matrix of unknown scale such as a Schur complement); with ``rtol = 0`` it must exceed
    ``1e-300`` (absolute). ``False`` if some pivot fails its test (a NaN pivot always does).
    In place, ``H_jj`` is still the input's diagonal when pivot ``j`` is tested (it is
    overwritten just after), so both modes read the same numbers either way.
    """
    for j in range(n):
        s = H[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        tiny = rtol * (1.0 + H[j, j]) if rtol > 0.0 else 1e-300
        if not s > tiny:  # also catches NaN
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = H[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    return True


@njit(cache=True, nogil=True)
def forward_solve(L, n, v):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``v[:n] <- L^-1 v[:n]`` in place, ``L[:n, :n]`` lower triangular (forward substitution)."""
    for i in range(n):
        t = v[i]
        for k in range(i):
            t -= L[i, k] * v[k]
        v[i] = t / L[i, i]


@njit(cache=True, nogil=True)
def backward_solve(L, n, v):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``v[:n] <- L^-T v[:n]`` in place, ``L[:n, :n]`` lower triangular (back substitution)."""
    for i in range(n - 1, -1, -1):
        t = v[i]
        for k in range(i + 1, n):
            t -= L[k, i] * v[k]
        v[i] = t / L[i, i]


@njit(cache=True, nogil=True)
def cholesky_solve(H, c, lower, upper, L, x):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Solve ``H x = -c`` by Cholesky (``L`` scratch); ``True`` iff the box holds ``x``.

    For a strictly convex QP whose only constraints are the box, a feasible unconstrained
    minimiser is the optimum. ``False`` (``x`` unspecified) if ``H`` is not numerically
    positive definite or not finite.
    """
    n = H.shape[0]
    if not cholesky(H, L, n, 0.0):
        return False
    for i in range(n):
        x[i] = -c[i]
    forward_solve(L, n, x)  # x = -L^-T L^-1 c
    backward_solve(L, n, x)
    for i in range(n):
        if not lower[i] <= x[i] <= upper[i]:
            return False
    return True


@njit(cache=True, nogil=True)
def equality_solve(H, c, E, m, lower, upper, xp, L, Y, S, x):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``min 1/2 x^T H x + c^T x`` s.t. ``E[:m] x = E[:m] xp``; ``True`` iff the box holds x.

    Range-space method: ``H = L L^T``, ``Y = L^-1 E^T``, ``z = L^-1 c``, the Schur
    complement ``S = Y^T Y`` (Cholesky, in place), ``S lam = -(e + Y^T z)``,
    ``x = -L^-T (z + Y lam)``. The scratch ``Y`` (at least ``m x n``) holds ``Y^T`` by
    rows: ``Y[r, :n] = L^-1 E[r]``, each a contiguous right-hand side of
    :func:`forward_solve`. For a strictly convex QP whose only other constraints are the
    box, a feasible equality-constrained minimiser is the optimum. ``False`` if ``H`` or
    ``S`` is not numerically positive definite (e.g. dependent rows) or ``x`` leaves the box.
    """
    n = H.shape[0]
    if not cholesky(H, L, n, 0.0):  # H = L L^T
        return False
    for r in range(m):  # Y[r] = L^-1 E[r] (row r of Y^T = L^-1 E^T)
        y = Y[r]
        for i in range(n):
            y[i] = E[r, i]
        forward_solve(L, n, y)
    for i in range(n):  # z = L^-1 c, kept in x
        x[i] = c[i]
    forward_solve(L, n, x)
    lam = np.empty(m)
    for r in range(m):  # rhs = -(e + Y^T z), e = E xp
        t = 0.0
        for i in range(n):
            t += E[r, i] * xp[i] + Y[r, i] * x[i]
        lam[r] = -t
    for a in range(m):  # S = Y^T Y = C C^T, in place (lower)
        for b in range(a + 1):
            t = 0.0
            for i in range(n):
                t += Y[a, i] * Y[b, i]
            S[a, b] = t
    if not cholesky(S, S, m, 1e-12):  # pivots relative to S's scale
        return False
    forward_solve(S, m, lam)  # S lam = rhs
    backward_solve(S, m, lam)
    for i in range(n):  # w = z + Y lam
        t = x[i]
        for r in range(m):
            t += Y[r, i] * lam[r]
        x[i] = -t
    backward_solve(L, n, x)  # x = L^-T w
    for i in range(n):
        if not lower[i] <= x[i] <= upper[i]:
            return False
    return True
