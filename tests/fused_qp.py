"""Test oracle: the former fused joint-space QP, written as one function, not composed.

The package assembles its QP from task and limit objects (:class:`dualarm.control.qp.Assembler`);
this module keeps the earlier hand-fused version of the same weighted QP so that the tests
can compare the two (``tests/test_robot_ik.py``, ``tests/test_robot_qp.py``) and pin the
cost convention (``tests/test_sweep_robot.py``). Only tests import it.

Decision variable: the joint velocities ``qdot`` (rad/s), ``n`` of them (14 for two Panda
arms). All task twists are world-frame ``[p_dot; omega]`` (m/s, rad/s). The QP is

.. code-block:: text

    minimise   1/2 w_r |J_r qdot - v_rd|^2 + 1/2 w_a |J_a qdot - v_a*|^2
             + 1/2 lambda |qdot|^2 + 1/2 w_q |qdot - k_q (q_home - q)|^2
    subject to lower <= qdot <= upper

i.e. ``min 1/2 qdot^T H qdot + c^T qdot`` with ``H = w_r J_r^T J_r + w_a J_a^T J_a +
(lambda + w_q) I`` and ``c = -(w_r J_r^T v_rd + w_a J_a^T v_a* + w_q k_q (q_home - q))``.

* ``J_r = J2 - J1`` is the relative Jacobian, ``v_rd`` the desired relative twist;
* ``J_a = A1 J1 + A2 J2`` is the **exact** CTS absolute Jacobian and
  ``v_a* = (Lambda(a_p, a_w) - I/2) v_rd + v_ad`` the paper's absolute motion under an ECTS
  split (``vr_disturbance``), so that, when both tasks are met, the paper's Lyapunov proof
  holds for the joint-space loop unchanged;
* ``lambda`` is a small Levenberg-Marquardt damping (keeps ``H`` positive definite at
  singularities); ``w_q`` a low-weight posture task toward ``q_home`` with gain ``k_q``
  (1/s);
* the box merges the joint velocity limits ``|qdot| <= v_max`` and the position limits as
  velocity bounds ``g (q_min - q)/dt <= qdot <= g (q_max - q)/dt`` with ``0 < g <= 1``; with
  the exact integration ``q+ = q + qdot dt`` the next configuration is inside the limits
  (to rounding) whenever the current one is. The returned ``qdot`` is projected onto the box
  (``np.clip``) so a solver tolerance can never leak past a limit.

**Relative task: soft (default) or hard.** With ``hard_relative=False`` the relative task
is a cost with weight ``w_r = 1e3`` against ``w_a = 1``: ``H`` is positive definite and the
box always contains ``qdot = 0`` when the configuration is inside its limits, so the QP is
always feasible; when the two tasks are compatible (12 task rows, 14 joints, no bound
active) the soft solution meets the relative task up to the damping, a residual of order
``lambda / (w_r sigma^2)``. With ``hard_relative=True`` the relative task is an equality
``J_r qdot = v_rd``; the QP becomes infeasible as soon as the velocity box cannot realise
``v_rd`` (e.g. at a joint limit) and :class:`~dualarm.errors.SolverError` is raised.
``tests/test_robot_ik.py`` pins the numbers behind this choice.

The solver is DAQP, called directly (``daqp.solve``, ~9 us for this QP) rather than through
``qpsolvers.solve_problem`` (~30 us for the same QP: its front-end costs more than the
solver). :meth:`IKProblem.to_qpsolvers` gives the same QP as a ``qpsolvers.Problem`` for
inspection or for another back-end.
"""

from __future__ import annotations

import math
from ctypes import c_int
from typing import Any, NamedTuple

import daqp
import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from dualarm.control.config import IKConfig, JointLimits
from dualarm.control.daqp_flags import DAQP_OK, daqp_reason
from dualarm.control.linalg import cholesky_solve
from dualarm.errors import InvalidInputError, SolverError
from dualarm.interrupts import critical
from dualarm.rotations import Array


class Objective(NamedTuple):
    """A quadratic cost ``1/2 x^T H x + c^T x`` over the joint velocities ``x`` (rad/s)."""

    H: Array
    c: Array

    def __add__(self, other: object) -> Objective:  # type: ignore[override]
        """Sum of two objectives (``H1 + H2``, ``c1 + c2``)."""
        if not isinstance(other, Objective):
            return NotImplemented
        return Objective(self.H + other.H, self.c + other.c)


class Box(NamedTuple):
    """Box constraint ``lower <= x <= upper`` on the joint velocities (rad/s)."""

    lower: Array
    upper: Array



class IKProblem(NamedTuple):
    """The assembled QP ``min 1/2 x^T H x + c^T x`` s.t. ``lower <= x <= upper``, ``A x = b``.

    ``A`` and ``b`` are empty (0 rows) unless the relative task is hard.
    """

    H: Array
    c: Array
    lower: Array
    upper: Array
    A: Array
    b: Array

    def copy(self) -> IKProblem:
        """A deep copy (fresh arrays; the tick's problem views its reused buffers)."""
        return IKProblem(*(np.array(a, copy=True) for a in self))

    def to_qpsolvers(self) -> Any:
        """The same QP as a ``qpsolvers.Problem`` (``P = H``, ``q = c``, ``lb``, ``ub``, ``A``)."""
        import qpsolvers

        has_eq = self.A.shape[0] > 0
        return qpsolvers.Problem(
            self.H, self.c, A=self.A if has_eq else None, b=self.b if has_eq else None,
            lb=self.lower, ub=self.upper,
        )


class IKSolution(NamedTuple):
    """Result of one QP solve.

    Attributes:
        qdot: joint velocities (rad/s), inside the box; a fresh array.
        found: ``True`` (a failure raises :class:`SolverError` instead).
        exitflag: DAQP's exit flag (1 optimal).
        iterations: active-set iterations.
        n_at_bound: number of active joint-velocity bounds (nonzero DAQP multiplier), i.e.
            joints held by a position or velocity limit.

    """

    qdot: Array
    found: bool
    exitflag: int
    iterations: int
    n_at_bound: int


# -- small composable pieces (reference versions; the fast path below fuses them) --------
def task_objective(jac: ArrayLike, target: ArrayLike, weight: float) -> Objective:
    """``1/2 w |J x - v|^2`` up to a constant: ``H = w J^T J``, ``c = -w J^T v``."""
    j = np.asarray(jac, dtype=np.float64)
    v = np.asarray(target, dtype=np.float64)
    return Objective(weight * (j.T @ j), -weight * (j.T @ v))


def damping_objective(n: int, damping: float) -> Objective:
    """``1/2 lambda |x|^2``: ``H = lambda I``, ``c = 0``."""
    return Objective(damping * np.eye(n), np.zeros(n))


def posture_objective(
    q: ArrayLike, q_home: ArrayLike, gain: float, weight: float
) -> Objective:
    """``1/2 w_q |x - k_q (q_home - q)|^2`` up to a constant."""
    qq = np.asarray(q, dtype=np.float64)
    n = qq.shape[0]
    return Objective(weight * np.eye(n), -weight * gain * (np.asarray(q_home) - qq))


def velocity_box(q: ArrayLike, limits: JointLimits, dt: float, gain: float = 1.0) -> Box:
    """Joint velocity bounds from position and velocity limits (rad/s).

    ``lower = clip(g (q_min - q)/dt, -v_max, v_max)``, ``upper = clip(g (q_max - q)/dt,
    -v_max, v_max)``; since ``q_min < q_max`` the box is never empty. A joint already outside
    its range is pulled back at up to ``v_max``.
    """
    qq = np.asarray(q, dtype=np.float64)
    k = gain / dt
    lo = np.clip(k * (limits.q_min - qq), -limits.v_max, limits.v_max)
    hi = np.clip(k * (limits.q_max - qq), -limits.v_max, limits.v_max)
    return Box(lo, hi)


# -- fast path ---------------------------------------------------------------------------
class IKWorkspace:
    """Preallocated scratch buffers for :func:`solve_velocity` (``n`` joints).

    It only holds scratch memory, never state that carries over between ticks: the result of
    :func:`solve_velocity` does not depend on what the workspace held before.
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.J = np.zeros((12, n))  # [J_r; J_a]
        self.b = np.zeros(12)  # [v_rd; v_a*]
        self.H = np.zeros((n, n))
        self.c = np.zeros(n)
        self.bounds = np.zeros((2, n))  # [lower; upper]
        self.tmp = np.zeros(n)
        self.A0 = np.zeros((0, n))
        self.L = np.zeros((n, n))
        self.x = np.zeros(n)
        self.sense = np.zeros(n, dtype=c_int)
        self.sense_eq = np.r_[np.zeros(n), np.full(6, 5)].astype(c_int)


@njit(cache=True, nogil=True)
def assemble_qp(
    J: Array, b: Array, w_r: float, w_a: float, diag: float, wqk: float, q_home: Array,
    q: Array, q_range: Array, v_max: Array, k: float, H: Array, c: Array, bounds: Array,
) -> None:  # pragma: no cover - compiled
    """Fill ``H``, ``c`` and ``bounds`` in place (compiled; the QP of the module docstring).

    ``J = [J_r; J_a]`` (12 x n), ``b = [v_rd; v_a*]``, row weights ``w_r`` (rows 0-5) and
    ``w_a`` (rows 6-11); ``diag = lambda + w_q``; ``wqk = w_q k_q``; ``k = g / dt``.
    ``H = J^T W J + diag I``, ``c = -J^T W b - wqk (q_home - q)``,
    ``bounds = clip(k ([q_min; q_max] - q), -v_max, v_max)``.
    """
    n = J.shape[1]
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for r in range(6):
                s += J[r, i] * J[r, j]
            s2 = 0.0
            for r in range(6, 12):
                s2 += J[r, i] * J[r, j]
            h = w_r * s + w_a * s2
            H[i, j] = h
            H[j, i] = h
        H[i, i] += diag
        s = 0.0
        for r in range(6):
            s += J[r, i] * b[r]
        s2 = 0.0
        for r in range(6, 12):
            s2 += J[r, i] * b[r]
        c[i] = -(w_r * s + w_a * s2) - wqk * (q_home[i] - q[i])
        vm = v_max[i]
        lo = k * (q_range[0, i] - q[i])
        hi = k * (q_range[1, i] - q[i])
        bounds[0, i] = min(max(lo, -vm), vm)
        bounds[1, i] = min(max(hi, -vm), vm)


#: Solve ``H x = -c`` by Cholesky (``L`` scratch); ``True`` iff the box holds ``x``: for a
#: strictly convex QP whose only constraints are the box, a feasible unconstrained minimiser
#: is the QP's optimum (:func:`dualarm.control.linalg.cholesky_solve`).
unconstrained_solution = cholesky_solve


def build_problem(
    J_r: ArrayLike,
    v_rd: ArrayLike,
    J_a: ArrayLike,
    v_a: ArrayLike,
    q: ArrayLike,
    limits: JointLimits,
    dt: float,
    config: IKConfig = IKConfig(),  # noqa: B008 (frozen, immutable default)
    q_home: ArrayLike | None = None,
    workspace: IKWorkspace | None = None,
) -> IKProblem:
    """Assemble the QP of the module docstring into ``workspace`` buffers.

    Args:
        J_r: relative Jacobian ``J2 - J1``, shape ``(6, n)`` (world frame).
        v_rd: desired relative twist ``v2 - v1``, ``(6,)`` (m/s, rad/s).
        J_a: exact CTS absolute Jacobian ``A1 J1 + A2 J2``, ``(6, n)``.
        v_a: absolute twist to track, ``v_a* = (Lambda - I/2) v_rd + v_ad``, ``(6,)``.
        q: joint positions (rad), ``(n,)``.
        limits: joint limits (see :func:`make_limits`).
        dt: control period (s), > 0.
        config: weights and limit gain.
        q_home: posture target (rad); required if ``config.posture_weight > 0``.
        workspace: scratch buffers (allocated if ``None``).

    Returns:
        The :class:`IKProblem`; its arrays are views of ``workspace`` buffers, overwritten by
        the next call with the same workspace.

    """
    q = np.asarray(q, dtype=np.float64)
    ws = IKWorkspace(q.shape[0]) if workspace is None else workspace
    hard = config.hard_relative
    wq = config.posture_weight
    if wq > 0.0 and q_home is None:
        raise InvalidInputError("posture_weight > 0 needs q_home")
    jb = ws.J
    jb[:6] = J_r
    jb[6:] = J_a
    ws.b[:6] = v_rd
    ws.b[6:] = v_a
    assemble_qp(
        jb, ws.b, 0.0 if hard else config.relative_weight, config.absolute_weight,
        config.damping + wq, wq * config.posture_gain,
        q if q_home is None else np.asarray(q_home, dtype=np.float64), q,
        limits.q_range, limits.v_max, config.limit_gain / dt, ws.H, ws.c, ws.bounds,
    )
    bnd = ws.bounds
    if hard:
        return IKProblem(ws.H, ws.c, bnd[0], bnd[1], np.asarray(J_r, dtype=np.float64),
                         np.asarray(v_rd, dtype=np.float64))
    return IKProblem(ws.H, ws.c, bnd[0], bnd[1], ws.A0, ws.b[:0])


def solve_problem(
    problem: IKProblem, workspace: IKWorkspace | None = None, unconstrained: bool = True
) -> IKSolution:
    """Solve an :class:`IKProblem` with DAQP.

    With ``unconstrained=True`` (and no equality rows) the unconstrained minimiser is tried
    first (:func:`unconstrained_solution`, ~1 us); if the box holds it, it is the optimum and
    DAQP is not called (``iterations = 0``). Otherwise DAQP solves the QP.

    Raises:
        SolverError: if DAQP reports failure (infeasible bounds or equalities, iteration
            limit, ...) or the solution is not finite; ``.problem`` is a copy of the QP.

    """
    n = problem.c.shape[0]
    m_eq = problem.A.shape[0]
    if m_eq == 0 and unconstrained:
        ws = IKWorkspace(n) if workspace is None else workspace
        if unconstrained_solution(problem.H, problem.c, problem.lower, problem.upper, ws.L,
                                  ws.x):
            return IKSolution(ws.x.copy(), True, 1, 0, 0)
    if m_eq:
        bu = np.concatenate([problem.upper, problem.b])
        bl = np.concatenate([problem.lower, problem.b])
        sense = (workspace.sense_eq if workspace is not None
                 else np.r_[np.zeros(n), np.full(m_eq, 5)].astype(c_int))
    else:
        bu = problem.upper
        bl = problem.lower
        sense = workspace.sense if workspace is not None else np.zeros(n, dtype=c_int)
    with critical():  # a Ctrl-C inside DAQP would come out as a ValueError
        x, _, flag, info = daqp.solve(problem.H, problem.c, problem.A, bu, bl, sense)
    if flag not in DAQP_OK:
        raise SolverError(f"joint-velocity QP failed: DAQP {daqp_reason(flag)}",
                          problem.copy())
    if not math.isfinite(float(x @ x)):  # NaN/inf propagate into the dot product
        raise SolverError("joint-velocity QP returned non-finite joint velocities "
                          "(non-finite Jacobian, target or weight?)", problem.copy())
    np.maximum(x, problem.lower, out=x)
    np.minimum(x, problem.upper, out=x)
    n_bound = int(np.count_nonzero(info["lam"][:n]))
    return IKSolution(x, True, int(flag), int(info["iterations"]), n_bound)


def solve_velocity(
    J_r: ArrayLike,
    v_rd: ArrayLike,
    J_a: ArrayLike,
    v_a: ArrayLike,
    q: ArrayLike,
    limits: JointLimits,
    dt: float,
    config: IKConfig = IKConfig(),  # noqa: B008
    q_home: ArrayLike | None = None,
    workspace: IKWorkspace | None = None,
    unconstrained: bool = True,
) -> IKSolution:
    """Joint velocities for one tick: :func:`build_problem` then :func:`solve_problem`.

    See :func:`build_problem` for the arguments and :func:`solve_problem` for
    ``unconstrained``. The inputs are not modified.

    Raises:
        SolverError: the QP failed; ``.problem`` is the :class:`IKProblem`.

    """
    if not dt > 0.0:
        raise InvalidInputError(f"dt must be > 0 s, got {dt!r}")
    problem = build_problem(J_r, v_rd, J_a, v_a, q, limits, dt, config, q_home, workspace)
    return solve_problem(problem, workspace, unconstrained)
