"""Closed loops of the ECTS controller on a two-arm MuJoCo model (kinematic and dynamic).

One control tick (period ``dt``, state ``q`` (rad), law states ``z_p``, ``z_w``), all in the
**world** frame, twists ``[p_dot; omega]`` (m/s, rad/s), quaternions ``(w, x, y, z)``:

1. kinematics: tool poses ``p_i, Q_i`` (``Q_i`` with the branches of MuJoCo's
   ``mju_mat2Quat``) and ``6 x n`` Jacobians ``J_i`` (``mj_kinematics``, ``mj_comPos``,
   ``mj_jacSite``); CTS absolute frame ``p_a = (p1 + p2)/2``,
   ``Q_a = Q1 (x) sqrt(Q1^-1 (x) Q2)`` (equal to :func:`dualarm.frames.absolute_frame`);
   ``J_r = J2 - J1``, exact ``J_a = [(J1_v + J2_v)/2; J1_w + M (J2_w - J1_w)]`` with ``M``
   the CTS angular block (erratum 2, :mod:`dualarm.robot.kinematics`);
2. errors ``e_p = p_d - p_a``, ``Q_e = Q_d (x) Q_a^-1 = {eta_e, eps_e}`` with ``eta_e >= 0``;
3. relative task ``v_rd``: :class:`~dualarm.relative.RelativeFeedback` and
   :class:`~dualarm.relative.PeriodicRelative` run compiled, any other
   :data:`~dualarm.relative.RelativeTask` is called in Python; couplings
   ``c_p = e_p . v_rd[:3]``, ``c_w = eps_e . v_rd[3:]``;
4. absolute command ``v_ad = [Kp e_p; Kw eps_e]`` (``- (alpha - 1/2) v_rd`` on a channel with
   ``compensate_p`` / ``compensate_w``) and ``v_a* = (Lambda(a_p, a_w) - I/2) v_rd + v_ad``,
   ``a = alpha(z)``;
5. the joint-velocity QP of :mod:`dualarm.robot.ik` (``J_r qdot ~ v_rd``,
   ``J_a qdot ~ v_a*``, limits); a failed QP falls back to ``qdot = 0`` and is counted;
6. law step ``z <- step(z, c, dt)`` (zero-order hold) and, in the kinematic loop, the exact
   integration ``q <- q + qdot dt``.

``V = 1/2 |e_p|^2 + 2 (1 - eta_e) + V_p(z_p) + V_w(z_w)`` is recorded.

For speed (a whole tick in ~12 us), steps 1-4, the QP assembly, the unconstrained minimiser,
the law steps and ``V`` run in one compiled kernel, :func:`control_kernel`. It computes the
method only through the compiled core (:mod:`dualarm.core`: quaternions, CTS/ECTS frames and
block, errors, command, relative feedback, law steps, ``V``), the functions the task-space
integrators run too; it reads its parameters from a :data:`~dualarm.robot.tick_types.TICK`
record and writes what it computed into a :data:`~dualarm.robot.tick_types.TICK_INFO` record
(:attr:`ControlTick.info`). Only DAQP (when a bound is active) and a Python relative task run
outside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, NamedTuple

import daqp
import mujoco
import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from dualarm.controller import Controller as TaskController
from dualarm.core import laws as core_laws
from dualarm.core.control import (
    command_channel,
    dot3,
    orientation_error,
    position_error,
)
from dualarm.core.frames import (
    absolute_target_channel,
    cts_orientation,
    ects_block,
    ects_position,
)
from dualarm.core.loop import lyapunov
from dualarm.core.quat import from_matrix, qangle
from dualarm.core.relative import desired_twist, periodic_factor
from dualarm.core.types import GIVEN, PERIODIC
from dualarm.errors import InvalidInputError, ModelError, SolverError
from dualarm.relative import PairState
from dualarm.robot.ik import (
    DAQP_OK,
    IKConfig,
    IKProblem,
    IKWorkspace,
    JointLimits,
    assemble_qp,
    daqp_reason,
    unconstrained_solution,
)
from dualarm.robot.kinematics import cooperative_jacobians_into
from dualarm.robot.tick_types import TICK, TICK_INFO
from dualarm.rotations import Array


# ----------------------------------------------------------------------------- config/state
@dataclass(frozen=True)
class Controller(TaskController):
    """The cooperative controller on a robot: :class:`dualarm.controller.Controller` plus the QP.

    All the attributes of the task-space controller (``p_d`` must be 3-D; a "compensated"
    controller is ``constant(a)`` laws with ``compensate_p = compensate_w = True``), and:

    Attributes:
        ik: QP weights and limit handling.

    """

    ik: IKConfig = field(default_factory=IKConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.dim != 3:
            raise InvalidInputError(
                f"a robot controller needs a 3-D p_d (m, world frame), got {self.p_d!r}")
        if not isinstance(self.ik, IKConfig):
            raise InvalidInputError(f"ik must be an IKConfig, got {self.ik!r}")


class LoopState(NamedTuple):
    """Explicit state of the closed loop: time (s), joints (rad), law states ``z_p, z_w``."""

    t: float
    q: Array
    z_p: float
    z_w: float


class TickInfo(NamedTuple):
    """What one tick computed (all at the tick's pre-step state).

    Attributes:
        qdot: commanded joint velocities (rad/s); zeros after a QP failure.
        z_p: next translation law state.
        z_w: next rotation law state.
        alpha_p: current ``alpha_p``.
        alpha_w: current ``alpha_w``.
        error_p: ``|e_p|`` (m).
        error_w: ``|eps_e|``.
        angle: orientation error angle ``2 atan2(|eps_e|, eta_e)`` (rad).
        rel_pos: relative position error (m) of a :class:`RelativeFeedback` task, else NaN.
        rel_rot: relative orientation error angle (rad) of such a task, else NaN.
        V: Lyapunov function value.
        c_p: coupling ``e_p . v_rd[:3]``.
        c_w: coupling ``eps_e . v_rd[3:]``.
        status: DAQP exit flag (1 optimal; negative: failed, fallback used).
        n_at_bound: active joint-velocity bounds.

    """

    qdot: Array
    z_p: float
    z_w: float
    alpha_p: float
    alpha_w: float
    error_p: float
    error_w: float
    angle: float
    rel_pos: float
    rel_rot: float
    V: float
    c_p: float
    c_w: float
    status: int
    n_at_bound: int

    @property
    def a_p(self) -> float:
        """Former name of :attr:`alpha_p`."""
        return self.alpha_p

    @property
    def a_w(self) -> float:
        """Former name of :attr:`alpha_w`."""
        return self.alpha_w

    @property
    def e_p(self) -> float:
        """Former name of :attr:`error_p`."""
        return self.error_p

    @property
    def eps_e(self) -> float:
        """Former name of :attr:`error_w`."""
        return self.error_w


# ----------------------------------------------------------------------------- kernel
@njit(cache=True, nogil=True)
def _put(dst, src):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    for i in range(len(src)):
        dst[i] = src[i]


@njit(cache=True, nogil=True)
def control_kernel(  # type: ignore[no-untyped-def]
    prm, z_p, z_w, t, jac, dof, site_xpos, site_xmat, v_rd_in, q, lim, J, b, H, L, cb, xsol,
    info,
):  # pragma: no cover - compiled
    """Steps 1-4 and 6 of the module docstring, the QP assembly and ``V``, in place.

    ``prm``: a :data:`~dualarm.robot.tick_types.TICK` array (1 record); ``z_p``, ``z_w``: the
    law states; ``t``: time (s); ``jac``: ``2 x 6 x nv`` site Jacobians ``[jacp; jacr]`` of
    the two tools; ``dof``: the ``n`` dof addresses; ``site_xpos``/``site_xmat``: MuJoCo's
    site poses; ``v_rd_in``: ``v_rd`` of a Python relative task (``GIVEN``); ``q``: joints;
    ``lim``: ``[q_min; q_max; v_max; q_home]``. Writes ``J = [J_r; J_a]``,
    ``b = [v_rd; v_a*]``, ``H``, ``cb = [c; lower; upper]`` and the
    :data:`~dualarm.robot.tick_types.TICK_INFO` record ``info[0]``. If
    ``prm.qp.unconstrained_first``, also tries the unconstrained minimiser into ``xsol``
    (``L`` scratch).

    Returns ``(free, z_p_next, z_w_next, alpha_p, alpha_w, error_p, error_w, angle, rel_pos,
    rel_rot, V, c_p, c_w)`` (the order of :class:`TickInfo`); ``free``: the box holds the
    unconstrained minimiser, which is then the QP's optimum.
    """
    p = prm[0]
    sc = p.controller
    out = info[0]
    lp = sc.law_p
    lw = sc.law_w
    a_p = core_laws.alpha_of(lp.kind, z_p)
    a_w = core_laws.alpha_of(lw.kind, z_w)
    # 1. tool poses, CTS frame, J_r and the exact J_a
    x1 = site_xpos[p.site1]
    x2 = site_xpos[p.site2]
    p1 = (x1[0], x1[1], x1[2])
    p2 = (x2[0], x2[1], x2[2])
    q1 = from_matrix(site_xmat[p.site1])
    q2 = from_matrix(site_xmat[p.site2])
    m, _ = ects_block(q1, q2, 0.5)
    cooperative_jacobians_into(jac[0], jac[1], dof, 0.5, m, J[:6], J[6:])
    p_a = ects_position(p1, p2, 0.5)
    q_a = cts_orientation(q1, q2)
    # 2. errors
    e_p = position_error(sc.p_d, p_a)
    q_e = orientation_error(sc.q_d, q_a)
    eps = (q_e[1], q_e[2], q_e[3])
    # 3. relative task
    f = periodic_factor(t, sc.frequency, sc.phase) if sc.relative == PERIODIC else 0.0
    lin, ang, rel_pos, rel_rot = desired_twist(sc, True, f, p1, q1, p2, q2, v_rd_in)
    c_p = dot3(e_p, lin)
    c_w = dot3(eps, ang)
    # 4. v_a* = (Lambda - I/2) v_rd + v_ad
    v_ap = absolute_target_channel(command_channel(e_p, sc.kp, a_p, lin, sc.compensate_p),
                                   lin, a_p)
    v_aw = absolute_target_channel(command_channel(eps, sc.kw, a_w, ang, sc.compensate_w),
                                   ang, a_w)
    for i in range(3):
        b[i] = lin[i]
        b[3 + i] = ang[i]
        b[6 + i] = v_ap[i]
        b[9 + i] = v_aw[i]
    # 5. the QP (and its unconstrained minimiser)
    qp = p.qp
    assemble_qp(J, b, qp.w_r, qp.w_a, qp.diag, qp.wqk, lim[3], q, lim[:2], lim[2],
                qp.limit_rate, H, cb[0], cb[1:])
    free = False
    if qp.unconstrained_first:
        free = unconstrained_solution(H, cb[0], cb[1], cb[2], L, xsol)
    # 6. law steps (zero-order hold) and what was computed
    z_p_next = core_laws.step(lp.kind, lp.gamma, lp.k, lp.use_abs, z_p, c_p, p.dt)
    z_w_next = core_laws.step(lw.kind, lw.gamma, lw.k, lw.use_abs, z_w, c_w, p.dt)
    _put(out.p1, p1)
    _put(out.q1, q1)
    _put(out.p2, p2)
    _put(out.q2, q2)
    _put(out.p_a, p_a)
    _put(out.q_a, q_a)
    _put(out.e_p, e_p)
    _put(out.q_e, q_e)
    for i in range(6):
        out.v_rd[i] = b[i]
        out.v_a[i] = b[6 + i]
    v = lyapunov(sc, out, z_p, z_w)
    error_p = math.sqrt(dot3(e_p, e_p))
    error_w = math.sqrt(dot3(eps, eps))
    angle = qangle(q_e)
    out.c_p = c_p
    out.c_w = c_w
    out.rel_pos = rel_pos
    out.rel_rot = rel_rot
    out.alpha_p = a_p
    out.alpha_w = a_w
    out.error_p = error_p
    out.error_w = error_w
    out.angle = angle
    out.V = v
    out.z_p = z_p_next
    out.z_w = z_w_next
    out.free = free
    return (free, z_p_next, z_w_next, a_p, a_w, error_p, error_w, angle, rel_pos, rel_rot, v,
            c_p, c_w)


# ----------------------------------------------------------------------------- the tick
class ControlTick:
    """One control tick of a :class:`Controller` on a :class:`DualArmModel`, with buffers.

    Holds its own ``MjData`` for kinematics and scratch arrays only; the loop state is passed
    in and returned (:meth:`command`, :meth:`step`), never kept.

    Args:
        dm: a :class:`dualarm.robot.model.DualArmModel`-like object (``model``,
            ``site_ids``, ``qpos_idx``, ``dof_idx``, ``q_min``, ``q_max``, ``v_max``,
            ``q_home``, ``qpos_home``).
        controller: the controller configuration (a task-space
            :class:`dualarm.controller.Controller` with a 3-D ``p_d`` is accepted too; it
            gets the default :class:`IKConfig`).
        dt: control period (s).
        limits: joint limits (default: the model's).
        unconstrained_first: try the unconstrained minimiser before DAQP (exact: it is the
            QP's optimum whenever the box holds it; see :func:`dualarm.robot.ik.solve_problem`).

    """

    def __init__(
        self,
        dm: Any,
        controller: TaskController,
        dt: float,
        limits: JointLimits | None = None,
        unconstrained_first: bool = True,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise InvalidInputError(f"dt must be a finite number > 0 s, got {dt!r}")
        if not isinstance(controller, TaskController):
            raise InvalidInputError(
                f"controller must be a dualarm.robot.loop.Controller, got {controller!r}")
        self.dm = dm
        self.controller = controller
        self.dt = float(dt)
        self.limits = JointLimits.from_model(dm) if limits is None else limits
        m = dm.model
        self._m = m
        self.data = mujoco.MjData(m)
        self.data.qpos[:] = getattr(dm, "qpos_home", m.qpos0)
        self._sid = (int(dm.site_ids[0]), int(dm.site_ids[1]))
        self._qidx = np.asarray(dm.qpos_idx, dtype=np.intp)
        qs = self._qidx
        self._qslice = (slice(int(qs[0]), int(qs[-1]) + 1)
                        if qs.size and np.all(np.diff(qs) == 1) else None)
        self._dof = np.asarray(dm.dof_idx, dtype=np.int64)
        # persistent views into MjData memory (property access costs ~0.5 us each)
        self._qpos = self.data.qpos
        self._qpos_ctrl = self._qpos[self._qslice] if self._qslice is not None else None
        self._site_xpos = self.data.site_xpos
        self._site_xmat = self.data.site_xmat
        self.n = int(self._qidx.shape[0])
        self._jac = np.zeros((2, 6, m.nv))
        self._jviews = (self._jac[0, :3], self._jac[0, 3:], self._jac[1, :3], self._jac[1, 3:])
        self._q_home = np.array(dm.q_home, dtype=np.float64)
        lim = self.limits
        self._lim = np.stack([lim.q_min, lim.q_max, lim.v_max, self._q_home])
        self.ws = IKWorkspace(self.n)
        self._cb = np.zeros((3, self.n))  # [c; lower; upper]
        self._c, self._lo, self._hi = self._cb[0], self._cb[1], self._cb[2]
        self._info = np.zeros(1, TICK_INFO)
        self._vrd = np.zeros(6)
        cfg = getattr(controller, "ik", None) or IKConfig()
        self._hard = cfg.hard_relative
        prm = np.zeros(1, TICK)
        prm["controller"] = controller.record(frames=True)
        qp = prm["qp"]
        qp["w_r"] = 0.0 if self._hard else cfg.relative_weight
        qp["w_a"] = cfg.absolute_weight
        qp["diag"] = cfg.damping + cfg.posture_weight
        qp["wqk"] = cfg.posture_weight * cfg.posture_gain
        qp["limit_rate"] = cfg.limit_gain / self.dt
        qp["unconstrained_first"] = bool(unconstrained_first and not self._hard)
        prm["site1"], prm["site2"] = self._sid
        prm["dt"] = self.dt
        self._prm = prm
        self._given = bool(prm["controller"]["relative"][0] == GIVEN)
        self._sense = (self.ws.sense_eq if self._hard else self.ws.sense)
        self._bu = np.zeros(self.n + 6)
        self._bl = np.zeros(self.n + 6)
        self._zero = np.zeros(self.n)

    @property
    def params(self) -> np.void:
        """The :data:`~dualarm.robot.tick_types.TICK` record the kernel reads."""
        return self._prm[0]

    @property
    def info(self) -> np.void:
        """The :data:`~dualarm.robot.tick_types.TICK_INFO` record of the last assembled tick.

        A view: the next tick overwrites it (copy it to keep it).
        """
        return self._info[0]

    def initial_state(self, q0: ArrayLike | None = None, t0: float = 0.0) -> LoopState:
        """``LoopState`` at ``q0`` (default: the model's home) with the laws' initial states."""
        q = self._q_home.copy() if q0 is None else np.array(q0, dtype=np.float64)
        if q.shape != (self.n,) or not np.all(np.isfinite(q)):
            raise InvalidInputError(f"q0 must be {self.n} finite joint positions, got {q0!r}")
        c = self.controller
        return LoopState(float(t0), q, c.law_p.initial_state(), c.law_w.initial_state())

    def _kinematics(self, q: Array) -> None:
        d = self.data
        if self._qpos_ctrl is not None:
            self._qpos_ctrl[:] = q
        else:
            self._qpos[self._qidx] = q
        m = self._m
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        jp1, jr1, jp2, jr2 = self._jviews
        mujoco.mj_jacSite(m, d, jp1, jr1, self._sid[0])
        mujoco.mj_jacSite(m, d, jp2, jr2, self._sid[1])

    def problem(self, state: LoopState) -> IKProblem:
        """Assemble (without solving) the QP of the tick at ``state`` (a copy)."""
        self._assemble(state)
        return self._problem_view()

    def _problem_view(self) -> IKProblem:
        ws = self.ws
        if self._hard:
            return IKProblem(ws.H, self._c, self._lo, self._hi, ws.J[:6], ws.b[:6]).copy()
        return IKProblem(ws.H, self._c, self._lo, self._hi, ws.A0, ws.b[:0]).copy()

    def _assemble(self, state: LoopState) -> tuple[Any, ...]:
        q = state.q
        self._kinematics(q)
        if self._given:
            self._relative_velocity(state)
        ws = self.ws
        return control_kernel(  # type: ignore[no-any-return]
            self._prm, float(state.z_p), float(state.z_w), float(state.t), self._jac,
            self._dof, self._site_xpos, self._site_xmat, self._vrd, q, self._lim, ws.J, ws.b,
            ws.H, ws.L, self._cb, ws.x, self._info,
        )

    def _relative_velocity(self, state: LoopState) -> None:
        """Evaluate a Python relative task at the current tool poses."""
        d = self.data
        s1, s2 = self._sid
        ps = PairState(d.site_xpos[s1].copy(), np.array(from_matrix(d.site_xmat[s1])),
                       d.site_xpos[s2].copy(), np.array(from_matrix(d.site_xmat[s2])))
        v = np.asarray(self.controller.relative(state.t, ps), dtype=np.float64)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise InvalidInputError(f"the relative task must return 6 finite values, got {v!r}")
        self._vrd[:] = v

    def command(self, state: LoopState) -> TickInfo:
        """Joint-velocity command and next law states at ``state`` (``state`` is not changed).

        A failed QP gives ``qdot = 0`` and ``status < 0`` (no exception); use
        :meth:`solve` to get the :class:`SolverError`.
        """
        (free, z_p, z_w, a_p, a_w, err_p, err_w, angle, rel_pos, rel_rot, v, c_p,
         c_w) = self._assemble(state)
        status = 1
        nb = 0
        try:
            if free:
                qdot = self.ws.x.copy()
            else:
                qdot, status, nb = self._solve()
        except SolverError as exc:
            qdot = self._zero.copy()
            status = int(getattr(exc, "flag", -1))
        return TickInfo(qdot, z_p, z_w, a_p, a_w, err_p, err_w, angle, rel_pos, rel_rot, v,
                        c_p, c_w, status, nb)

    def _solve(self) -> tuple[Array, int, int]:
        ws = self.ws
        n = self.n
        lo, hi = self._lo, self._hi
        if self._hard:
            bu, bl = self._bu, self._bl
            bu[:n] = hi
            bl[:n] = lo
            bu[n:] = ws.b[:6]
            bl[n:] = ws.b[:6]
            x, _, flag, info = daqp.solve(ws.H, self._c, ws.J[:6], bu, bl, self._sense)
        else:
            x, _, flag, info = daqp.solve(ws.H, self._c, ws.A0, hi, lo, self._sense)
        if flag not in DAQP_OK:
            err = SolverError(f"joint-velocity QP failed: DAQP {daqp_reason(flag)}",
                              self._problem_view())
            err.flag = int(flag)  # type: ignore[attr-defined]
            raise err
        if not math.isfinite(float(x @ x)):
            err = SolverError("joint-velocity QP returned non-finite joint velocities",
                              self._problem_view())
            err.flag = -100  # type: ignore[attr-defined]
            raise err
        np.maximum(x, lo, out=x)
        np.minimum(x, hi, out=x)
        return x, int(flag), int(np.count_nonzero(info["lam"][:n]))

    def solve(self, state: LoopState) -> Array:
        """Joint velocities (rad/s) at ``state``.

        Raises:
            SolverError: the QP failed; ``.problem`` is the :class:`IKProblem` (a copy).

        """
        free = self._assemble(state)[0]
        return self.ws.x.copy() if free else self._solve()[0]

    def step(self, state: LoopState) -> tuple[LoopState, TickInfo]:
        """One kinematic tick: command, then ``q + qdot dt``, ``t + dt`` and the law steps."""
        info = self.command(state)
        q = state.q + info.qdot * self.dt
        return LoopState(state.t + self.dt, q, info.z_p, info.z_w), info


# ----------------------------------------------------------------------------- recording
@dataclass
class Record:
    """Arrays of a closed-loop run, one row per control tick (pre-step values).

    The task-space vocabulary (:data:`dualarm.core.types.SAMPLE`): ``alpha_p``, ``alpha_w``,
    ``error_p`` (``|e_p|``, m), ``error_w`` (``|eps_e|``), ``angle`` (rad), ``V``.
    ``q`` and ``qdot`` are ``(N, n)`` (rad, rad/s); ``status`` holds DAQP exit flags (1 ok,
    < 0 failed: zero velocity was applied); ``fallbacks`` counts the failures;
    ``n_at_bound`` is the number of active velocity bounds per tick. ``q_final`` is the
    configuration after the last tick. ``a_p``, ``a_w``, ``e_p`` and ``eps_e`` are read-only
    aliases (former names).
    """

    t: Array
    q: Array
    qdot: Array
    alpha_p: Array
    alpha_w: Array
    error_p: Array
    error_w: Array
    angle: Array
    rel_pos: Array
    rel_rot: Array
    V: Array
    c_p: Array
    c_w: Array
    status: Array
    n_at_bound: Array
    q_final: Array
    fallbacks: int = 0
    rate_hz: float = 0.0
    mode: str = "kinematic"

    @property
    def a_p(self) -> Array:
        """Former name of :attr:`alpha_p`."""
        return self.alpha_p

    @property
    def a_w(self) -> Array:
        """Former name of :attr:`alpha_w`."""
        return self.alpha_w

    @property
    def e_p(self) -> Array:
        """Former name of :attr:`error_p` (``|e_p|``, m)."""
        return self.error_p

    @property
    def eps_e(self) -> Array:
        """Former name of :attr:`error_w` (``|eps_e|``)."""
        return self.error_w

    @classmethod
    def allocate(cls, n_ticks: int, n: int, rate_hz: float, mode: str) -> Record:
        """Zeroed arrays for ``n_ticks`` ticks of ``n`` joints."""
        z = np.zeros
        return cls(
            t=z(n_ticks), q=z((n_ticks, n)), qdot=z((n_ticks, n)), alpha_p=z(n_ticks),
            alpha_w=z(n_ticks), error_p=z(n_ticks), error_w=z(n_ticks), angle=z(n_ticks),
            rel_pos=z(n_ticks), rel_rot=z(n_ticks), V=z(n_ticks), c_p=z(n_ticks),
            c_w=z(n_ticks), status=z(n_ticks, dtype=np.int32),
            n_at_bound=z(n_ticks, dtype=np.int32), q_final=z(n), fallbacks=0,
            rate_hz=rate_hz, mode=mode,
        )

    def put(self, k: int, t: float, q: Array, info: TickInfo) -> None:
        """Store tick ``k``."""
        self.t[k] = t
        self.q[k] = q
        self.qdot[k] = info.qdot
        self.alpha_p[k] = info.alpha_p
        self.alpha_w[k] = info.alpha_w
        self.error_p[k] = info.error_p
        self.error_w[k] = info.error_w
        self.angle[k] = info.angle
        self.rel_pos[k] = info.rel_pos
        self.rel_rot[k] = info.rel_rot
        self.V[k] = info.V
        self.c_p[k] = info.c_p
        self.c_w[k] = info.c_w
        self.status[k] = info.status
        self.n_at_bound[k] = info.n_at_bound
        if info.status < 0:
            self.fallbacks += 1

    def as_dict(self) -> dict[str, Any]:
        """All fields as a name -> array dict (scalars as 0-d arrays)."""
        return {f.name: np.asarray(getattr(self, f.name)) for f in fields(self)}


def save_npz(record: Record, path: str | Path) -> Path:
    """Write ``record`` to a compressed ``.npz`` atomically (temporary file + ``os.replace``)."""
    from dualarm.io import write_npz

    return write_npz(path, record.as_dict())


# ----------------------------------------------------------------------------- loops
def _n_ticks(rate_hz: float, duration: float) -> int:
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise InvalidInputError(f"rate_hz must be > 0, got {rate_hz!r}")
    if not (math.isfinite(duration) and duration > 0):
        raise InvalidInputError(f"duration must be > 0 s, got {duration!r}")
    return max(1, int(round(duration * rate_hz)))


def run_kinematic(
    dm: Any,
    controller: Controller,
    q0: ArrayLike | None = None,
    rate_hz: float = 500.0,
    duration: float = 5.0,
    limits: JointLimits | None = None,
) -> Record:
    """Kinematic closed loop: ``q <- q + qdot dt`` exactly, ``dt = 1/rate_hz``.

    Args:
        dm: the two-arm model.
        controller: controller configuration.
        q0: initial joints (rad); default the model's home.
        rate_hz: control rate (Hz).
        duration: simulated time (s).
        limits: joint limits (default the model's).

    Returns:
        The :class:`Record` of ``round(duration * rate_hz)`` ticks.

    """
    n_ticks = _n_ticks(rate_hz, duration)
    tick = ControlTick(dm, controller, 1.0 / rate_hz, limits)
    state = tick.initial_state(q0)
    rec = Record.allocate(n_ticks, tick.n, rate_hz, "kinematic")
    for k in range(n_ticks):
        new, info = tick.step(state)
        rec.put(k, state.t, state.q, info)
        state = new
    rec.q_final = state.q.copy()
    return rec


def run_dynamic(
    dm: Any,
    controller: Controller,
    q0: ArrayLike | None = None,
    rate_hz: float = 250.0,
    duration: float = 5.0,
    physics_dt: float = 1e-3,
    limits: JointLimits | None = None,
) -> Record:
    """Dynamic closed loop: MuJoCo ``mj_step`` at ``physics_dt``, control at ``rate_hz``.

    The joint-velocity command is held for ``round(1 / (rate_hz physics_dt))`` physics steps.
    Velocity actuators receive ``ctrl = qdot``; position actuators receive
    ``q_cmd <- q_cmd + qdot dt`` (``q_cmd`` starts at ``q0``). The controller reads the
    measured joint positions each tick; the law states are advanced by the controller.

    Raises:
        ModelError: the model has no actuator per controlled joint, or actuators that are
            neither velocity nor position servos.

    """
    _n_ticks(rate_hz, duration)  # validates both
    if not (math.isfinite(physics_dt) and 0 < physics_dt <= 1.0 / rate_hz):
        raise InvalidInputError(
            f"physics_dt must be in (0, 1/rate_hz = {1.0 / rate_hz}] s, got {physics_dt!r}"
        )
    ratio = 1.0 / (rate_hz * physics_dt)
    if abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise InvalidInputError(
            f"the control period 1/rate_hz = {1.0 / rate_hz:g} s must be a whole number of "
            f"physics steps of {physics_dt:g} s (e.g. rate_hz = "
            f"{1.0 / (max(1, round(ratio)) * physics_dt):g})"
        )
    act = getattr(dm, "actuator_ids", None)
    kind = getattr(dm, "actuator_kind", None)
    if act is None or kind not in ("velocity", "position"):
        raise ModelError(
            f"run_dynamic needs one velocity or position actuator per controlled joint; "
            f"model {getattr(dm, 'name', '?')!r} has actuator kind {kind!r}"
        )
    substeps = max(1, int(round(ratio)))
    dt = substeps * physics_dt
    n_ticks = _n_ticks(1.0 / dt, duration)  # the real control period
    tick = ControlTick(dm, controller, dt, limits)
    state = tick.initial_state(q0)
    model = _copy_model(dm.model)
    model.opt.timestep = physics_dt
    data = mujoco.MjData(model)
    data.qpos[:] = getattr(dm, "qpos_home", model.qpos0)
    qidx = np.asarray(dm.qpos_idx)
    act = np.asarray(act)
    data.qpos[qidx] = state.q
    mujoco.mj_forward(model, data)
    q_cmd = state.q.copy()
    rec = Record.allocate(n_ticks, tick.n, 1.0 / dt, "dynamic")
    for k in range(n_ticks):
        q_meas = data.qpos[qidx].copy()
        state = LoopState(state.t, q_meas, state.z_p, state.z_w)
        info = tick.command(state)
        rec.put(k, state.t, q_meas, info)
        if kind == "velocity":
            data.ctrl[act] = info.qdot
        else:
            q_cmd = q_cmd + info.qdot * dt
            data.ctrl[act] = q_cmd
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        state = LoopState(state.t + dt, q_meas, info.z_p, info.z_w)
    rec.q_final = data.qpos[qidx].copy()
    return rec


def _copy_model(model: mujoco.MjModel) -> mujoco.MjModel:
    import copy

    return copy.deepcopy(model)
