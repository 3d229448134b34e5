"""The compiled kernels of the QP's assembly and of its cascade's levels.

Shared by :mod:`dualarm.control.qp` (the assembler, which re-exports them) and
:mod:`dualarm.control.cascade` (the cascade in one compiled call), so that neither imports
the other's module for them.
"""

from __future__ import annotations

import math

from numba import njit

DAQP_FOUND = (1, 2, 3)
"""DAQP exit flags that mean a solution was found: 1 optimal, 2 soft optimal, 3 (hierarchy) no
degrees of freedom left for the remaining levels (the levels above are solved)."""
LOWER_LEVEL_FAILED = 3
"""Status of a hierarchical solve whose lower level could not be solved (the levels above are):
not a failure, but recorded."""


@njit(cache=True, nogil=True)
def accumulate(A, v, w, m, dw, dv, R, r, H, c):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``H = sum_i w_i a_i a_i^T + diag(dw) + R``, ``c = -sum_i w_i v_i a_i - dv + r``.

    Rows ``a_i = A[i]`` for ``i < m``; ``dw``/``dv``: the joint tasks' weights and weighted
    targets, per variable and already summed (``dw = sum_j w_j``, ``dv = sum_j w_j v_j``).
    """
    # row by row over the whole square (fixed-length contiguous inner loops, which
    # vectorise: 2.5x faster than entry by entry at 14 variables), then the upper triangle
    # mirrored; each entry sums its terms in the order of the rows, as an entry-by-entry
    # sum does, so the result is the same to the bit
    nv = H.shape[0]
    for i in range(nv):
        for j in range(nv):
            H[i, j] = R[i, j]
        c[i] = r[i] - dv[i]
    for k in range(m):
        wk = w[k]
        wv = wk * v[k]
        for i in range(nv):
            ai = wk * A[k, i]
            for j in range(nv):
                H[i, j] += ai * A[k, j]
            c[i] -= wv * A[k, i]
    for i in range(nv):
        for j in range(i + 1, nv):
            H[j, i] = H[i, j]
        H[i, i] += dw[i]


@njit(cache=True, nogil=True)
def level_qp(A, v, w, r0, r1, R0, n, mu_w, zero, R, r, H, c):  # type: ignore[no-untyped-def]  # pragma: no cover
    """One cascade level's ``H`` and ``c`` (in place).

    ``R = R0 + mu_w I_n`` (the damping on the first ``n`` variables, ``qdot``), then
    :func:`accumulate` of rows ``r0:r1`` of ``A``, ``v``, ``w``.

    The same operations in the same order as ``R = R0.copy(); R[d, d] += mu_w`` followed by
    :func:`accumulate` in numpy (the same bits), in one call: the numpy fancy-index update
    alone cost 6-8 us a level.
    """
    nv = R.shape[0]
    for i in range(nv):
        for j in range(nv):
            R[i, j] = R0[i, j]
    for d in range(n):
        R[d, d] += mu_w
    accumulate(A[r0:r1], v[r0:r1], w[r0:r1], r1 - r0, zero, zero, R, r, H, c)


@njit(cache=True, nogil=True)
def count_active(lam, n):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Nonzero multipliers among the first ``n`` (the joints' bounds at their limit)."""
    k = 0
    for i in range(n):
        if lam[i] != 0.0:
            k += 1
    return k


@njit(cache=True, nogil=True)
def stack_rows(G, h, k, lower, upper, Ain, bu, bl, sense):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The bounds and the rows ``G[:k] x <= h[:k]`` into DAQP's arrays (in place).

    Bounds ``lower, upper`` (``nv``) first: the start of :func:`stack_level` and
    :func:`stack_weighted`.
    """
    nv = lower.shape[0]
    for j in range(nv):
        bu[j] = upper[j]
        bl[j] = lower[j]
        sense[j] = 0
    for i in range(k):
        for j in range(nv):
            Ain[i, j] = G[i, j]
        bu[nv + i] = h[i]
        bl[nv + i] = -1e30
        sense[nv + i] = 0


@njit(cache=True, nogil=True)
def stack_level(G, h, k, A, ne, x, lower, upper, Ain, bu, bl, sense):  # type: ignore[no-untyped-def]  # pragma: no cover
    """One cascade level's constraints into DAQP's arrays (in place).

    Bounds ``lower, upper`` (``nv``), inequality rows ``G[:k] x <= h[:k]``, and equalities
    ``A[:ne] y = A[:ne] x`` (the achieved task values of the levels above, ``x`` their
    solution).
    """
    stack_rows(G, h, k, lower, upper, Ain, bu, bl, sense)
    nv = lower.shape[0]
    for i in range(ne):
        s = 0.0
        for j in range(nv):
            a = A[i, j]
            Ain[k + i, j] = a
            s += a * x[j]
        bu[nv + k + i] = s
        bl[nv + k + i] = s
        sense[nv + k + i] = 5


@njit(cache=True, nogil=True)
def block_residual(A, v, w, x, r0, r1):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Weighted residual ``sqrt(sum_i w_i (A_i x - v_i)^2)`` over rows ``r0:r1``."""
    s = 0.0
    for i in range(r0, r1):
        e = -v[i]
        for j in range(x.shape[0]):
            e += A[i, j] * x[j]
        s += w[i] * e * e
    return math.sqrt(s)


@njit(cache=True, nogil=True)
def stack_weighted(G, h, k, A, v, hard, lower, upper, Ain, bu, bl, sense):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The weighted QP's constraints into DAQP's arrays (in place); returns their row count.

    Bounds ``lower, upper`` (``nv``), then the rows ``G[:k] x <= h[:k]``, then the hard tasks'
    rows as equalities ``A[hard] x = v[hard]``: what ``np.concatenate`` makes of them in
    :meth:`Assembler.solve_assembled <dualarm.control.qp.Assembler.solve_assembled>`.
    """
    stack_rows(G, h, k, lower, upper, Ain, bu, bl, sense)
    nv = lower.shape[0]
    ne = hard.shape[0]
    for e in range(ne):
        r = hard[e]
        for j in range(nv):
            Ain[k + e, j] = A[r, j]
        bu[nv + k + e] = v[r]
        bl[nv + k + e] = v[r]
        sense[nv + k + e] = 5
    return k + ne
