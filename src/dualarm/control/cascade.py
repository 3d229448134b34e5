"""The hierarchical QP's cascade of levels in one compiled call.

:meth:`Assembler._solve_cascade <dualarm.control.qp.Assembler>` solves level ``k`` of the
strict hierarchy exactly (damping ``1e-9`` times the level's smallest weight), measures its
weighted residual ``r`` and, when the level is blocked, solves it again with the damping
``mu = mu_b min(1, (r / 0.01)^2)`` (the schedule of :mod:`dualarm.control.qp`); the levels
above stay exact through equality rows. In Python each level is four to six calls and one
``daqp.solve`` (about 6 us of wrapper each); :func:`cascade` runs the whole loop, the
shortcuts (the Cholesky minimiser, the range-space equality solve) and DAQP's C solver
(:mod:`dualarm.control.daqp_native`) in one numba call.

It calls the same functions as the Python cascade on the same arrays, in the same order,
and DAQP with the same problem and settings, so its solution is the Python cascade's to the
bit (``tests/test_cascade.py``). Where the compiled DAQP call is not available
(:func:`dualarm.control.daqp_native.quadprog` returns 0) the Python cascade runs.

As for :mod:`dualarm.control.fused`: numba checks a cached :func:`cascade` against this file
only, and it contains the code of the functions it calls (:mod:`dualarm.control.qp`,
:mod:`dualarm.control.linalg`, :mod:`dualarm.control.daqp_native`); after editing one of
those in a source checkout, remove the ``__pycache__`` folders.
"""

from __future__ import annotations

from numba import njit

from dualarm.control.daqp_native import solve as daqp_solve
from dualarm.control.linalg import cholesky_solve, copy_into, equality_solve
from dualarm.control.qp_kernels import (
    DAQP_FOUND,
    LOWER_LEVEL_FAILED,
    block_residual,
    count_active,
    level_qp,
    stack_level,
)

__all__ = ["cascade"]

_F1, _F2, _F3 = DAQP_FOUND


@njit(cache=True, nogil=True)
def _level(li, has_prev, mu, A, v, wl, br, R0, n, wmin, zero, R, r, H, c, G, h, k,  # type: ignore[no-untyped-def]  # pragma: no cover
           lower, upper, L, Y, S, xc, xprev, Ain, bu, bl, sense, fn, addr, prob_i32,
           prob_u64, res_i32, a_ptr, xd, lam, xout):
    """Level ``li`` with the damping ``mu`` into ``xout``: ``(active bounds, DAQP flag)``.

    The active-bound count is -1 when DAQP finds no solution (its flag is returned). The
    steps of :meth:`Assembler._level <dualarm.control.qp.Assembler>`.
    """
    nv = H.shape[0]
    r0 = br[li]
    level_qp(A, v, wl, r0, br[li + 1], R0, n, mu * wmin[li], zero, R, r, H, c)
    ne = r0 if has_prev else 0
    if k == 0 and ne == 0 and cholesky_solve(H, c, lower, upper, L, xc):
        copy_into(xout, xc)
        return 0, 1
    if k == 0 and has_prev and equality_solve(H, c, A, ne, lower, upper, xprev, L, Y, S, xc):
        copy_into(xout, xc)
        return 0, 1
    m = k + ne
    stack_level(G, h, k, A, ne, xprev, lower, upper, Ain[:m], bu[:nv + m], bl[:nv + m],
                sense[:nv + m])
    flag = daqp_solve(fn, addr, prob_i32, prob_u64, res_i32, m, a_ptr)
    if flag != _F1 and flag != _F2 and flag != _F3:
        return -1, flag
    copy_into(xout, xd)
    return count_active(lam, n), flag


@njit(cache=True, nogil=True)
def cascade(n_levels, exact, r_blocked, ldamp, A, v, wl, br, R0, n, wmin, zero, R, r, H, c,  # type: ignore[no-untyped-def]  # pragma: no cover
            G, h, k, lower, upper, L, Y, S, xc, xs, Ain, bu, bl, sense, fn, addr, prob_i32,
            prob_u64, res_i32, a_ptr, xd, lam):
    """The cascade over ``n_levels`` levels; the solution in ``xs[0]``.

    Returns ``(status, active bounds, flag)``: status 1, or :data:`LOWER_LEVEL_FAILED` when a
    lower level failed (the levels above are solved), or -1 when the first level failed;
    ``flag``: DAQP's flag of the last solve it could not make (0: none). ``exact``: the exact
    solve's damping scale; ``r_blocked``: the residual of full damping; ``ldamp``, ``wmin``:
    per level; ``xs``: ``(3, n_var)`` scratch (accepted, exact, damped). The steps of
    ``Assembler._solve_cascade``.
    """
    status = 1
    n_active = 0
    has_prev = False
    failed = 0  # the flag of the last solve DAQP could not make
    xp, xe, xm = xs[0], xs[1], xs[2]
    for li in range(n_levels):
        na, flag = _level(li, has_prev, exact, A, v, wl, br, R0, n, wmin, zero, R, r, H, c, G,
                          h, k, lower, upper, L, Y, S, xc, xp, Ain, bu, bl, sense, fn, addr,
                          prob_i32, prob_u64, res_i32, a_ptr, xd, lam, xe)
        if na >= 0:
            res = block_residual(A, v, wl, xe, br[li], br[li + 1])
            q = res / r_blocked
            mu = ldamp[li] * min(1.0, q * q)
            if mu > exact * 10.0:
                nd, fd = _level(li, has_prev, mu, A, v, wl, br, R0, n, wmin, zero, R, r, H, c,
                                G, h, k, lower, upper, L, Y, S, xc, xp, Ain, bu, bl, sense, fn,
                                addr, prob_i32, prob_u64, res_i32, a_ptr, xd, lam, xm)
                if nd >= 0:
                    copy_into(xe, xm)
                    na = nd
                else:
                    failed = fd
        else:
            failed = flag
        if na < 0:
            if not has_prev:
                return -1, 0, failed
            status = LOWER_LEVEL_FAILED
            break
        copy_into(xp, xe)
        n_active = na
        has_prev = True
    return status, n_active, failed
