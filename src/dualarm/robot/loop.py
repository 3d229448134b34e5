"""Closed loops of the ECTS controller on a two-arm MuJoCo model (kinematic and dynamic).

One control tick (period ``dt``, state ``q`` (rad), law states ``z_p``, ``z_w``), all in the
**world** frame, twists ``[p_dot; omega]`` (m/s, rad/s), quaternions ``(w, x, y, z)``:

1. kinematics: tool poses ``p_i, Q_i`` and ``6 x n`` Jacobians ``J_i`` (``mj_kinematics``,
   ``mj_comPos``, ``mj_jacSite``); CTS absolute frame ``p_a = (p1 + p2)/2``,
   ``Q_a = Exp(psi/2) (x) Q1`` with ``psi = Log(Q2 (x) Q1^-1)`` (shortest path, equal to
   :func:`dualarm.frames.absolute_frame`); ``J_r = J2 - J1``, exact ``J_a = A1 J1 + A2 J2``
   (the closed form of :mod:`dualarm.robot.kinematics`);
2. errors ``e_p = p_d - p_a``, ``Q_e = Q_d (x) Q_a^-1 = {eta_e, eps_e}`` with ``eta_e >= 0``
   (:func:`dualarm.control.orientation_error`);
3. relative task ``v_rd`` (any :data:`dualarm.relative.RelativeTask`; the paper's
   :class:`~dualarm.relative.RelativeFeedback` runs compiled), couplings
   ``c_p = e_p . v_rd[:3]``, ``c_w = eps_e . v_rd[3:]``;
4. absolute command ``v_ad = [Kp e_p; Kw eps_e]`` (``- (alpha - 1/2) v_rd`` per channel for a
   compensated law) and ``v_a* = (Lambda(a_p, a_w) - I/2) v_rd + v_ad``, ``a = law.alpha(z)``;
5. the joint-velocity QP of :mod:`dualarm.robot.ik` (``J_r qdot ~ v_rd``,
   ``J_a qdot ~ v_a*``, limits); a failed QP falls back to ``qdot = 0`` and is counted;
6. law step ``z <- law.step(z, c, dt)`` (zero-order hold) and, in the kinematic loop, the
   exact integration ``q <- q + qdot dt``.

``V = 1/2 |e_p|^2 + 2 (1 - eta_e) + law_p.lyapunov(z_p) + law_w.lyapunov(z_w)`` is recorded.

For speed (a whole tick in ~25 us), steps 1-4 and the QP assembly run in one compiled
(numba) kernel and the law step in scalar Python; both are tested against the library's
reference functions (:mod:`dualarm.frames`, :mod:`dualarm.control`, :mod:`dualarm.relative`,
:meth:`dualarm.laws.CooperationLaw.step`, :mod:`dualarm.robot.kinematics`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, NamedTuple

import daqp
import mujoco
import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from dualarm._kernels import _qmul
from dualarm.errors import InvalidInputError, ModelError, SolverError
from dualarm.laws import CooperationLaw, symmetric
from dualarm.relative import PairState, RelativeFeedback, RelativeTask
from dualarm.robot.ik import (
    _DAQP_FLAGS,
    _DAQP_OK,
    IKConfig,
    IKProblem,
    IKWorkspace,
    JointLimits,
    _copy_problem,
    assemble_qp,
    unconstrained_solution,
)
from dualarm.robot.kinematics import _ects_block, _mat2quat
from dualarm.rotations import Array

_SMALL = 1e-4  # rad; below it, series replace closed forms (as in robot.kinematics)


# ----------------------------------------------------------------------------- config/state
def _vec(x: float | Sequence[float], n: int, name: str, positive: bool = False) -> Array:
    a = np.asarray(x, dtype=np.float64)
    a = np.full(n, float(a)) if a.ndim == 0 else a.ravel()
    if a.shape != (n,) or not np.all(np.isfinite(a)) or (positive and np.any(a <= 0)):
        cond = "positive" if positive else "finite"
        raise InvalidInputError(f"{name} must be a {cond} scalar or {n} values, got {x!r}")
    return a


@dataclass(frozen=True)
class Controller:
    """Frozen configuration of the cooperative controller (no state).

    Attributes:
        p_d: desired absolute position (m, world frame).
        q_d: desired absolute orientation, unit quaternion ``(w, x, y, z)`` (normalised).
        law_p: translation cooperation law (``a_p``).
        law_w: rotation cooperation law (``a_w``).
        kp: absolute position gain ``Kp`` (1/s), scalar or 3 diagonal values.
        kw: absolute orientation gain ``Kw`` (1/s), scalar or 3 values.
        relative: relative task ``(t, PairState) -> v_rd`` (world-frame twist ``v2 - v1``).
        ik: QP weights and limit handling.

    """

    p_d: tuple[float, ...]
    q_d: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0)
    law_p: CooperationLaw = field(default_factory=symmetric)
    law_w: CooperationLaw = field(default_factory=symmetric)
    kp: float | tuple[float, ...] = 1.0
    kw: float | tuple[float, ...] = 1.0
    relative: RelativeTask = field(default_factory=RelativeFeedback)
    ik: IKConfig = field(default_factory=IKConfig)

    def __post_init__(self) -> None:
        p = _vec(self.p_d, 3, "p_d")
        q = _vec(self.q_d, 4, "q_d")
        nq = float(np.linalg.norm(q))
        if nq < 1e-9:
            raise InvalidInputError(f"q_d must be a nonzero quaternion, got {self.q_d!r}")
        object.__setattr__(self, "p_d", tuple(float(v) for v in p))
        object.__setattr__(self, "q_d", tuple(float(v) for v in q / nq))
        _vec(self.kp, 3, "kp", positive=True)
        _vec(self.kw, 3, "kw", positive=True)
        if not callable(self.relative):
            raise InvalidInputError("relative must be a callable (t, PairState) -> v_rd")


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
        a_p: current ``a_p``.
        a_w: current ``a_w``.
        e_p: ``|e_p|`` (m).
        eps_e: ``|eps_e|``.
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
    a_p: float
    a_w: float
    e_p: float
    eps_e: float
    angle: float
    rel_pos: float
    rel_rot: float
    V: float
    c_p: float
    c_w: float
    status: int
    n_at_bound: int


# ----------------------------------------------------------------------------- kernel
# prm layout (float64): 0-2 p_d, 3-6 q_d, 7-9 kp, 10-12 kw, 13-18 kr, 19-21 offset,
# 22-25 q_rd, 26 compensate_p, 27 compensate_w, 28 w_r, 29 w_a, 30 lambda + w_q,
# 31 w_q k_q, 32 limit_gain / dt, 33 site 1, 34 site 2, 35 feedback task, 36 a_p, 37 a_w,
# 38 try the unconstrained minimiser
_P_LEN = 39
# info layout: 0-2 e_p, 3-5 eps_e, 6 eta_e, 7 c_p, 8 c_w, 9 rel_pos, 10 rel_rot,
# 11-13 p1, 14-17 q1, 18-20 p2, 21-24 q2, 25-27 p_a, 28-31 q_a
_I_LEN = 32


@njit(cache=True, nogil=True)
def control_kernel(
    jac: Array, dof: Any, site_xpos: Array, site_xmat: Array, prm: Array, v_rd_in: Array,
    q: Array, lim: Array, J: Array, b: Array, H: Array, L: Array, cb: Array, xsol: Array,
    info: Array,
) -> bool:  # pragma: no cover - compiled
    """Steps 1-4 of the module docstring and the QP assembly, in place.

    ``jac``: ``2 x 6 x nv`` site Jacobians ``[jacp; jacr]`` of the two tools; ``dof``: the
    ``n`` dof addresses; ``site_xpos``/``site_xmat``: MuJoCo's site poses; ``lim``:
    ``[q_min; q_max; v_max; q_home]``. Writes ``J = [J_r; J_a]``, ``b = [v_rd; v_a*]``,
    ``H``, ``cb = [c; lower; upper]`` and ``info``. If ``prm[38]`` is set, also tries the
    unconstrained minimiser into ``xsol`` (``L`` scratch) and returns whether the box holds it.
    """
    n = dof.shape[0]
    jac1 = jac[0]
    jac2 = jac[1]
    s1 = int(prm[33])
    s2 = int(prm[34])
    xpos1 = site_xpos[s1]
    xpos2 = site_xpos[s2]
    xmat1 = site_xmat[s1]
    xmat2 = site_xmat[s2]
    feedback = prm[35] != 0.0
    a_p = prm[36]
    a_w = prm[37]
    _mat2quat(xmat1, info[14:18])
    _mat2quat(xmat2, info[21:25])
    for i in range(3):
        info[11 + i] = xpos1[i]
        info[18 + i] = xpos2[i]
    q10, q11, q12, q13 = info[14], info[15], info[16], info[17]
    q20, q21, q22, q23 = info[21], info[22], info[23], info[24]
    # psi = Log(Q2 (x) Q1^-1) (world frame) and M = 1/2 J_l(psi/2) J_l(psi)^-1, exact CTS
    mm = np.empty((3, 3))
    px, py, pz = _ects_block(info[14:18], info[21:25], 0.5, mm)
    t2 = px * px + py * py + pz * pz
    t = math.sqrt(t2)
    m00, m01, m02 = mm[0, 0], mm[0, 1], mm[0, 2]
    m10, m11, m12 = mm[1, 0], mm[1, 1], mm[1, 2]
    m20, m21, m22 = mm[2, 0], mm[2, 1], mm[2, 2]
    # Jacobians: J_r = J2 - J1; J_a = [ (J1v + J2v)/2 ; J1w + M (J2w - J1w) ]
    for j in range(n):
        col = dof[j]
        for r in range(6):
            J[r, j] = jac2[r, col] - jac1[r, col]
        for r in range(3):
            J[6 + r, j] = 0.5 * (jac1[r, col] + jac2[r, col])
        d0 = J[3, j]
        d1 = J[4, j]
        d2 = J[5, j]
        J[9, j] = jac1[3, col] + m00 * d0 + m01 * d1 + m02 * d2
        J[10, j] = jac1[4, col] + m10 * d0 + m11 * d1 + m12 * d2
        J[11, j] = jac1[5, col] + m20 * d0 + m21 * d1 + m22 * d2
    # absolute frame: p_a = (p1 + p2)/2, Q_a = Exp(psi/2) (x) Q1
    # Exp(psi/2) as a quaternion: (cos(t/4), sin(t/4) psi / t)
    ht = 0.25 * t
    ks = 0.25 - t2 / 384.0 if t < _SMALL else math.sin(ht) / t
    qa0, qa1, qa2, qa3 = _qmul(math.cos(ht), ks * px, ks * py, ks * pz, q10, q11, q12, q13)
    info[28], info[29], info[30], info[31] = qa0, qa1, qa2, qa3
    for i in range(3):
        pa = 0.5 * (xpos1[i] + xpos2[i])
        info[25 + i] = pa
        info[i] = prm[i] - pa
    # Q_e = Q_d (x) Q_a^-1, eta_e >= 0
    e0, e1, e2, e3 = _qmul(prm[3], prm[4], prm[5], prm[6], qa0, -qa1, -qa2, -qa3)
    if e0 < 0.0:
        e0, e1, e2, e3 = -e0, -e1, -e2, -e3
    info[3], info[4], info[5], info[6] = e1, e2, e3, e0
    # relative task
    if feedback:
        o0, o1, o2 = prm[19], prm[20], prm[21]
        # R1 offset = Q1 (x) [0, o] (x) Q1^-1
        u0, u1, u2, u3 = _qmul(q10, q11, q12, q13, 0.0, o0, o1, o2)
        _, r0, r1, r2 = _qmul(u0, u1, u2, u3, q10, -q11, -q12, -q13)
        ex = xpos1[0] + r0 - xpos2[0]
        ey = xpos1[1] + r1 - xpos2[1]
        ez = xpos1[2] + r2 - xpos2[2]
        g0, g1, g2, g3 = _qmul(q10, q11, q12, q13, prm[22], prm[23], prm[24], prm[25])
        f0, f1, f2, f3 = _qmul(g0, g1, g2, g3, q20, -q21, -q22, -q23)
        if f0 < 0.0:
            f0, f1, f2, f3 = -f0, -f1, -f2, -f3
        b[0] = prm[13] * ex
        b[1] = prm[14] * ey
        b[2] = prm[15] * ez
        b[3] = prm[16] * f1
        b[4] = prm[17] * f2
        b[5] = prm[18] * f3
        info[9] = math.sqrt(ex * ex + ey * ey + ez * ez)
        info[10] = 2.0 * math.atan2(math.sqrt(f1 * f1 + f2 * f2 + f3 * f3), f0)
    else:
        for i in range(6):
            b[i] = v_rd_in[i]
        info[9] = np.nan
        info[10] = np.nan
    cp = info[0] * b[0] + info[1] * b[1] + info[2] * b[2]
    cw = info[3] * b[3] + info[4] * b[4] + info[5] * b[5]
    info[7] = cp
    info[8] = cw
    # v_a* = (Lambda - I/2) v_rd + v_ad, v_ad = [Kp e_p; Kw eps_e] (- (a - 1/2) v_rd if comp.)
    sp = (a_p - 0.5) * (1.0 - prm[26])
    sw = (a_w - 0.5) * (1.0 - prm[27])
    for i in range(3):
        b[6 + i] = sp * b[i] + prm[7 + i] * info[i]
        b[9 + i] = sw * b[3 + i] + prm[10 + i] * info[3 + i]
    c = cb[0]
    bounds = cb[1:]
    assemble_qp(J, b, prm[28], prm[29], prm[30], prm[31], lim[3], q, lim[:2], lim[2],
                prm[32], H, c, bounds)
    if prm[38] != 0.0:
        return unconstrained_solution(H, c, cb[1], cb[2], L, xsol)
    return False


# ----------------------------------------------------------------------------- the tick
class ControlTick:
    """One control tick of :class:`Controller` on a :class:`DualArmModel`, with buffers.

    Holds its own ``MjData`` for kinematics and scratch arrays only; the loop state is passed
    in and returned (:meth:`command`, :meth:`step`), never kept.

    Args:
        dm: a :class:`dualarm.robot.model.DualArmModel`-like object (``model``,
            ``site_ids``, ``qpos_idx``, ``dof_idx``, ``q_min``, ``q_max``, ``v_max``,
            ``q_home``, ``qpos_home``).
        controller: the controller configuration.
        dt: control period (s).
        limits: joint limits (default: the model's).
        unconstrained_first: try the unconstrained minimiser before DAQP (exact: it is the
            QP's optimum whenever the box holds it; see :func:`dualarm.robot.ik.solve_problem`).

    """

    def __init__(
        self,
        dm: Any,
        controller: Controller,
        dt: float,
        limits: JointLimits | None = None,
        unconstrained_first: bool = True,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise InvalidInputError(f"dt must be a finite number > 0 s, got {dt!r}")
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
        self._info = np.zeros(_I_LEN)
        self._vrd = np.zeros(6)
        cfg = controller.ik
        self._hard = cfg.hard_relative
        self._lp = controller.law_p
        self._lw = controller.law_w
        rel = controller.relative
        self._feedback = isinstance(rel, RelativeFeedback)
        prm = np.zeros(_P_LEN)
        prm[0:3] = controller.p_d
        prm[3:7] = controller.q_d
        prm[7:10] = _vec(controller.kp, 3, "kp")
        prm[10:13] = _vec(controller.kw, 3, "kw")
        if isinstance(rel, RelativeFeedback):
            prm[13:19] = _vec(rel.kr, 6, "kr")
            prm[19:22] = (0.0, 0.0, 0.0) if rel.offset is None else _vec(rel.offset, 3, "offset")
            q_rd = np.asarray(rel.q_rd, dtype=np.float64)
            prm[22:26] = q_rd / np.linalg.norm(q_rd)
        prm[26] = 1.0 if controller.law_p.compensates else 0.0
        prm[27] = 1.0 if controller.law_w.compensates else 0.0
        prm[28] = 0.0 if self._hard else cfg.relative_weight
        prm[29] = cfg.absolute_weight
        prm[30] = cfg.damping + cfg.posture_weight
        prm[31] = cfg.posture_weight * cfg.posture_gain
        prm[32] = cfg.limit_gain / self.dt
        prm[33], prm[34] = self._sid
        prm[35] = 1.0 if self._feedback else 0.0
        prm[38] = 1.0 if (unconstrained_first and not self._hard) else 0.0
        self._prm = prm
        self._sense = (self.ws.sense_eq if self._hard else self.ws.sense)
        self._bu = np.zeros(self.n + 6)
        self._bl = np.zeros(self.n + 6)
        self._zero = np.zeros(self.n)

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
            return _copy_problem(IKProblem(ws.H, self._c, self._lo, self._hi, ws.J[:6],
                                           ws.b[:6]))
        return _copy_problem(IKProblem(ws.H, self._c, self._lo, self._hi, ws.A0, ws.b[:0]))

    def _assemble(self, state: LoopState) -> tuple[float, float, bool]:
        q = state.q
        self._kinematics(q)
        prm = self._prm
        a_p = self._lp.alpha_scalar(state.z_p)
        a_w = self._lw.alpha_scalar(state.z_w)
        prm[36] = a_p
        prm[37] = a_w
        if not self._feedback:
            self._kinematics_for_task(state)
        ws = self.ws
        free = control_kernel(
            self._jac, self._dof, self._site_xpos, self._site_xmat, prm, self._vrd, q, self._lim,
            ws.J, ws.b, ws.H, ws.L, self._cb, ws.x, self._info,
        )
        return a_p, a_w, free

    def _kinematics_for_task(self, state: LoopState) -> None:
        """Evaluate a general (Python) relative task at the current tool poses."""
        d = self.data
        s1, s2 = self._sid
        q1 = np.empty(4)
        q2 = np.empty(4)
        mujoco.mju_mat2Quat(q1, d.site_xmat[s1])
        mujoco.mju_mat2Quat(q2, d.site_xmat[s2])
        ps = PairState(d.site_xpos[s1].copy(), d.site_xpos[s2].copy(), q1, q2)
        v = np.asarray(self.controller.relative(state.t, ps), dtype=np.float64)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise InvalidInputError(f"the relative task must return 6 finite values, got {v!r}")
        self._vrd[:] = v

    def command(self, state: LoopState) -> TickInfo:
        """Joint-velocity command and next law states at ``state`` (``state`` is not changed).

        A failed QP gives ``qdot = 0`` and ``status < 0`` (no exception); use
        :meth:`solve` to get the :class:`SolverError`.
        """
        a_p, a_w, free = self._assemble(state)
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
        info = self._info
        c_p = float(info[7])
        c_w = float(info[8])
        dt = self.dt
        lp, lw = self._lp, self._lw
        eta = float(info[6])
        ep = math.sqrt(info[0] ** 2 + info[1] ** 2 + info[2] ** 2)
        en = math.sqrt(info[3] ** 2 + info[4] ** 2 + info[5] ** 2)
        v = (0.5 * ep * ep + 2.0 * (1.0 - eta) + lp.lyapunov_scalar(state.z_p)
             + lw.lyapunov_scalar(state.z_w))
        return TickInfo(
            qdot, lp.step_scalar(state.z_p, c_p, dt), lw.step_scalar(state.z_w, c_w, dt),
            a_p, a_w, ep, en, 2.0 * math.atan2(en, eta), float(info[9]), float(info[10]), v,
            c_p, c_w, status, nb,
        )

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
        if flag not in _DAQP_OK:
            err = SolverError(
                f"joint-velocity QP failed: DAQP {_DAQP_FLAGS.get(int(flag), flag)}",
                self._problem_view(),
            )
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
        free = self._assemble(state)[2]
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

    ``q`` and ``qdot`` are ``(N, n)`` (rad, rad/s); ``status`` holds DAQP exit flags (1 ok,
    < 0 failed: zero velocity was applied); ``fallbacks`` counts the failures;
    ``n_at_bound`` is the number of active velocity bounds per tick. ``q_final`` is the
    configuration after the last tick.
    """

    t: Array
    q: Array
    qdot: Array
    a_p: Array
    a_w: Array
    e_p: Array
    eps_e: Array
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

    @classmethod
    def allocate(cls, n_ticks: int, n: int, rate_hz: float, mode: str) -> Record:
        """Zeroed arrays for ``n_ticks`` ticks of ``n`` joints."""
        z = np.zeros
        return cls(
            t=z(n_ticks), q=z((n_ticks, n)), qdot=z((n_ticks, n)), a_p=z(n_ticks),
            a_w=z(n_ticks), e_p=z(n_ticks), eps_e=z(n_ticks), angle=z(n_ticks),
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
        self.a_p[k] = info.a_p
        self.a_w[k] = info.a_w
        self.e_p[k] = info.e_p
        self.eps_e[k] = info.eps_e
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
