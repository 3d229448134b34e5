"""Posture in the null space of the cooperative tasks (on by default in the weighted QP).

:class:`NullSpacePostureTask` asks for ``N qdot ~ N k (q_t - q)`` (rad/s), ``N`` the damped
null-space projector of the relative and absolute rows ``A = [J_r; J_a]``. Since
``(J_r, J_a)`` is an invertible linear map of the two tool Jacobians ``(J1, J2)``
(``J_r = J2 - J1``, ``J_a = [(J1_v + J2_v)/2; J1_w + M (J2_w - J1_w)]``) and each tool
Jacobian acts on its own arm's joints only, the null space of ``A`` is that of
``diag(J1, J2)``::

    N = diag(N_1, N_2),   N_i = I - J_i^T (J_i J_i^T + mu I)^-1 J_i = mu (J_i^T J_i + mu I)^-1

with ``J_i`` tool ``i``'s 6 x n_i Jacobian on its arm's ``n_i`` joints (world frame; the
arm's columns of ``J_r``, up to sign) and ``mu`` in the units of ``J_i J_i^T`` (m^2 for the
translation rows). Along a right singular vector of ``J_i`` with singular value ``sigma``,
``N_i`` has the eigenvalue ``mu / (sigma^2 + mu)``: 1 on the arm's self-motion, about 0 on
the task directions, and close to 1 on a direction in which the arm is singular to within
``sqrt(mu)``. The cost ``1/2 w |N (qdot - k (q_t - q))|^2`` therefore acts on the
redundancy of the pair only: unlike :class:`~dualarm.control.tasks.PostureTask` (``N = I``)
it does not pull the cooperative tasks off their targets.

Why it is on by default (``IKConfig.null_posture_weight = 1e-4``): at the boundary of the
workspace (an arm stretched, its elbow straight) the elbow's folding direction is singular;
the weighted QP alone prefers neither fold, and an arm that folds the wrong way (a Panda's
joint 4 towards its limit -0.07 rad) stays in a local minimum at that limit. The pull toward
``q_t`` along the singular direction picks the fold of the nominal configuration
(docs/guide/reliability.md, faults).

The weight, 1e-4 (100 x the QP's damping): measured on 12 excursions (2 m in x, y, z, -x,
-y and diagonally, 2 s and 4 s, then 5 s back on the demo target), without the task 11 stay
0.19-0.23 m off; with it (1e-4 as 1e-3) all decay at the nominal rate, 10 mm reached
3.9-4.9 s after the return (the one 1.27 m return: 14 mm after 5 s). The fault-free demo
controller's final ``|e_p|`` is unchanged (7.51e-4 against 7.50e-4 m at 5 s; a
:class:`~dualarm.control.tasks.PostureTask` of weight 1e-3 leaves 2.9e-3 m). Where joints
sit at their limits the projector no longer spans what the free joints leave, and the task
then costs some task error: on the unreachable far goal (``far_goal_experiment``) 1e-3
doubles the final error (25 -> 51 mm), 1e-4 leaves it at 25 mm.

In the weighted QP the task fills its rows and adds ``w N`` (block diagonal) to the Hessian
and ``-w N k (q_t - q)`` to the gradient in one compiled call
(:meth:`NullSpacePostureTask.add_weighted`): the cost
``1/2 w (qdot - k (q_t - q))^T N (qdot - k (q_t - q))``, the rows' least squares
``1/2 w |N (qdot - k (q_t - q))|^2`` for an exact projector (``N^2 = N``; the damped ``N``
has its eigenvalues in ``(0, 1]``, so the cost is convex). A dense sum over its 14 rows would
cost more than the projector.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from dualarm.control.linalg import cholesky, forward_solve
from dualarm.control.tasks.base import Task, TickContext, check_weight
from dualarm.errors import InvalidInputError
from dualarm.rotations import Array


@njit(cache=True, nogil=True)
def _arm_block(J_r, lo, hi, mu, gain, q_t, q, N, v, W):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Block ``lo:hi`` of ``N`` and ``v`` (one arm); ``W`` (``(6 + hi - lo) x 6``) is scratch.

    ``G = J_i J_i^T + mu I = L L^T`` (:func:`~dualarm.control.linalg.cholesky`, lower
    triangle of ``W[:6]``), ``Y = L^-1 J_i`` (:func:`~dualarm.control.linalg.forward_solve`;
    row ``6 + c`` of ``W`` holds column ``c`` of ``Y``, one contiguous right-hand side per
    joint), then ``N_i = I - J_i^T G^-1 J_i = I - Y^T Y`` and ``v_i = k N_i (q_t - q)``.
    ``False`` if ``G`` is not numerically positive definite (pivot <= 1e-300 or NaN).
    """
    na = hi - lo
    for i in range(6):  # G = J_i J_i^T + mu I (lower triangle) in W[:6]
        for j in range(i + 1):
            s = 0.0
            for k in range(lo, hi):
                s += J_r[i, k] * J_r[j, k]
            W[i, j] = s
        W[i, i] += mu
    if not cholesky(W, W, 6, 0.0):  # G = L L^T in place; absolute pivot test (catches NaN)
        return False
    for c in range(na):  # Y = L^-1 J_i, by rows of W[6:]: J_i^T G^-1 J_i = Y^T Y
        y = W[6 + c]
        for i in range(6):
            y[i] = J_r[i, lo + c]
        forward_solve(W, 6, y)
    for i in range(na):
        for j in range(i, na):
            s = 0.0
            for k in range(6):
                s += W[6 + i, k] * W[6 + j, k]
            e = (1.0 if i == j else 0.0) - s
            N[lo + i, lo + j] = e
            N[lo + j, lo + i] = e
    for i in range(lo, hi):
        s = 0.0
        for j in range(lo, hi):
            s += N[i, j] * (q_t[j] - q[j])
        v[i] = gain * s
    return True


SETUP_HEAD = 7
"""Layout of the setup vector ``S`` of :func:`null_rows`: ``[mu, k, w, a0, a1, b0, b1, q_t...]``."""


@njit(cache=True, nogil=True)
def null_rows(J_r, S, q, N, v):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Rows ``N`` and target ``v = N k (q_t - q)`` in place (see the module docstring).

    ``S = [mu, k, w, a0, a1, b0, b1, q_t (n values)]`` (one vector: each argument of a compiled
    call costs time): the damping, the gain, the weight, the arms' joints ``a0:a1`` and
    ``b0:b1`` and the target. ``N`` is zero outside the two blocks (also in the columns past
    ``n``). ``False`` (``N = 0``, ``v = 0``) if a ``J_i J_i^T + mu I`` is not numerically
    positive definite (a non-finite Jacobian).
    """
    for i in range(N.shape[0]):
        for j in range(N.shape[1]):
            N[i, j] = 0.0
        v[i] = 0.0
    mu, gain = S[0], S[1]
    a0, a1, b0, b1 = int(S[3]), int(S[4]), int(S[5]), int(S[6])
    q_t = S[SETUP_HEAD:]
    W = np.empty((6 + max(a1 - a0, b1 - b0), 6))
    ok = _arm_block(J_r, a0, a1, mu, gain, q_t, q, N, v, W) and _arm_block(
        J_r, b0, b1, mu, gain, q_t, q, N, v, W)
    if not ok:
        for i in range(N.shape[0]):
            for j in range(N.shape[1]):
                N[i, j] = 0.0
            v[i] = 0.0
    return ok


@njit(cache=True, nogil=True)
def null_weighted(J_r, S, q, N, v, H, c):  # type: ignore[no-untyped-def]  # pragma: no cover
    """:func:`null_rows`, then ``H += w N`` and ``c -= w N k (q_t - q)`` on the two blocks.

    That is the cost ``1/2 w (qdot - k (q_t - q))^T N (qdot - k (q_t - q))``, equal to the
    rows' ``1/2 w |N qdot - v|^2`` for an exact projector (``N^2 = N``); the damped ``N``
    has its eigenvalues in ``(0, 1]``, so the cost is convex.
    """
    if not null_rows(J_r, S, q, N, v):
        return False
    w = S[2]
    for blk in range(2):
        lo = int(S[3 + 2 * blk])
        hi = int(S[4 + 2 * blk])
        for i in range(lo, hi):
            for j in range(lo, hi):
                H[i, j] += w * N[i, j]
            c[i] -= w * v[i]
    return True


@dataclass(frozen=True)
class NullSpacePostureTask(Task):
    """``N qdot ~ N k (q_t - q)``: posture in the null space of ``[J_r; J_a]`` (module doc).

    Attributes:
        gain: ``k`` (1/s).
        weight: cost weight ``w`` (small: it only uses what the tasks leave).
        damping: ``mu`` (> 0) of the projector (m^2).
        target_q: ``q_t`` (rad), ``n`` values, or ``None`` for the model's home.
    """

    gain: float = 1.0
    weight: float = 1e-4
    damping: float = 1e-4
    target_q: tuple[float, ...] | None = None
    name: str = "null_posture"
    _setup: dict[int, Array] = field(
        default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_weight(self.gain, "gain")
        check_weight(self.weight)
        if not (math.isfinite(float(self.damping)) and float(self.damping) > 0.0):
            raise InvalidInputError(
                f"NullSpacePostureTask.damping must be a finite number > 0 (m^2), got "
                f"{self.damping!r}")
        if self.target_q is not None and not np.all(np.isfinite(self.target_q)):
            raise InvalidInputError(
                f"NullSpacePostureTask.target_q must be finite, got {self.target_q!r}")

    def size(self, ctx: TickContext) -> int:
        """One row per controlled joint."""
        return ctx.n

    def _model(self, ctx: TickContext) -> Array:
        """The setup vector ``S`` of :func:`null_rows` for ``ctx``'s model (cached per model)."""
        S = self._setup.get(id(ctx.dm))
        if S is None:
            n = ctx.n
            qt = np.array(ctx.dm.q_home if self.target_q is None else self.target_q,
                          dtype=np.float64).ravel()
            if qt.shape != (n,):
                raise InvalidInputError(
                    f"NullSpacePostureTask.target_q has {qt.size} values; the model has "
                    f"{n} joints")
            s1, s2 = getattr(ctx.dm, "arm_slices", (slice(0, n // 2), slice(n // 2, n)))
            a0, a1, _ = s1.indices(n)
            b0, b1, _ = s2.indices(n)
            S = np.concatenate([[self.damping, self.gain, self.weight, a0, a1, b0, b1], qt])
            self._setup.clear()
            self._setup[id(ctx.dm)] = S
        return S

    def fill(self, ctx: TickContext, J: Array, v: Array) -> None:
        """``J = [N 0]``, ``v = N k (q_t - q)`` (zero if the Jacobian is not finite)."""
        null_rows(ctx.J_r, self._model(ctx), ctx.q, J, v)

    def add_weighted(self, ctx: TickContext, J: Array, v: Array, H: Array, c: Array) -> None:
        """:meth:`fill`, then ``H += w N``, ``c -= w v`` (see the module docstring)."""
        null_weighted(ctx.J_r, self._model(ctx), ctx.q, J, v, H, c)
