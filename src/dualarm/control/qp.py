"""One assembler from tasks and limits to the joint-velocity QP; weighted and strict solves.

Variables ``x = [qdot; u]``: the ``n`` joint velocities (rad/s) and, when the QP chooses the
cooperation (:class:`~dualarm.control.alpha.QPAlpha`), ``u = (alpha_p - 1/2, alpha_w - 1/2)``.

**Inputs.** Task levels ``L_1, ..., L_K`` (highest priority first), each a list of
:class:`~dualarm.control.tasks.Task` with rows ``A_t x ~ v_t`` and weights ``w_t``; limits giving
bounds ``lower <= x <= upper`` and rows ``G x <= h``; a regularisation ``1/2 x^T R x + r^T x``
(Levenberg-Marquardt damping ``lambda`` on ``qdot``; the cooperation cost on ``u``).

**Weighted QP** (all levels flattened, priorities expressed by the weights only)::

    minimise 1/2 sum_t w_t |A_t x - v_t|^2 + 1/2 x^T R x + r^T x
    s.t.     lower <= x <= upper,  G x <= h

i.e. ``H = sum_t w_t A_t^T A_t + R``, ``c = -sum_t w_t A_t^T v_t + r``; a joint task
(``A = I``) adds ``w I`` without forming rows, and a task that overrides
:meth:`~dualarm.control.tasks.Task.add_weighted` adds its own terms (the block-diagonal
:class:`~dualarm.control.tasks.NullSpacePostureTask`). Solved by DAQP directly (its C
solver called from compiled code, :mod:`dualarm.control.daqp_native`, where the installed
DAQP version is verified; ``daqp.solve`` elsewhere, with the same results), after trying the
unconstrained minimiser (Cholesky) when no inequality row is present: if the box holds it,
it is the optimum. Any other ``qpsolvers`` backend can be named. The hierarchy's cascade
runs as one compiled call (:mod:`dualarm.control.cascade`) under the same condition.

**Hierarchical (lexicographic) QP**, a cascade of QPs (Kanoun et al. 2011): level ``k``
solves ``min 1/2 sum_t (w_t / w_max) |A_t x - v_t|^2 + 1/2 mu w_min |qdot|^2`` subject to
the limits (hard, in every level) and to ``A_j x = A_j x_{k-1}`` for every row of the levels
above (their achieved task velocities, kept exactly), so a lower level can never change a
higher level's residual. ``mu`` is ``1e-9`` when the level can be met; when it cannot (a
task blocked by a limit or a collision row, weighted residual ``r`` at the exact solution),
the level is solved again with ``mu = mu_b min(1, (r / 0.01)^2)`` (``mu_b`` the level
damping, by default ``0.1`` for the first level and ``1e-3`` below, see
:class:`~dualarm.control.config.IKConfig`): without damping a blocked level drives the joints to
their speed limits for vanishing gains, and the continuous schedule keeps the command from
jumping between an exact and a damped solution from tick to tick. A level that DAQP cannot
solve keeps the levels above (status :data:`LOWER_LEVEL_FAILED`). The final projection onto the box
(``np.clip``) guards against solver tolerance.

DAQP's own prioritised solver (``break_points``) was tried first and is not used: it
treats the limits as a soft level 0 (in a blocked collision case the clearance fell to 5 mm
against a 10 mm margin and the pair drifted 0.5 m off its goal), and with three levels it
returned after the second.
"""

from __future__ import annotations

import math
from ctypes import c_int
from dataclasses import dataclass
from typing import Any, NamedTuple

import daqp
import numpy as np
from numba import njit

from dualarm.control import daqp_native
from dualarm.control.arena import Arena
from dualarm.control.cascade import cascade
from dualarm.control.daqp_flags import daqp_reason
from dualarm.control.limits.base import Limit
from dualarm.control.limits.joint_position import JointPositionLimit
from dualarm.control.limits.joint_velocity import JointVelocityLimit
from dualarm.control.linalg import cholesky_solve, equality_solve
from dualarm.control.qp_kernels import (
    DAQP_FOUND,
    LOWER_LEVEL_FAILED,
    accumulate,
    block_residual,
    count_active,
    level_qp,
    stack_level,
    stack_weighted,
)
from dualarm.control.tasks.base import JointTask, Task, TickContext
from dualarm.control.tasks.kernels import position_box, symmetric_box
from dualarm.errors import InvalidInputError, SolverError
from dualarm.interrupts import critical
from dualarm.rotations import Array

R_BLOCKED = 1e-2
"""Weighted residual (m/s, rad/s) at which a blocked hierarchy level gets the full damping."""
_BIG = 1e30


class QPProblem(NamedTuple):
    """An assembled joint-velocity QP (copies; see the module docstring).

    ``min 1/2 x^T H x + c^T x`` s.t. ``lower <= x <= upper``, ``G x <= h`` (weighted form);
    ``A``, ``v`` and ``break_rows`` are the stacked task rows and where each level starts.
    """

    H: Array
    c: Array
    lower: Array
    upper: Array
    G: Array
    h: Array
    A_eq: Array
    b_eq: Array
    A: Array
    v: Array
    break_rows: tuple[int, ...]

    def to_qpsolvers(self) -> Any:
        """The weighted QP as a ``qpsolvers.Problem`` (hard task rows as equalities)."""
        import qpsolvers

        has_g = self.G.shape[0] > 0
        has_eq = self.A_eq.shape[0] > 0
        return qpsolvers.Problem(self.H, self.c, G=self.G if has_g else None,
                                 h=self.h if has_g else None,
                                 A=self.A_eq if has_eq else None,
                                 b=self.b_eq if has_eq else None,
                                 lb=self.lower, ub=self.upper)


class QPResult(NamedTuple):
    """The solution: ``x`` (``[qdot; u]``), the solver's flag and the active joint bounds."""

    x: Array
    status: int
    n_active: int


def available_solvers() -> tuple[str, ...]:
    """Solver names accepted by :class:`QPSolver`: ``daqp`` and ``qpsolvers``' backends."""
    import qpsolvers

    return tuple(dict.fromkeys(["daqp", *qpsolvers.available_solvers]))


def check_solver(name: str, hierarchical: bool) -> str:
    """``name`` if it can solve the QP, else :class:`InvalidInputError` naming the valid ones."""
    if not isinstance(name, str):
        raise InvalidInputError(f"solver must be a name (str), got {name!r}")
    if hierarchical and name != "daqp":
        raise InvalidInputError(
            f"the hierarchical QP is solved by DAQP's prioritised solver; solver {name!r} "
            "can only solve the weighted QP (use solver = 'daqp' or hierarchical = false)")
    if name == "daqp":
        return name
    valid = available_solvers()
    if name not in valid:
        import difflib

        near = difflib.get_close_matches(name, valid, n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise InvalidInputError(
            f"unknown or unavailable QP solver {name!r}{hint} (installed: {', '.join(valid)})")
    return name


def _failed(message: str, problem: QPProblem | None, flag: int) -> SolverError:
    err = SolverError(message, problem)
    err.flag = flag  # type: ignore[attr-defined]
    return err


# ----------------------------------------------------------------------------- compiled
@njit(cache=True, nogil=True)
def row_residuals(A, v, x, starts, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``out[t] = |A_t x - v_t|`` for the row blocks ``starts[t]:starts[t + 1]``."""
    for t in range(starts.shape[0] - 1):
        s = 0.0
        for i in range(starts[t], starts[t + 1]):
            e = -v[i]
            for j in range(x.shape[0]):
                e += A[i, j] * x[j]
            s += e * e
        out[t] = math.sqrt(s)


@njit(cache=True, nogil=True)
def finish(A, v, x, starts, lower, upper, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Project ``x`` onto the box, then the block residuals; ``False`` if ``x`` is not finite."""
    for j in range(x.shape[0]):
        if not math.isfinite(x[j]):
            return False
        x[j] = min(max(x[j], lower[j]), upper[j])
    row_residuals(A, v, x, starts, out)
    return True


@njit(cache=True, nogil=True)
def open_box(lower, upper, n, lo_extra, hi_extra):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``lower = -BIG``, ``upper = BIG`` on the ``n`` joints; the extra variables' bounds."""
    for j in range(n):
        lower[j] = -1e30
        upper[j] = 1e30
    for j in range(n, lower.shape[0]):
        lower[j] = lo_extra
        upper[j] = hi_extra


@njit(cache=True, nogil=True)
def joint_box(q, q_min, q_max, k, v_max, lower, upper, lo_extra, hi_extra):  # type: ignore[no-untyped-def]  # pragma: no cover
    """:func:`open_box`, then the position and velocity limits, in one compiled call (in place).

    ``lower = max(k (q_min - q), -v_max)``, ``upper = min(k (q_max - q), v_max)`` on the ``n``
    joints (what :class:`JointPositionLimit` and :class:`JointVelocityLimit` give, by
    :func:`~dualarm.control.tasks.kernels.position_box` and
    :func:`~dualarm.control.tasks.kernels.symmetric_box`), the extra variables' bounds after
    them.
    """
    open_box(lower, upper, q.shape[0], lo_extra, hi_extra)
    position_box(q, q_min, q_max, k, lower, upper)
    symmetric_box(v_max, lower, upper)


@njit(cache=True, nogil=True)
def empty_joint(lower, upper, n):  # type: ignore[no-untyped-def]  # pragma: no cover
    """First joint whose bounds cross (``lower > upper``), or -1."""
    for j in range(n):
        if lower[j] > upper[j]:
            return j
    return -1


# ----------------------------------------------------------------------------- assembler
@dataclass(frozen=True)
class QPSolver:
    """How the QP is solved.

    Attributes:
        hierarchical: strict priorities (lexicographic) instead of weights.
        solver: ``"daqp"`` (direct fast path) or any ``qpsolvers`` backend name (weighted
            QP only).
        unconstrained_first: in the weighted QP, try the unconstrained minimiser first.
    """

    hierarchical: bool = False
    solver: str = "daqp"
    unconstrained_first: bool = True

    def __post_init__(self) -> None:
        check_solver(self.solver, self.hierarchical)


class Assembler:
    """Turns task levels and limits into the QP at each tick, and solves it.

    Args:
        ctx: the tick context (gives ``n``, ``n_var``).
        levels: task levels, highest priority first (a weighted QP flattens them).
        limits: box and row limits.
        damping: ``lambda`` (> 0 keeps the weighted ``H`` definite), on ``qdot``.
        R: regularisation ``1/2 x^T R x`` on ``x`` added to the cost (``n_var x n_var``), e.g.
            the cooperation cost of the alpha variables; ``None`` for zero.
        r: its linear term ``r^T x`` (``n_var``); ``None`` for zero.
        solver: a :class:`QPSolver`.
        level_damping: damping of a blocked level of the cascade (one value per level, the
            last repeated), relative to the
            level's largest task weight (> 0).
    """

    def __init__(self, ctx: TickContext, levels: list[list[Task]], limits: list[Limit],
                 damping: float, R: Array | None, r: Array | None, solver: QPSolver,
                 level_damping: float | tuple[float, ...] = (0.1, 1e-3)) -> None:
        if not levels or not any(levels):
            raise InvalidInputError("the QP needs at least one task")
        for lvl in levels:
            for t in lvl:
                if not isinstance(t, Task):
                    raise InvalidInputError(f"not a dualarm.control.tasks.Task: {t!r}")
        for lim in limits:
            if not isinstance(lim, Limit):
                raise InvalidInputError(f"not a dualarm.control.limits.Limit: {lim!r}")
        if not (math.isfinite(damping) and damping >= 0.0):
            raise InvalidInputError(f"damping must be finite and >= 0, got {damping!r}")
        lds = tuple(level_damping) if isinstance(level_damping, (tuple, list)) else (
            level_damping,)
        if not lds or not all(math.isfinite(float(v)) and float(v) > 0.0 for v in lds):
            raise InvalidInputError(
                f"level_damping must be one or more finite values > 0, got {level_damping!r}")
        self.ctx = ctx
        self.solver = solver
        self.hierarchical = solver.hierarchical
        n, nv = ctx.n, ctx.n_var
        self.n, self.n_var = n, nv
        self.levels = [list(lvl) for lvl in levels if lvl]
        self.tasks = [t for lvl in self.levels for t in lvl]
        # row tasks (and, in the hierarchy, joint tasks as identity rows)
        self._row_tasks: list[tuple[Task, slice]] = []
        self._joint_tasks: list[tuple[JointTask, slice]] = []
        starts = [0]
        break_rows = [0]
        row = 0
        self._task_rows: list[slice] = []
        for lvl in self.levels:
            for t in lvl:
                m = int(t.size(ctx))
                if m <= 0:
                    raise InvalidInputError(f"task {t!r} has {m} rows")
                sl = slice(row, row + m)
                self._task_rows.append(sl)
                if isinstance(t, JointTask) and not self.hierarchical:
                    self._joint_tasks.append((t, sl))
                else:
                    self._row_tasks.append((t, sl))
                row += m
                starts.append(row)
            break_rows.append(row)
        self.m = row
        # the arrays the compiled weighted tick reads and writes, in one buffer
        # (dualarm.control.arena; dualarm.control.fused)
        ar = self.arena = Arena({
            "A": (row, nv), "v": (row,), "wacc": (row,), "H": (nv, nv), "c": (nv,),
            "lower": (nv,), "upper": (nv,), "L": (nv, nv), "x": (nv,),
            "residuals": (len(self.tasks),), "dw": (nv,), "dv": (nv,), "R": (nv, nv),
            "r": (nv,)})
        self.A = ar["A"]
        self.v = ar["v"]
        self.w = np.zeros(row)
        for t, sl in zip(self.tasks, self._task_rows, strict=True):
            self.w[sl] = float(t.weight)
        self.sw = np.sqrt(self.w)
        # the weighted QP adds joint tasks as w I (their identity rows, filled once, serve
        # only the residuals)
        self.wacc = ar["wacc"]
        self.wacc[...] = self.w
        for _t, sl in self._joint_tasks:
            self.wacc[sl] = 0.0
            self.A[sl, :n] = np.eye(n)
        # hard tasks (weighted QP only): equality constraints, not costs
        hard = np.zeros(row, dtype=bool)
        if not self.hierarchical:
            for t, sl in zip(self.tasks, self._task_rows, strict=True):
                if getattr(t, "hard", False):
                    hard[sl] = True
        self.wacc[hard] = 0.0
        self.hard = np.flatnonzero(hard)
        # tasks that add their weighted cost themselves (Task.add_weighted overridden)
        self._fused: list[tuple[Task, slice]] = []
        if not self.hierarchical:
            for t, sl in self._row_tasks:
                if type(t).add_weighted is not Task.add_weighted and not hard[sl].any():
                    self._fused.append((t, sl))
                    self.wacc[sl] = 0.0
        fused = {id(t) for t, _ in self._fused}
        self._filled = [(t, sl) for t, sl in self._row_tasks if id(t) not in fused]
        self._fused_rows = [(t, self.A[sl], self.v[sl]) for t, sl in self._fused]
        # rows past the last weighted one add nothing: the dense sum stops there
        nz = np.flatnonzero(self.wacc)
        self.m_acc = int(nz[-1]) + 1 if nz.size else 0
        self.starts = np.asarray(starts, dtype=np.int64)
        self.break_rows = tuple(break_rows)
        self.residuals = ar["residuals"]
        self.box_limits = sorted((lim for lim in limits if type(lim).box is not Limit.box),
                                 key=lambda lim: lim.order)
        # the default pair (position and velocity limits, applied first) in one compiled pass
        first = {type(lim): lim for lim in self.box_limits[:2]}
        pos, vel = first.get(JointPositionLimit), first.get(JointVelocityLimit)
        self._joint_pair: tuple[JointPositionLimit, JointVelocityLimit] | None = (
            (pos, vel) if isinstance(pos, JointPositionLimit)
            and isinstance(vel, JointVelocityLimit) and len(first) == 2 else None)
        self._joint_box: tuple[Array, Array, float, Array] | None = None
        self.row_limits = [lim for lim in limits if lim.max_rows(ctx) > 0]
        self.max_g = sum(int(lim.max_rows(ctx)) for lim in self.row_limits)
        self.G = np.zeros((self.max_g, nv))
        self.h = np.zeros(self.max_g)
        self.k = 0
        self.lower = ar["lower"]
        self.upper = ar["upper"]
        self.R = ar["R"]
        if R is not None:
            R = np.asarray(R, dtype=np.float64)
            if R.shape != (nv, nv):
                raise InvalidInputError(f"R must be {nv} x {nv}, got shape {R.shape}")
            self.R[:] = R
        self.r = ar["r"]
        if r is not None:
            r = np.asarray(r, dtype=np.float64)
            if r.shape != (nv,):
                raise InvalidInputError(f"r must have {nv} values, got shape {r.shape}")
            self.r[:] = r
        self.level_damping = [float(lds[min(i, len(lds) - 1)])
                              for i in range(len(self.levels))]
        self._R0 = self.R.copy()
        self.R_level = self.R.copy()
        # per level: weights relative to the level's largest, and their smallest
        self._wl = np.zeros(row)
        self._wmin = []
        for li in range(len(self.levels)):
            r0, r1 = self.break_rows[li], self.break_rows[li + 1]
            wl = self.w[r0:r1] / max(float(self.w[r0:r1].max()), 1e-300)
            self._wl[r0:r1] = wl
            self._wmin.append(max(float(wl.min()), 1e-12))
        self._zero_d = np.zeros(nv)
        self._flag = 0
        self._Ain = np.zeros((self.max_g + row, nv))
        self._bu = np.zeros(nv + self.max_g + row)
        self._bl = np.zeros(nv + self.max_g + row)
        self._sense = np.zeros(nv + self.max_g + row, dtype=c_int)
        self._x0 = np.zeros(nv)
        self._Y = np.zeros((max(row, 1), nv))  # by rows (linalg.equality_solve)
        self._S = np.zeros((max(row, 1), max(row, 1)))
        self.R[np.arange(n), np.arange(n)] += damping
        self.dw = ar["dw"]
        self.dv = ar["dv"]
        self.H = ar["H"]
        self.c = ar["c"]
        self.L = ar["L"]
        self.x = ar["x"]
        self.alpha_bounds = (-0.5, 0.5)
        self._lo_q = self.lower[:n]
        self._hi_q = self.upper[:n]
        # DAQP's C solver on the buffers above (dualarm.control.daqp_native), for the cascade
        # in one compiled call or for the weighted QP's DAQP solve; None: daqp.solve
        self._daqp_fn = daqp_native.quadprog() if solver.solver == "daqp" else 0
        call = self._daqp_call() if self._daqp_fn else None
        self._native = self._cascade_args(call) if call and self.hierarchical else None
        self._native_w = call if call and not self.hierarchical else None

    def _daqp_call(self) -> daqp_native.DaqpCall:
        """The DAQP structures on ``H``, ``c`` and the constraint buffers.

        ``_Ain``, ``_bu``, ``_bl``, ``_sense`` have room for every row limit's rows and every
        task row: a cascade level's equalities, or the weighted QP's hard rows.
        """
        nv = self.n_var
        self._xd = np.zeros(nv)
        self._lam = np.zeros(self._bu.shape[0])
        return daqp_native.DaqpCall(self.H, self.c, self._Ain, self._bu, self._bl, self._sense,
                                    self._xd, self._lam)

    def _cascade_args(self, call: daqp_native.DaqpCall) -> tuple[Any, tuple[Any, ...],
                                                                    tuple[Any, ...]]:
        """The compiled cascade and its arguments (before and after the row count ``k``)."""
        nv = self.n_var
        self._xs = np.zeros((3, nv))
        pre = (len(self.levels), self.EXACT_DAMPING_SCALE, R_BLOCKED,
               np.asarray(self.level_damping, dtype=np.float64), self.A, self.v, self._wl,
               np.asarray(self.break_rows, dtype=np.int64), self._R0, self.n,
               np.asarray(self._wmin, dtype=np.float64), self._zero_d, self.R_level, self.r,
               self.H, self.c, self.G, self.h)
        post = (self.lower, self.upper, self.L, self._Y, self._S, self.x, self._xs, self._Ain,
                self._bu, self._bl, self._sense, self._daqp_fn, call.addr, call.prob_i32,
                call.prob_u64, call.res_i32, call.a_ptr, self._xd, self._lam)
        return cascade, pre, post

    # -- assembly ---------------------------------------------------------------------
    def fill(self) -> None:
        """Evaluate every task and limit at the context's tick."""
        ctx = self.ctx
        A, v = self.A, self.v
        for t, sl in self._filled:
            t.fill(ctx, A[sl], v[sl])
        lo, hi = self.lower, self.upper
        n = self.n
        lo_q, hi_q = self._lo_q, self._hi_q
        if self._joint_pair is not None:
            jb = self._joint_box
            if jb is None:
                pos, vel = self._joint_pair
                q_min, q_max = pos._limits(ctx)
                jb = self._joint_box = (q_min, q_max, pos.gain / ctx.dt, vel._limits(ctx))
            joint_box(ctx.q, jb[0], jb[1], jb[2], jb[3], lo, hi, self.alpha_bounds[0],
                      self.alpha_bounds[1])
            rest = self.box_limits[2:]
        else:
            open_box(lo, hi, n, self.alpha_bounds[0], self.alpha_bounds[1])
            rest = self.box_limits
        for lim in rest:
            lim.box(ctx, lo_q, hi_q)
        j = empty_joint(lo_q, hi_q, n)
        if j >= 0:
            raise _failed(f"the joint limits leave no velocity for joint {j}: "
                          f"[{lo_q[j]:.4g}, {hi_q[j]:.4g}] rad/s", None, -101)
        k = 0
        for lim in self.row_limits:
            mk = lim.max_rows(ctx)
            r = int(lim.rows(ctx, self.G[k:k + mk], self.h[k:k + mk]))
            if not 0 <= r <= mk:  # (the compiled solves read k rows of G and h)
                raise InvalidInputError(
                    f"limit {lim!r} wrote {r} rows; rows() must return a count in "
                    f"[0, max_rows() = {mk}]")
            k += r
        self.k = k

    def weighted(self) -> None:
        """``H``, ``c`` of the weighted QP from the filled rows."""
        dw, dv = self.dw, self.dv
        if self._joint_tasks:  # (without joint tasks dw and dv stay zero)
            dw[...] = 0.0
            dv[...] = 0.0
            n = self.n
            for t, sl in self._joint_tasks:
                jt = self.v[sl]
                t.target(self.ctx, jt)
                wt = float(t.weight)
                dw[:n] += wt
                dv[:n] += wt * jt
        accumulate(self.A, self.v, self.wacc, self.m_acc, dw, dv, self.R, self.r, self.H,
                   self.c)
        for ft, a, b in self._fused_rows:
            ft.add_weighted(self.ctx, a, b, self.H, self.c)

    def problem(self) -> QPProblem:
        """The assembled QP (copies), for inspection or another solver."""
        self.weighted()
        k = self.k
        return QPProblem(self.H.copy(), self.c.copy(), self.lower.copy(), self.upper.copy(),
                         self.G[:k].copy(), self.h[:k].copy(), self.A[self.hard],
                         self.v[self.hard], self.A.copy(), self.v.copy(), self.break_rows)

    # -- solves -----------------------------------------------------------------------
    def solve(self) -> QPResult:
        """Fill and solve; the result's ``x`` is a fresh array, projected onto the box.

        Raises:
            SolverError: the solver failed; ``.problem`` is the :class:`QPProblem`.
        """
        self.fill()
        if self.hierarchical:
            res = self._solve_cascade()
        else:
            self.weighted()
            res = self._solve_weighted()
        if not finish(self.A, self.v, res.x, self.starts, self.lower, self.upper,
                      self.residuals):
            raise _failed("the joint-velocity QP returned non-finite values", self.problem(),
                          -100)
        return res

    def _solve_weighted(self) -> QPResult:
        k = self.k
        s = self.solver
        ne = self.hard.shape[0]
        if s.unconstrained_first and k == 0 and ne == 0 and cholesky_solve(
                self.H, self.c, self.lower, self.upper, self.L, self.x):
            return QPResult(self.x.copy(), 1, 0)
        return self.solve_assembled()

    def solve_assembled(self) -> QPResult:
        """The weighted QP's solver on the assembled ``H``, ``c``, bounds and rows.

        What :meth:`solve` runs after the unconstrained minimiser (if tried) left the box;
        the compiled weighted tick (:mod:`dualarm.control.fused`) calls it in that case (and
        where ``H`` is not numerically positive definite).
        """
        k = self.k
        s = self.solver
        ne = self.hard.shape[0]
        call = self._native_w
        if call is not None:
            # DAQP's C solver on the same arrays daqp.solve would get (the same solution)
            m = stack_weighted(self.G, self.h, k, self.A, self.v, self.hard, self.lower,
                               self.upper, self._Ain, self._bu, self._bl, self._sense)
            flag = daqp_native.solve(self._daqp_fn, call.addr, call.prob_i32, call.prob_u64,
                                     call.res_i32, m, call.a_ptr)
            if flag not in DAQP_FOUND:
                raise _failed(f"joint-velocity QP failed: DAQP {daqp_reason(flag)}",
                              self.problem(), int(flag))
            return QPResult(self._xd.copy(), int(flag), count_active(self._lam, self.n))
        if s.solver == "daqp":
            nv = self.n_var
            if k or ne:
                ve = self.v[self.hard]
                A = np.concatenate([self.G[:k], self.A[self.hard]])
                bu = np.concatenate([self.upper, self.h[:k], ve])
                bl = np.concatenate([self.lower, np.full(k, -_BIG), ve])
            else:
                A = self.G[:0]
                bu, bl = self.upper, self.lower
            sense = np.zeros(nv + k + ne, dtype=c_int)
            sense[nv + k:] = 5  # equality
            with critical():  # a Ctrl-C inside DAQP would come out as a ValueError
                x, _, flag, info = daqp.solve(self.H, self.c, A, bu, bl, sense)
            if flag not in DAQP_FOUND:
                raise _failed(f"joint-velocity QP failed: DAQP {daqp_reason(flag)}",
                              self.problem(), int(flag))
            return QPResult(x, int(flag), count_active(info["lam"], self.n))
        import qpsolvers

        prob = self.problem()
        sol = qpsolvers.solve_problem(prob.to_qpsolvers(), solver=s.solver)
        if not sol.found or sol.x is None:
            raise _failed(f"joint-velocity QP failed: {s.solver} found no solution", prob, -1)
        return QPResult(np.asarray(sol.x, dtype=np.float64), 1, -1)

    def _solve_cascade(self) -> QPResult:
        if self._native is not None:
            fn, pre, post = self._native
            status, n_active, flag = fn(*pre, self.k, *post)
            if flag:
                self._flag = int(flag)  # (the last level DAQP could not solve)
            if status < 0:
                raise _failed("hierarchical joint-velocity QP failed at level 1: DAQP "
                              f"{daqp_reason(self._flag)}", self.problem(), self._flag)
            return QPResult(self._xs[0].copy(), int(status), int(n_active))
        return self._solve_cascade_python()

    def _solve_cascade_python(self) -> QPResult:
        """The cascade in Python with ``daqp.solve`` (where DAQP's C solver is not called)."""
        x_prev: Array | None = None
        status = 1
        n_active = 0
        for li in range(len(self.levels)):
            # exact first (damping EXACT_DAMPING_SCALE x the level's smallest weight);
            # a level that cannot be met (blocked by a limit or a collision row) is solved
            # again with the damping mu = level_damping * min(1, (r / R_BLOCKED)^2), r its
            # weighted residual at the exact solution: continuous in r, so the command does
            # not jump between an exact and a damped solution from one tick to the next
            sol = self._level(li, x_prev, self.EXACT_DAMPING_SCALE)
            if sol is not None:
                res = self._weighted_residual(li, sol[0])
                q = res / R_BLOCKED  # (q * q, not q ** 2: libm's pow, not the product)
                mu = self.level_damping[li] * min(1.0, q * q)
                if mu > self.EXACT_DAMPING_SCALE * 10.0:
                    damped = self._level(li, x_prev, mu)
                    if damped is not None:
                        sol = damped
            if sol is None:
                if x_prev is None:
                    raise _failed("hierarchical joint-velocity QP failed at level 1: DAQP "
                                  f"{daqp_reason(self._flag)}", self.problem(), self._flag)
                status = LOWER_LEVEL_FAILED
                break
            x_prev, n_active = sol[0], sol[1]
        assert x_prev is not None
        return QPResult(x_prev, status, n_active)

    EXACT_DAMPING_SCALE = 1e-9

    def _weighted_residual(self, li: int, x: Array) -> float:
        r0, r1 = self.break_rows[li], self.break_rows[li + 1]
        return float(block_residual(self.A, self.v, self._wl, x, r0, r1))

    def _level(self, li: int, x_prev: Array | None, mu: float) -> tuple[Array, int] | None:
        """Solve level ``li`` of the cascade with the damping ``mu`` on ``qdot``.

        ``None`` if DAQP fails (its flag in ``self._flag``).
        """
        nv, k = self.n_var, self.k
        A, v = self.A, self.v
        H, c = self.H, self.c
        r0, r1 = self.break_rows[li], self.break_rows[li + 1]
        # each level in its own units: weights relative to the level's largest; the damping
        # relative to its smallest
        level_qp(A, v, self._wl, r0, r1, self._R0, self.n, mu * self._wmin[li], self._zero_d,
                 self.R_level, self.r, H, c)
        ne = 0 if x_prev is None else r0
        if k == 0 and ne == 0 and cholesky_solve(H, c, self.lower, self.upper, self.L, self.x):
            return self.x.copy(), 0
        if k == 0 and x_prev is not None and equality_solve(
                H, c, A, ne, self.lower, self.upper, x_prev, self.L, self._Y, self._S, self.x):
            return self.x.copy(), 0
        m = k + ne
        Ain, bu, bl, sense = self._Ain[:m], self._bu[:nv + m], self._bl[:nv + m], \
            self._sense[:nv + m]
        stack_level(self.G, self.h, k, A, ne, self._x0 if x_prev is None else x_prev,
                    self.lower, self.upper, Ain, bu, bl, sense)
        x, _, flag, info = daqp.solve(H, c, Ain, bu, bl, sense)
        if flag not in DAQP_FOUND:
            self._flag = int(flag)
            return None
        return np.asarray(x, dtype=np.float64), count_active(info["lam"], self.n)
