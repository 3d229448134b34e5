"""One control tick of the ECTS controller on a two-arm MuJoCo model.

One tick (period ``dt``, joints ``q`` (rad), law states ``z_p``, ``z_w``), all in the **world**
frame, twists ``[p_dot; omega]`` (m/s, rad/s), quaternions ``(w, x, y, z)``:

1. kinematics: tool poses ``p_i, Q_i`` (``Q_i`` with the branches of MuJoCo's
   ``mju_mat2Quat``) and ``6 x n`` Jacobians ``J_i`` (``mj_kinematics``, ``mj_comPos``,
   ``mj_jacSite``); CTS absolute frame ``p_a = (p1 + p2)/2``,
   ``Q_a = Q1 (x) sqrt(Q1^-1 (x) Q2)``; ``J_r = J2 - J1``, exact
   ``J_a = [(J1_v + J2_v)/2; J1_w + M (J2_w - J1_w)]`` (erratum 2,
   :mod:`dualarm.robot.kinematics`);
2. errors ``e_p = p_d - p_a``, ``Q_e = Q_d (x) Q_a^-1 = {eta_e, eps_e}`` with ``eta_e >= 0``;
3. relative task ``v_rd`` (:class:`~dualarm.relative.RelativeFeedback` and
   :class:`~dualarm.relative.PeriodicRelative` compiled, any other task called in Python);
   couplings ``c_p = e_p . v_rd[:3]``, ``c_w = eps_e . v_rd[3:]``;
4. ``alpha`` from the laws' states (or :mod:`dualarm.control.alpha`), absolute command
   ``v_ad = [Kp e_p; Kw eps_e]`` (``- (alpha - 1/2) v_rd`` on a compensated channel) and
   ``v_a* = (Lambda(a_p, a_w) - I/2) v_rd + v_ad``;
5. the joint-velocity QP of the controller's tasks and limits (:mod:`dualarm.control.qp`),
   weighted or hierarchical; a failed QP falls back to ``qdot = 0`` and is counted;
6. law step ``z <- step(z, c, dt)`` (zero-order hold); the kinematic loop integrates
   ``q <- q + qdot dt`` exactly.

``V = 1/2 |e_p|^2 + 2 (1 - eta_e) + V_p(z_p) + V_w(z_w)`` is recorded.

Steps 1-4, the law steps and ``V`` run in one compiled kernel, :func:`control_kernel`, made
only of the compiled core's functions (:mod:`dualarm.core`), the ones the task-space
integrators run too. It reads a :data:`~dualarm.control.tick_types.TICK` record and writes a
:data:`~dualarm.control.tick_types.TICK_INFO` record (:attr:`ControlTick.info`).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import mujoco
import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from dualarm.control import fused
from dualarm.control.alpha import ManipulabilityRatio, QPAlpha
from dualarm.control.arena import Arena, Records
from dualarm.control.config import IKConfig, JointLimits
from dualarm.control.controller import limit_list, task_levels
from dualarm.control.kernel import control_kernel
from dualarm.control.qp import Assembler, QPProblem, QPSolver, finish
from dualarm.control.stream import TargetLimits
from dualarm.control.tasks.absolute import AbsoluteTask
from dualarm.control.tasks.base import TickContext
from dualarm.control.tasks.relative import RelativeTask
from dualarm.control.tick_types import GOAL_STATE, STREAM_SIZE, TICK, TICK_INFO
from dualarm.controller import Controller as TaskController
from dualarm.core.quat import from_matrix
from dualarm.core.types import (
    GIVEN,
    GIVEN_GOAL,
    GIVEN_RELATIVE,
    GIVEN_SIZE,
    ZOH,
    ZOH_FROZEN,
)
from dualarm.errors import InvalidInputError, SolverError
from dualarm.interrupts import from_signal
from dualarm.relative import PairState
from dualarm.rotations import Array


class LoopState(NamedTuple):
    """Explicit state of the closed loop.

    Attributes:
        t: time (s).
        q: joints (rad).
        z_p, z_w: law states.
        qdot: joint velocities commanded at the previous tick (rad/s), read by an
            acceleration limit; ``None`` for rest.
        branch: the previous tick's relative quaternion ``Q1^-1 (x) Q2`` on the branch the
            loop carries (``docs/math.md#branch``); ``None`` at the first tick, which takes
            the shortest path.
        goal: the streamed target filter's state after the previous tick
            (:data:`~dualarm.control.tick_types.GOAL_STATE`: the filtered goal and its
            twist); ``None`` before the first streamed tick.
    """

    t: float
    q: Array
    z_p: float
    z_w: float
    qdot: Array | None = None
    branch: Array | None = None
    goal: Array | None = None


class TickInfo(NamedTuple):
    """What one tick computed (all at the tick's pre-step state).

    Attributes:
        qdot: commanded joint velocities (rad/s); zeros after a QP failure.
        z_p, z_w: next law states.
        alpha_p, alpha_w: the cooperation parameters at the tick's law states (the V-safe
            step commands with those of the next law states, ``z_p``/``z_w``); with
            :class:`QPAlpha`, the alphas the QP chose.
        error_p: ``|e_p|`` (m); error_w: ``|eps_e|``; angle: ``2 atan2(|eps_e|, eta_e)`` (rad).
        rel_pos, rel_rot: relative position (m) and angle (rad) errors of a
            :class:`RelativeFeedback` task, else NaN.
        V: Lyapunov function value.
        c_p, c_w: couplings ``e_p . v_rd[:3]``, ``eps_e . v_rd[3:]``.
        status: solver flag (1 optimal, 2 soft optimal, 3 a lower hierarchy level could not
            be solved and the levels above were kept; negative: failed, fallback used).
        n_at_bound: joints held at a bound of the QP (position or velocity limit).
        residual_relative, residual_absolute: ``|J_r qdot - v_rd|``, ``|J_a qdot - v_a*|``
            (NaN without such a task).
        n_rows: inequality rows in the QP (e.g. collision pairs within detection).
        branch: the tick's relative quaternion on the carried branch (the next
            :attr:`LoopState.branch`).
        goal: the stream filter's state after the tick (the next :attr:`LoopState.goal`);
            ``None`` unless the goal is streamed.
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
    residual_relative: float = math.nan
    residual_absolute: float = math.nan
    n_rows: int = 0
    branch: Array | None = None
    goal: Array | None = None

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


# ----------------------------------------------------------------------------- the tick
#: Law steps of the robot tick, by name (the task-space integrators' ``discrete`` and
#: ``discrete-frozen``).
LAW_STEPS = {"safe": ZOH, "frozen": ZOH_FROZEN}


def _is3(x: Any) -> bool:
    return type(x) is np.ndarray and x.shape == (3,)  # any real dtype: the writer converts


def _is4(x: Any) -> bool:
    return type(x) is np.ndarray and x.shape == (4,)


def _vector(x: Any, n: int, name: str) -> np.ndarray:
    """``x`` as ``n`` float64 numbers, or an :class:`InvalidInputError` naming it."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (n,):
        raise InvalidInputError(f"{name} must be {n} numbers, got {x!r}")
    return arr


@njit(cache=True, nogil=True)
def _write_target(st, p, q, v, w, put_q):  # type: ignore[no-untyped-def]  # pragma: no cover
    """The stream input from ``p`` (3), ``q`` (4, if ``put_q``), ``v``, ``w`` (3 each).

    Moves the sample counter on. One compiled call: a numpy slice write costs about 0.5 us.
    """
    for i in range(3):
        st[i] = p[i]
        st[7 + i] = v[i]
        st[10 + i] = w[i]
    if put_q:
        for i in range(4):
            st[3 + i] = q[i]
    st[13] += 1.0


def _find(tasks: list[Any], cls: type) -> int:
    for i, t in enumerate(tasks):
        if type(t) is cls:
            return i
    return -1


_weighted_tick = fused.weighted_tick
_new = tuple.__new__
_SOLVED = fused.SOLVED


class ControlTick:
    """One control tick of a :class:`~dualarm.control.controller.Controller` on a model.

    Holds its own ``MjData`` for kinematics and scratch buffers only; the loop state is
    passed in and returned (:meth:`command`, :meth:`step`), never kept.

    Args:
        dm: a :class:`dualarm.robot.model.DualArmModel`.
        controller: the controller (a task-space :class:`dualarm.controller.Controller` with a
            3-D ``p_d`` is accepted too, with the default :class:`IKConfig`).
        dt: control period (s).
        limits: joint position/velocity limits replacing the model's in the default limits.
        unconstrained_first: in the weighted QP, try the unconstrained minimiser first (exact:
            it is the optimum whenever the box holds it and no inequality row is present).
        law_step: ``"safe"`` (default): the V-safe law step, the laws first and the command
            with the new alphas (``docs/math.md#v-safe``); ``"frozen"``: the former step
            (command with the held alphas, then the laws' step).
        target_limits: bounds on a streamed target's speed and acceleration
            (:class:`~dualarm.control.stream.TargetLimits`; default none), used once
            :meth:`set_target` is called.

    The goal is the controller's: fixed, or moving along its ``reference`` (evaluated in
    the compiled tick; a :class:`~dualarm.references.FunctionReference` is called once per
    tick), or streamed (:meth:`set_target`, from the first call on).
    """

    def __init__(
        self,
        dm: Any,
        controller: TaskController,
        dt: float,
        limits: JointLimits | None = None,
        unconstrained_first: bool = True,
        law_step: str = "safe",
        target_limits: TargetLimits | None = None,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise InvalidInputError(f"dt must be a finite number > 0 s, got {dt!r}")
        if not isinstance(controller, TaskController):
            raise InvalidInputError(
                f"controller must be a dualarm.control.Controller, got {controller!r}")
        if controller.dim != 3:
            raise InvalidInputError(
                f"a robot controller needs a 3-D p_d (m, world frame), got {controller.p_d!r}")
        self.dm = dm
        self.controller = controller
        self.dt = float(dt)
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
        self._qpos = self.data.qpos
        self._qpos_ctrl = self._qpos[self._qslice] if self._qslice is not None else None
        self._site_xpos = self.data.site_xpos
        self._site_xmat = self.data.site_xmat
        self.n = int(self._qidx.shape[0])
        # the tick's scratch arrays in one buffer (dualarm.control.arena: one argument of the
        # fused tick's compiled call)
        tar = Arena({"jac": (2, 6, m.nv), "J": (12, self.n), "b": (12,), "given": (GIVEN_SIZE,),
                     "stream": (STREAM_SIZE,)})
        self._jac = tar["jac"]
        self._jviews = (self._jac[0, :3], self._jac[0, 3:], self._jac[1, :3], self._jac[1, 3:])
        self._q_home = np.array(dm.q_home, dtype=np.float64)
        refs = controller.references()
        # the parameters, the output record and the references in one byte buffer (one
        # argument of the fused call: dualarm.control.arena.Records)
        self._records = Records({"prm": (TICK, 1), "info": (TICK_INFO, 1),
                                 "refs": (refs.dtype, refs.shape[0])})
        self._info = self._records["info"]
        self._q_r = self._info["q_r"][0]  # views of fields read every tick (a field lookup
        self._goal_out = self._info["goal_state"][0]  # on the record costs ~1 us)
        self._gv = tar["given"]  # v_rd, goal and relative pose computed in Python
        self._refs = self._records["refs"]
        self._refs[:] = refs
        self._stream = tar["stream"]
        # set_target's fast path (see there)
        self._sample: Any = np.zeros(13).data
        self._stream_mv: Any = self._stream.data
        self._goal0 = np.zeros(GOAL_STATE)  # the filter before the first streamed tick
        self._q_d = np.array(controller.q_d, dtype=np.float64)
        self._zero3 = np.zeros(3)
        self._streaming = False
        self._py_refs = [(ref, at) for ref, at in ((controller.reference, GIVEN_GOAL),
                                                   (controller.relative_trajectory,
                                                    GIVEN_RELATIVE))
                         if ref is not None and not ref.compiled]
        self.J = tar["J"]  # [J_r; J_a]
        self.b = tar["b"]  # [v_rd; v_a*]
        cfg: IKConfig = getattr(controller, "ik", None) or IKConfig()
        self.cooperation = getattr(controller, "cooperation", None)
        qp_alpha = isinstance(self.cooperation, QPAlpha)
        n_var = self.n + (2 if qp_alpha else 0)
        self.ctx = TickContext(dm, self.data, n_var, self._jac, self._dof, self.J, self.b,
                               self._info[0]["v_ad"], self._info[0], self.dt)
        levels = [list(lvl) for lvl in task_levels(controller)]
        R = np.zeros((n_var, n_var))
        if qp_alpha:
            assert isinstance(self.cooperation, QPAlpha)
            R[self.n, self.n] = self.cooperation.rho_p
            R[self.n + 1, self.n + 1] = self.cooperation.rho_w
        self.qp = Assembler(
            self.ctx, levels, list(limit_list(controller, limits)), cfg.damping, R, None,
            QPSolver(hierarchical=cfg.hierarchical, solver=cfg.solver,
                     unconstrained_first=unconstrained_first),
            level_damping=cfg.level_damping,
        )
        tasks = self.qp.tasks
        self._i_rel = _find(tasks, RelativeTask)
        self._i_abs = _find(tasks, AbsoluteTask)
        if law_step not in LAW_STEPS:
            raise InvalidInputError(f"law_step must be one of {sorted(LAW_STEPS)}, got "
                                    f"{law_step!r}")
        self.law_step = law_step
        self._identity4 = np.array([1.0, 0.0, 0.0, 0.0])  # the first tick's "previous" branch
        prm = self._records["prm"]
        prm["controller"] = controller.record(frames=True)
        # the QP resolves the absolute task through the exact Jacobian: the V-safe step
        # predicts the tick with the exact map too
        prm["controller"]["exact_rotation"] = True
        prm["law_step"] = LAW_STEPS[law_step]
        prm["site1"], prm["site2"] = self._sid
        prm["dt"] = self.dt
        if target_limits is None:
            target_limits = TargetLimits()
        if not isinstance(target_limits, TargetLimits):
            raise InvalidInputError(f"target_limits must be a TargetLimits, got "
                                    f"{target_limits!r}")
        self.target_limits = target_limits
        for key in ("max_speed", "max_acceleration", "max_angular_speed",
                    "max_angular_acceleration"):
            prm[key] = getattr(target_limits, key)
        self._prm = prm
        self._given = bool(prm["controller"]["relative"][0] == GIVEN)
        self._zero = np.zeros(self.n)
        self._arms = getattr(dm, "arm_slices", (slice(0, self.n // 2), slice(self.n // 2,
                                                                               self.n)))
        # the one-call weighted tick of the built-in tasks and limits (dualarm.control.fused),
        # or None where the composable path runs
        self._plan = fused.plan(self.qp, self.ctx, tar.offsets, self._records)
        self._fused_args = (self._records.buffer, self._site_xpos, self._site_xmat, tar.buffer,
                            self.qp.arena.buffer, self._plan)
        self._python_inputs = bool(self._given or self._py_refs
                                   or isinstance(self.cooperation, ManipulabilityRatio))
        jp1, jr1, jp2, jr2 = self._jviews
        self._kin = None if self._qpos_ctrl is None else (
            self._qpos_ctrl, mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_jacSite, m,
            self.data, jp1, jr1, jp2, jr2, self._sid[0], self._sid[1])
        self._residuals = self.qp.residuals

    @property
    def fused(self) -> bool:
        """Whether :meth:`command` runs the one-call weighted tick (``control.fused``)."""
        return self._plan is not None

    @property
    def params(self) -> np.void:
        """The :data:`~dualarm.control.tick_types.TICK` record the kernel reads."""
        return self._prm[0]

    @property
    def info(self) -> np.void:
        """The :data:`~dualarm.control.tick_types.TICK_INFO` record of the last tick (a view)."""
        return self._info[0]

    def initial_state(self, q0: ArrayLike | None = None, t0: float = 0.0) -> LoopState:
        """``LoopState`` at ``q0`` (default: the model's home), the laws' initial states, rest."""
        q = self._q_home.copy() if q0 is None else np.array(q0, dtype=np.float64)
        if q.shape != (self.n,) or not np.all(np.isfinite(q)):
            raise InvalidInputError(f"q0 must be {self.n} finite joint positions, got {q0!r}")
        c = self.controller
        return LoopState(float(t0), q, c.law_p.initial_state(), c.law_w.initial_state(),
                         np.zeros(self.n))

    def _kinematics(self, q: Array) -> None:
        """MuJoCo's kinematics of the tick at ``q``: tool poses and Jacobians (in place)."""
        kin = self._kin
        if kin is not None:  # (the calls bound once: about 0.3 us a tick)
            qpos, f_kin, f_com, f_jac, m, d, jp1, jr1, jp2, jr2, s1, s2 = kin
            qpos[...] = q  # (an Ellipsis assignment: 0.15 us, a slice one 0.45 us)
            f_kin(m, d)
            f_com(m, d)
            f_jac(m, d, jp1, jr1, s1)
            f_jac(m, d, jp2, jr2, s2)
            return
        d = self.data
        self._qpos[self._qidx] = q
        m = self._m
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        jp1, jr1, jp2, jr2 = self._jviews
        mujoco.mj_jacSite(m, d, jp1, jr1, self._sid[0])
        mujoco.mj_jacSite(m, d, jp2, jr2, self._sid[1])

    def _assemble(self, state: LoopState) -> tuple[Any, ...]:
        q = state.q
        self._kinematics(q)
        if self._given:
            self._relative_velocity(state)
        if self._py_refs:
            self._python_references(float(state.t))
        z_p, z_w = float(state.z_p), float(state.z_w)
        coop = self.cooperation
        self.ctx.begin(float(state.t), q, self._zero if state.qdot is None else state.qdot)
        if isinstance(coop, ManipulabilityRatio):
            z_p, z_w = coop.alphas(self.ctx.arm_jacobian(1), self.ctx.arm_jacobian(2),
                                   *self._arms)
        r_prev = self._identity4 if state.branch is None else state.branch
        qdot_prev = self._zero if state.qdot is None else state.qdot
        out = control_kernel(
            self._prm, z_p, z_w, float(state.t), self._jac, self._dof, self._site_xpos,
            self._site_xmat, self._gv, r_prev, qdot_prev, self.J, self.b, self._info,
            self._refs, self._stream, self._goal0 if state.goal is None else state.goal,
        )
        if isinstance(coop, QPAlpha):
            r = self.qp.r
            r[self.n] = -out[10]
            r[self.n + 1] = -out[11]
        return out  # type: ignore[no-any-return]

    def problem(self, state: LoopState) -> QPProblem:
        """Assemble (without solving) the QP of the tick at ``state`` (copies)."""
        self._assemble(state)
        self.qp.fill()
        return self.qp.problem()

    def _relative_velocity(self, state: LoopState) -> None:
        d = self.data
        s1, s2 = self._sid
        ps = PairState(d.site_xpos[s1].copy(), np.array(from_matrix(d.site_xmat[s1])),
                       d.site_xpos[s2].copy(), np.array(from_matrix(d.site_xmat[s2])))
        v = np.asarray(self.controller.relative(state.t, ps), dtype=np.float64)
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise InvalidInputError(f"the relative task must return 6 finite values, got {v!r}")
        self._gv[:6] = v

    def _python_references(self, t: float) -> None:
        c = self.controller
        for ref, at in self._py_refs:
            if at == GIVEN_GOAL:
                base, q0 = c.p_d, c.q_d
            else:
                rel = c.relative
                base, q0 = rel.offset_for(3), rel.q_rd  # type: ignore[attr-defined]
            self._gv[at:at + 13] = ref.sample([t], base, q0)[0]

    # -- streamed targets --------------------------------------------------------------
    def set_target(self, p: ArrayLike, q: ArrayLike | None = None, v: ArrayLike | None = None,
                   w: ArrayLike | None = None) -> None:
        """Give the next tick a new target pose (world frame) and, if known, its twist.

        ``p`` (m, 3), ``q`` (unit quaternion ``(w, x, y, z)``; default: keep the last
        target's orientation), ``v`` (m/s) and ``w`` (rad/s): the target's twist, fed
        forward (zero if not given). From the first call on, the tick's goal is the stream,
        filtered by :attr:`target_limits` (:mod:`dualarm.control.stream`); a tick without a
        call since the previous tick counts as a dropped sample (the target holds, zero
        twist). A sample with a non-finite value or a zero quaternion is not an error here
        (the stream is the operator's): the tick rejects it and counts it
        (:attr:`stream_rejected`). Misshaped input is an
        :class:`~dualarm.errors.InvalidInputError`. Costs no rebuild: the values are written
        into the array the compiled tick reads (numpy arrays of the right shape take the
        fast path).
        """
        m = self._sample
        try:
            # the fast path: a memoryview slice assignment copies a float64 vector of the
            # right length (any strides) and refuses anything else (another dtype or length,
            # a list, None) with TypeError or ValueError, so the checks cost nothing (the
            # five copies take about 0.6 us; a compiled call took as long and the shape
            # tests before it 0.6 us more). A refused sample leaves the stream untouched.
            m[0:3] = p
            if q is None:  # keep the last target's orientation (the goal's at the first)
                m[3:7] = self._stream_mv[3:7] if self._streaming else self._q_d
            else:
                m[3:7] = q
            m[7:10] = self._zero3 if v is None else v
            m[10:13] = self._zero3 if w is None else w
        except (TypeError, ValueError):
            pass  # the slow path below converts and checks
        else:
            st = self._stream_mv
            st[0:13] = m
            st[13] = st[13] + 1.0  # the sample counter (a numpy scalar update costs 0.9 us)
            if not self._streaming:
                self._streaming = True
                self._prm[0]["stream"] = True
            return
        if not (_is3(p) and (q is None or _is4(q)) and (v is None or _is3(v))
                and (w is None or _is3(w))):  # the slow path: convert and check
            p = _vector(p, 3, "p")
            q = None if q is None else _vector(q, 4, "q")
            v = None if v is None else _vector(v, 3, "v")
            w = None if w is None else _vector(w, 3, "w")
        z = self._zero3
        if q is not None:
            _write_target(self._stream, p, q, z if v is None else v, z if w is None else w, True)
        else:  # keep the last target's orientation (the goal's at the first sample)
            _write_target(self._stream, p, self._q_d, z if v is None else v,
                          z if w is None else w, not self._streaming)
        if not self._streaming:
            self._streaming = True
            self._prm[0]["stream"] = True

    def stop_stream(self) -> None:
        """Return to the controller's own goal (fixed or its reference) from the next tick."""
        self._streaming = False
        self._prm[0]["stream"] = False

    @property
    def target(self) -> np.ndarray:
        """The stream input the tick reads (a view).

        Layout :data:`~dualarm.control.tick_types.STREAM_SIZE`: the target ``[p, Q, v,
        omega]`` (0-12) and the sample counter (13), which :meth:`set_target` increments.
        """
        return self._stream

    @property
    def moving_goal(self) -> bool:
        """Whether the goal moves (a reference, or a stream once :meth:`set_target` ran)."""
        c = self.controller
        return self._streaming or c.reference is not None

    @property
    def stream_rejected(self) -> int:
        """Streamed samples rejected (non-finite, zero quaternion) up to the last tick."""
        return int(self._info[0]["goal_state"][15])

    def command(self, state: LoopState) -> TickInfo:
        """Joint-velocity command and next law states at ``state`` (``state`` is unchanged).

        A failed QP gives ``qdot = 0`` and ``status < 0`` (no exception); :meth:`solve`
        raises the :class:`SolverError` instead. The default weighted QP runs as one compiled
        call (:mod:`dualarm.control.fused`, :attr:`fused`), any other as the composable
        assembly; both give the same command.
        """
        if self._plan is not None:
            return self._command_fused(state)[0]
        (z_p, z_w, a_p, a_w, err_p, err_w, angle, rel_pos, rel_rot, v, c_p,
         c_w) = self._assemble(state)
        n = self.n
        nb = 0
        res_r = res_a = math.nan
        try:
            res = self.qp.solve()
            x = res.x
            qdot = x[:n].copy() if x.shape[0] > n else x
            status, nb = res.status, res.n_active
            res_r, res_a = self._task_residuals()
            if x.shape[0] > n:
                a_p, a_w = 0.5 + float(x[n]), 0.5 + float(x[n + 1])
                info = self._info[0]
                info["alpha_p"], info["alpha_w"] = a_p, a_w
                # the absolute twist to track at the chosen alphas
                info["v_a"][:3] = info["v_ad"][:3] + (a_p - 0.5) * info["v_rd"][:3]
                info["v_a"][3:] = info["v_ad"][3:] + (a_w - 0.5) * info["v_rd"][3:]
                z_p, z_w = a_p, a_w
        except SolverError as exc:
            qdot = self._zero.copy()
            status = int(getattr(exc, "flag", -1))
        return TickInfo(qdot, z_p, z_w, a_p, a_w, err_p, err_w, angle, rel_pos, rel_rot, v,
                        c_p, c_w, status, nb, res_r, res_a, self.qp.k, self._q_r.copy(),
                        self._goal_out.copy() if self._streaming else None)

    def _command_fused(self, state: LoopState) -> tuple[TickInfo, Array | None]:
        """:meth:`command` through :func:`dualarm.control.fused.weighted_tick`; the next joints.

        The next joints ``q + qdot dt`` are computed in the compiled call (``None`` where the
        Python side made the command).
        """
        q = state.q
        self._kinematics(q)
        z_p, z_w = float(state.z_p), float(state.z_w)
        qdot_prev = self._zero if state.qdot is None else state.qdot
        if self._python_inputs:
            if self._given:
                self._relative_velocity(state)
            if self._py_refs:
                self._python_references(float(state.t))
            if isinstance(self.cooperation, ManipulabilityRatio):
                self.ctx.begin(float(state.t), q, qdot_prev)
                z_p, z_w = self.cooperation.alphas(self.ctx.arm_jacobian(1),
                                                   self.ctx.arm_jacobian(2), *self._arms)
        try:
            (out, code, j, qdot, q_next, res_r, res_a) = _weighted_tick(
                *self._fused_args, q, qdot_prev,
                self._identity4 if state.branch is None else state.branch,
                self._goal0 if state.goal is None else state.goal, float(state.t), z_p, z_w)
        except SystemError as exc:  # a signal handler raised while numba boxed the result
            sig = from_signal(exc)
            if sig is None:
                raise
            raise sig from None  # (the SystemError says nothing more; no cause cycle)
        (z_p, z_w, a_p, a_w, err_p, err_w, angle, rel_pos, rel_rot, v, c_p, c_w) = out
        nb = 0
        if code == _SOLVED:
            status = 1
        else:
            qdot, status, nb = self._fused_fallback(state, code, j)
            q_next = None
            if status > 0:  # (a failed tick has no residuals)
                res_r, res_a = self._task_residuals()
        # (tuple.__new__ builds the named tuple without its Python-level __new__: 0.2 us)
        return _new(TickInfo, (qdot, z_p, z_w, a_p, a_w, err_p, err_w, angle, rel_pos, rel_rot,
                               v, c_p, c_w, status, nb, res_r, res_a, 0, self._q_r.copy(),
                               self._goal_out.copy() if self._streaming else None)), q_next

    def _task_residuals(self) -> tuple[float, float]:
        """The relative and absolute tasks' residuals of the last solve (NaN: no such task)."""
        res = self._residuals
        return (float(res[self._i_rel]) if self._i_rel >= 0 else math.nan,
                float(res[self._i_abs]) if self._i_abs >= 0 else math.nan)

    def _fused_fallback(self, state: LoopState, code: int, j: int) -> tuple[Array, int, int]:
        """The fused tick's other outcomes: DAQP on the assembled QP, or a failure."""
        qp = self.qp
        if code == fused.EMPTY_JOINT:
            return self._zero.copy(), -101, 0
        if code == fused.NEEDS_SOLVER:
            # the composable path's solver on the arrays the kernel assembled (the context is
            # set for the tasks' terms a failure's QPProblem is made of)
            self.ctx.begin(float(state.t), state.q,
                           self._zero if state.qdot is None else state.qdot)
            try:
                res = qp.solve_assembled()
            except SolverError as exc:
                return self._zero.copy(), int(getattr(exc, "flag", -1)), 0
            if finish(qp.A, qp.v, res.x, qp.starts, qp.lower, qp.upper, qp.residuals):
                return res.x, res.status, res.n_active
        return self._zero.copy(), -100, 0

    def solve(self, state: LoopState) -> Array:
        """Joint velocities (rad/s) at ``state``.

        Raises:
            SolverError: the QP failed; ``.problem`` is the :class:`QPProblem` (copies).
        """
        self._assemble(state)
        return self.qp.solve().x[: self.n].copy()

    def step(self, state: LoopState) -> tuple[LoopState, TickInfo]:
        """One kinematic tick: command, then ``q + qdot dt``, ``t + dt`` and the law steps."""
        if self._plan is not None:
            info, q = self._command_fused(state)
            if q is None:
                q = state.q + info.qdot * self.dt
            return _new(LoopState, (state.t + self.dt, q, info.z_p, info.z_w, info.qdot,
                                    info.branch, info.goal)), info
        info = self.command(state)
        q = state.q + info.qdot * self.dt
        return LoopState(state.t + self.dt, q, info.z_p, info.z_w, info.qdot,
                         info.branch, info.goal), info
