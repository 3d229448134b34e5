"""Cost of one control tick on the default two-Panda model: dualarm vs mink, with collisions.

Five variants, timed side by side in one run (interleaved repeats, best median kept):

* ``weighted``: our default weighted QP (``IKConfig()``): kinematics (mj_kinematics,
  mj_comPos, 2x mj_jacSite) + CTS frames and exact Jacobians + errors + relative task +
  cooperation laws (law 1 + law 3) + QP (box, DAQP; the unconstrained minimiser first) +
  integration ``q += qdot dt``: ``ControlTick.step``; with the null-space posture task,
  on by default (``IKConfig.null_posture_weight``; mink's task set below has no posture);
* ``hierarchy``: ``IKConfig(hierarchical=True)``: strict priorities (limits, relative,
  absolute) as a cascade of DAQP solves (dualarm.control.qp), one compiled call
  (dualarm.control.cascade);
* ``hierarchy_collision``: ``IKConfig(hierarchical=True, collision=True)``: plus the
  velocity-damper ``CollisionLimit`` on ``default_pairs(dm)`` (132 pairs: arm-arm and
  arm-table), margin 0.01 m, detection 0.10 m, gain 0.05;
* ``mink``: mink 1.3 (benchmark-only extra), closest task set: a RelativeFrameTask (tool 2
  in tool 1, cost sqrt(1e3): mink squares its costs, so this is our relative weight 1e3;
  same relative target as ours, task gain ``kr dt`` so that its error decays at our
  ``kr = 1/s``; with mink's default gain 1 the whole error is asked for in one tick and
  DAQP reports no solution) + a FrameTask (tool 1, cost 1, gain 1, target displaced like
  ours) + ConfigurationLimit + VelocityLimit, solver "daqp"; one tick =
  configuration.update(q) + solve_ik + integrate_inplace;
* ``mink_collision``: the same plus ``mink.CollisionAvoidanceLimit`` on the SAME 132 geom
  pairs (passed as ``([g1], [g2])`` id pairs), ``minimum_distance_from_collisions=0.01``,
  ``collision_detection_distance=0.10`` and ``gain=0.05`` (our damper gain; mink's default
  is 0.85). mink drops every pair that fails MuJoCo's contype/conaffinity test when the
  limit is built, and the default model's arm geoms have ``contype = conaffinity = 0``
  (contacts are disabled), so mink would keep none of the pairs: mink therefore gets a
  copy of the MjModel with ``contype = conaffinity = 1`` on the pair geoms (this changes
  nothing in mink's kinematics; the benchmark checks that mink keeps exactly our 132
  pairs).

Two scenarios, each starting at the home configuration (hand distance 0.325 m, closest
pair hand-hand 0.145 m):

* ``far``: today's ``make_controller``: the relative task brings the tools to 0.9 of their
  home distance, the absolute frame moves by (0.08, 0.05, -0.06) m; the hands stay just
  outside the 0.10 m detection distance, collision rows are (almost) never active;
* ``close``: the relative target is 0.5 of the home distance, which would make the hands
  interpenetrate; they enter the detection distance within the first few hundred ticks and the
  collision rows stay active for the rest of the run (the mean number of active rows
  ``info.n_rows`` of ``hierarchy_collision`` is reported, and for mink the number of
  finite rows of its collision constraint, counted in an untimed pass).

Headline figures: ``weighted``, ``hierarchy`` and ``mink`` in ``far`` (as before);
``hierarchy_collision`` and ``mink_collision`` in ``close``. Targets: ``weighted / mink <=
0.2`` and ``hierarchy_collision / mink_collision <= 0.5`` (the former issue's, kept in the
JSON), and issue 22's: ``weighted / mink <= 0.1``, ``weighted <= 2 floor_us`` (below) and
``hierarchy_collision / mink_collision <= 0.25``. All (variant, scenario) figures are printed
and put in the JSON under ``by_scenario``.

Measured in the same run, in every repeat after the variants (best median kept):

* ``floor_us``: what one tick cannot go below on this machine: MuJoCo's kinematics of the
  tick (``mj_kinematics``, ``mj_comPos``, two ``mj_jacSite``; the joints written before the
  clock starts) plus ONE DAQP solve of the weighted tick's own QP (``ControlTick.problem``:
  14 variables, box bounds; ``daqp.solve`` with the arguments the package's ``QPSolver``
  passes), on the states of the ``weighted`` run in ``far``, each timed in a loop of its own
  over those states (the QPs assembled first, untimed); ``floor_us`` is the sum of the two
  medians;
* the breakdown of a tick (``weighted`` in ``far`` and ``hierarchy_collision`` in ``close``):
  the parts of ``ControlTick.command`` timed one by one on the recorded states of the run
  (private methods, the same calls ``command`` makes): the kinematics
  (``ControlTick._kinematics``), the frames, errors and laws (the compiled
  ``control_kernel``: one call, not separable from here), the assembly (``Assembler.fill``:
  tasks and limits, collision rows included; then ``Assembler.weighted``: ``H``, ``c``), the
  solve (``Assembler._solve_weighted``: the unconstrained minimiser first, DAQP if a bound
  is hit; or ``_solve_cascade``) and the rest = the median of ``ControlTick.step`` on the
  same states (each state's step timed just before its parts) minus the parts' medians
  (the Python between the parts, the projection and residuals, ``TickInfo``,
  ``q + qdot dt``, the next ``LoopState``).

Run: .venv/bin/python benchmarks/bench_tick.py [--ticks 6000] [--repeats 3] [--rate 500]
The last line printed is a JSON object with the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections.abc import Callable
from ctypes import c_int
from typing import Any

import _machine  # benchmarks/ is on sys.path when this file is run as a script
import daqp
import mujoco
import numpy as np
from numba import njit

from dualarm import laws
from dualarm.control import Controller, ControlTick, LoopState
from dualarm.control.alpha import ManipulabilityRatio, QPAlpha
from dualarm.control.config import IKConfig
from dualarm.control.fused import weighted_tick
from dualarm.control.linalg import cholesky_solve
from dualarm.control.qp import finish
from dualarm.control.tick import control_kernel
from dualarm.frames import absolute_frame
from dualarm.references import Waypoints
from dualarm.relative import RelativeFeedback
from dualarm.robot.collision import default_pairs, trajectory_clearance
from dualarm.robot.model import load_default
from dualarm.rotations import quat_conj, quat_mul, quat_rotate
from dualarm.sweep.mink_baseline import mink_cost, mink_model

#: Relative target as a fraction of the home tool distance, per scenario.
SCENARIOS = {"far": 0.9, "close": 0.5}
#: Absolute-frame (ours) / tool-1 (mink) displacement of the target (m).
DISPLACEMENT = (0.08, 0.05, -0.06)
#: Gain of the relative task (1/s): ours RelativeFeedback(kr), mink's task gain kr dt.
KR = 1.0
#: Untimed ticks before each timed run.
WARMUP = 300
VARIANTS = ("weighted", "weighted_stream", "weighted_waypoints", "hierarchy",
            "hierarchy_collision", "mink", "mink_collision")
HEADLINE = {"weighted": "far", "hierarchy": "far", "hierarchy_collision": "close",
            "mink": "far", "mink_collision": "close", "weighted_stream": "far",
            "weighted_waypoints": "far"}


#: Issue 22's targets: weighted / floor, weighted / mink, hierarchy_collision / mink_collision.
TARGET_FLOOR = 2.0
TARGET_MINK = 0.1
TARGET_MINK_COLLISION = 0.25
#: The tick breakdown: (variant, scenario) profiled, and the parts in print order.
PROFILED = (("weighted", "far"), ("hierarchy_collision", "close"))
#: The fused weighted tick's parts (dualarm.control.fused: one compiled call after the
#: kinematics), in print order.
FUSED_PARTS = (
    ("kinematics", "kinematics (mj_kinematics, mj_comPos, 2 mj_jacSite)"),
    ("frames_errors_laws", "frames, errors, laws (control_kernel, inside the call)"),
    ("assembly", "assembly: task rows, joint box, H, c, null-space posture (inside)"),
    ("solve", "solve: Cholesky minimiser, projection, residuals (inside)"),
    ("call", "the compiled call's entry and exit (arguments, result)"),
    ("rest", "the rest (Python: the call's set-up, TickInfo, LoopState)"),
)
PARTS = (
    ("kinematics", "kinematics (mj_kinematics, mj_comPos, 2 mj_jacSite)"),
    ("frames_errors_laws", "frames, errors, laws (compiled control_kernel)"),
    ("assembly_fill", "assembly: tasks and limits (Assembler.fill)"),
    ("assembly_hc", "assembly: H, c (Assembler.weighted)"),
    ("solve", "solve"),
    ("rest", "the rest (Python between the parts, projection, TickInfo, q += qdot dt)"),
)


def _cpu() -> str:
    """The CPU model (kept for the scripts that imported it from here)."""
    return _machine.cpu_model()


def _stats(ts: np.ndarray) -> tuple[float, float]:
    return float(np.median(ts) * 1e6), float(np.percentile(ts, 90) * 1e6)


def home_relative(dm):  # type: ignore[no-untyped-def]
    """``(offset, q_rd, p_a, q_a)`` at home: tool 2 in tool 1 and the absolute frame."""
    tick = ControlTick(dm, Controller(p_d=(0.4, 0.0, 0.5)), 0.002)
    tick.command(tick.initial_state())
    info = tick.info
    p1, q1, p2, q2 = info["p1"], info["q1"], info["p2"], info["q2"]
    off = quat_rotate(quat_conj(q1), p2 - p1)
    q_rd = quat_mul(quat_conj(q1), q2)
    p_a, q_a = absolute_frame(p1, q1, p2, q2)
    return off, q_rd, p_a, q_a


def make_controller(dm, ik: IKConfig | None = None, scale: float = 0.9,  # type: ignore[no-untyped-def]
                    kr: float = KR):
    """The benchmark's controller: relative target ``scale`` x the home offset, law 1 + law 3.

    ``kr`` (1/s) is the relative feedback gain; the absolute target is the home absolute frame
    displaced by ``DISPLACEMENT`` (m). Also the controller of benchmarks/bench_faults.py.
    """
    off, q_rd, p_a, q_a = home_relative(dm)
    rel = RelativeFeedback(kr=kr, offset=tuple(off * scale), q_rd=tuple(q_rd))
    return Controller(
        p_d=tuple(p_a + np.array(DISPLACEMENT)), q_d=tuple(q_a),
        law_p=laws.law1(), law_w=laws.law3(), relative=rel, ik=ik or IKConfig(),
    )


class Runner:
    """One variant in one scenario: ``reset()``, ``one()`` (a tick), ``q`` and ``rows()``."""

    one: Callable[[], None]
    reset: Callable[[], None]
    q: Callable[[], np.ndarray]
    rows: Callable[[], int]


def ours(dm, dt: float, ik: IKConfig, scale: float, goal: str = "fixed") -> Runner:  # type: ignore[no-untyped-def]
    """Our tick; ``goal``: ``fixed``, ``stream`` (``set_target`` with a moving target and its
    twist every tick, from precomputed arrays, as a user's loop would) or ``waypoints`` (a
    minimum-jerk reference evaluated inside the compiled tick)."""
    ctrl = make_controller(dm, ik, scale)
    if goal == "waypoints":
        ctrl = dataclasses.replace(ctrl, reference=Waypoints(
            [0.0, 1.0, 2.0, 3.0, 4.0], [[0, 0, 0], [0.05, 0, 0], [0.05, 0.05, 0],
                                        [0, 0.05, 0.02], [0, 0, 0]],
            [[0, 0, 0], [0, 0, 0.2], [0.1, 0, 0.2], [0, 0, 0], [0, 0, 0]]))
    tick = ControlTick(dm, ctrl, dt)
    s0 = tick.initial_state()
    st = [s0]
    last = [0]
    step = tick.step
    k = [0]
    n = 4096
    ts = np.arange(n) * dt
    path_p = np.asarray(ctrl.p_d) + 0.05 * np.stack([np.sin(ts), np.cos(ts) - 1, 0 * ts], 1)
    path_v = 0.05 * np.stack([np.cos(ts), -np.sin(ts), 0 * ts], 1)
    q_d = np.asarray(ctrl.q_d)
    set_target = tick.set_target

    def one() -> None:
        if goal == "stream":
            i = k[0] % n
            set_target(path_p[i], q_d, path_v[i])
            k[0] += 1
        st[0], info = step(st[0])
        last[0] = info.n_rows

    def reset() -> None:
        st[0] = s0

    r = Runner()
    r.one, r.reset, r.q, r.rows = one, reset, lambda: st[0].q, lambda: last[0]
    return r


def mink_runner(dm, dt: float, scale: float, collision: bool, ik: IKConfig) -> Runner:  # type: ignore[no-untyped-def]
    import mink

    model = mink_model(dm)
    s1, s2 = dm.site_names
    q0 = np.array(dm.qpos_home)
    cfg = mink.Configuration(model, q=q0)
    off, q_rd, _, _ = home_relative(dm)
    # gain = kr dt: the relative error decays at our RelativeFeedback's rate kr = 1/s (with
    # mink's default gain 1 the whole error is asked for in one tick and DAQP fails)
    # mink's cost multiplies the residual (its QP term is cost^2 |.|^2), ours is a weight on
    # the square (1e3): the same QP needs cost = sqrt(1e3) (sweep.mink_baseline.mink_cost)
    rel = mink.RelativeFrameTask(s2, "site", s1, "site", position_cost=mink_cost(1e3),
                                 orientation_cost=mink_cost(1e3), gain=KR * dt)
    rel.set_target(mink.SE3(np.r_[q_rd, off * scale]))
    ft = mink.FrameTask(s1, "site", position_cost=1.0, orientation_cost=1.0)
    t1 = cfg.get_transform_frame_to_world(s1, "site")
    ft.set_target(mink.SE3.from_translation(np.array(DISPLACEMENT)) @ t1)
    vel = {name: float(v) for name, v in zip(
        [j for g in dm.joint_names for j in g], dm.v_max, strict=True)}
    limits: list = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, vel)]
    col = None
    if collision:
        pairs = default_pairs(dm)
        col = mink.CollisionAvoidanceLimit(
            model, geom_pairs=[([int(a)], [int(b)]) for a, b in pairs.ids],
            gain=ik.collision_gain,
            minimum_distance_from_collisions=ik.collision_margin,
            collision_detection_distance=ik.collision_detection,
        )
        ours_set = {(min(a, b), max(a, b)) for a, b in pairs.ids.tolist()}
        if set(col.geom_id_pairs) != ours_set:
            raise RuntimeError(f"mink kept {len(col.geom_id_pairs)} of {len(pairs)} pairs")
        limits.append(col)
    tasks = [rel, ft]
    q = cfg.q.copy()

    def one() -> None:
        cfg.update(q)
        v = mink.solve_ik(cfg, tasks, dt, "daqp", damping=1e-6, limits=limits)
        cfg.integrate_inplace(v, dt)
        q[:] = cfg.q

    def reset() -> None:
        q[:] = q0

    def rows() -> int:  # untimed: rows of the collision constraint at the current q
        if col is None:
            return 0
        cfg.update(q)
        return int(np.count_nonzero(np.isfinite(col.compute_qp_inequalities(cfg, dt).h)))

    r = Runner()
    r.one, r.reset, r.q, r.rows = one, reset, lambda: q[dm.qpos_idx], rows
    return r


def make_runner(name: str, dm, dt: float, scale: float) -> Runner:  # type: ignore[no-untyped-def]
    coll = IKConfig(hierarchical=True, collision=True)
    if name == "weighted":
        return ours(dm, dt, IKConfig(), scale)
    if name in ("weighted_stream", "weighted_waypoints"):
        return ours(dm, dt, IKConfig(), scale, name.split("_")[1])
    if name == "hierarchy":
        return ours(dm, dt, IKConfig(hierarchical=True), scale)
    if name == "hierarchy_collision":
        return ours(dm, dt, coll, scale)
    return mink_runner(dm, dt, scale, name == "mink_collision", coll)


def timed(r: Runner, ticks: int) -> np.ndarray:
    r.reset()
    for _ in range(WARMUP):
        r.one()
    r.reset()
    one = r.one
    ts = np.empty(ticks)
    pc = time.perf_counter
    for k in range(ticks):
        t0 = pc()
        one()
        ts[k] = pc() - t0
    return ts


# ------------------------------------------------------------- floor and breakdown
@njit(nogil=True)
def _repeat_fused(reps, recs, sx, sm, tws, qws, plan, q, qd, br, g, t, z_p, z_w):  # type: ignore[no-untyped-def]
    """``reps`` calls of the fused tick at one state (idempotent: same inputs, same writes)."""
    for _ in range(reps):
        weighted_tick(recs, sx, sm, tws, qws, plan, q, qd, br, g, t, z_p, z_w)


@njit(nogil=True)
def _repeat_control(reps, prm, z_p, z_w, t, jac, dof, sx, sm, gv, br, qd, J, b, info, refs,  # type: ignore[no-untyped-def]
                    st, g):
    """``reps`` calls of the control kernel at one state."""
    for _ in range(reps):
        control_kernel(prm, z_p, z_w, t, jac, dof, sx, sm, gv, br, qd, J, b, info, refs, st, g)


@njit(nogil=True)
def _repeat_solve(reps, H, c, lower, upper, L, x, A, v, starts, res):  # type: ignore[no-untyped-def]
    """``reps`` times the fused tick's solve: the Cholesky minimiser, then ``finish``."""
    for _ in range(reps):
        cholesky_solve(H, c, lower, upper, L, x)
        finish(A, v, x, starts, lower, upper, res)


class Profiled:
    """A variant's own ``ControlTick`` and the states of its run (for the floor and the
    breakdown): ``ticks`` states from the initial one, as :func:`timed` runs them."""

    def __init__(self, dm, dt: float, variant: str, scale: float, ticks: int) -> None:  # type: ignore[no-untyped-def]
        ik = {"weighted": IKConfig(), "hierarchy": IKConfig(hierarchical=True),
              "hierarchy_collision": IKConfig(hierarchical=True, collision=True)}[variant]
        tick = ControlTick(dm, make_controller(dm, ik, scale), dt)
        # the breakdown replays the Python of ControlTick._assemble for this controller only
        if tick._given or tick._py_refs or isinstance(tick.cooperation,
                                                      (ManipulabilityRatio, QPAlpha)):
            raise RuntimeError("the breakdown does not cover this controller")
        s = tick.initial_state()
        states = []
        for _ in range(ticks):
            states.append(s)
            s, _ = tick.step(s)
        self.tick, self.states = tick, states
        # the breakdown's calls give the command's joint velocities (checked on a few states)
        for st in states[:: max(1, ticks // 5)]:
            x = self.parts(st)[1]
            qd = tick.command(st).qdot
            if not np.allclose(x[: tick.n], qd, rtol=1e-12, atol=1e-12):
                raise RuntimeError("the breakdown's calls no longer give the tick's command")

    def parts(self, s: LoopState) -> tuple[tuple[float, float, float, float, float], Any]:
        """One tick's parts at ``s`` (s): kinematics, control_kernel, fill, weighted, solve;
        and the solution ``x``."""
        tick = self.tick
        qp = tick.qp
        pc = time.perf_counter
        q = s.q
        t0 = pc()
        tick._kinematics(q)
        t1 = pc()
        qdot_prev = tick._zero if s.qdot is None else s.qdot
        tick.ctx.begin(float(s.t), q, qdot_prev)
        r_prev = tick._identity4 if s.branch is None else s.branch
        goal = tick._goal0 if s.goal is None else s.goal
        z_p, z_w, t = float(s.z_p), float(s.z_w), float(s.t)
        t2 = pc()
        control_kernel(tick._prm, z_p, z_w, t, tick._jac, tick._dof, tick._site_xpos,
                       tick._site_xmat, tick._gv, r_prev, qdot_prev, tick.J, tick.b,
                       tick._info, tick._refs, tick._stream, goal)
        t3 = pc()
        qp.fill()
        t4 = pc()
        if qp.hierarchical:
            t5 = t4
            res = qp._solve_cascade()
        else:
            qp.weighted()
            t5 = pc()
            res = qp._solve_weighted()
        t6 = pc()
        return (t1 - t0, t3 - t2, t4 - t3, t5 - t4, t6 - t5), res.x

    def fused_breakdown(self, reps: int = 40, every: int = 10) -> dict[str, float]:
        """Medians (us) of the fused weighted tick's parts (``FUSED_PARTS``) over every
        ``every``-th state: the kinematics and the compiled call each timed once, and inside
        the call (repeated ``reps`` times in a compiled loop, so without any call overhead)
        the whole kernel, the control kernel alone and the solve alone; the assembly is the
        kernel minus those two, the call's entry and exit the single call minus the kernel,
        the rest the tick's step minus the kinematics and the call."""
        tick = self.tick
        if tick._plan is None:
            raise RuntimeError("the weighted tick does not take the fused path")
        qp = tick.qp
        pc = time.perf_counter
        step = tick.step
        rows = []
        states = self.states[::every]
        for s in states[: max(1, WARMUP // every)]:
            step(s)
        for s in states:
            t0 = pc()
            step(s)
            total = pc() - t0
            q = s.q
            t0 = pc()
            tick._kinematics(q)
            kin = pc() - t0
            qd = tick._zero if s.qdot is None else s.qdot
            br = tick._identity4 if s.branch is None else s.branch
            g = tick._goal0 if s.goal is None else s.goal
            t, z_p, z_w = float(s.t), float(s.z_p), float(s.z_w)
            args = (*tick._fused_args, q, qd, br, g, t, z_p, z_w)
            t0 = pc()
            weighted_tick(*args)
            call = pc() - t0
            t0 = pc()
            _repeat_fused(reps, *args)
            kernel = (pc() - t0) / reps
            t0 = pc()
            _repeat_control(reps, tick._prm, z_p, z_w, t, tick._jac, tick._dof,
                            tick._site_xpos, tick._site_xmat, tick._gv, br, qd, tick.J, tick.b,
                            tick._info, tick._refs, tick._stream, g)
            ctrl = (pc() - t0) / reps
            weighted_tick(*args)  # the assembled QP of this state, then its solve on copies
            H, c, L, x = qp.H.copy(), qp.c.copy(), qp.L.copy(), qp.x.copy()
            res = qp.residuals.copy()
            t0 = pc()
            _repeat_solve(reps, H, c, qp.lower, qp.upper, L, x, qp.A, qp.v, qp.starts, res)
            solve = (pc() - t0) / reps
            rows.append((kin, ctrl, kernel - ctrl - solve, solve, call - kernel,
                         total - kin - call, total))
        med = np.median(np.asarray(rows), axis=0) * 1e6
        names = [p for p, _ in FUSED_PARTS] + ["total"]
        return dict(zip(names, (float(x) for x in med), strict=True))

    def breakdown(self) -> dict[str, float]:
        """Medians (us) of the parts and of ``ControlTick.step`` over the states; one pass,
        each state's step and parts timed one after the other (a shared machine's drift
        then touches both alike)."""
        step = self.tick.step
        parts_of = self.parts
        pc = time.perf_counter
        states = self.states
        for s in states[:WARMUP]:
            step(s)
            parts_of(s)
        total = np.empty(len(states))
        parts = np.empty((len(states), 5))
        for k, s in enumerate(states):
            t0 = pc()
            step(s)
            total[k] = pc() - t0
            parts[k] = parts_of(s)[0]
        med = np.median(parts, axis=0) * 1e6
        out = dict(zip(("kinematics", "frames_errors_laws", "assembly_fill", "assembly_hc",
                        "solve"), (float(x) for x in med), strict=True))
        out["total"] = float(np.median(total) * 1e6)
        out["rest"] = out["total"] - float(med.sum())
        return out

    def floor(self) -> tuple[float, float, float]:
        """Medians (us) of MuJoCo's kinematics and of one DAQP solve of the tick's QP over
        the states, each timed in a loop of its own (the QPs assembled first, untimed), and
        the fraction of states where the unconstrained minimiser holds the box (the tick
        then skips DAQP); one pass."""
        tick = self.tick
        if tick.qp.n_var != 14:
            raise RuntimeError(f"the tick's QP has {tick.qp.n_var} variables, not 14")
        dm = tick.dm
        m = dm.model
        d = mujoco.MjData(m)
        d.qpos[:] = getattr(dm, "qpos_home", m.qpos0)
        qidx = np.asarray(dm.qpos_idx, dtype=np.intp)
        s1, s2 = (int(i) for i in dm.site_ids)
        jac = np.zeros((2, 6, m.nv))
        jp1, jr1, jp2, jr2 = jac[0, :3], jac[0, 3:], jac[1, :3], jac[1, 3:]
        kin_f, com, jsite = mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_jacSite
        pc = time.perf_counter
        n = len(self.states)
        # the tick's QP at every state (copies), as the package's QPSolver passes it to DAQP
        qps = []
        held = 0
        for s in self.states:
            p = tick.problem(s)
            nv, k = p.c.shape[0], p.G.shape[0]
            qps.append((p.H, p.c, p.G, np.concatenate([p.upper, p.h]),
                        np.concatenate([p.lower, np.full(k, -1e30)]),
                        np.zeros(nv + k, dtype=c_int)))
            held += bool(k == 0 and cholesky_solve(p.H, p.c, p.lower, p.upper,
                                                   np.zeros((nv, nv)), np.zeros(nv)))
        kin = np.empty(n)
        for i, s in enumerate(self.states):
            d.qpos[qidx] = s.q  # untimed: the joints
            t0 = pc()
            kin_f(m, d)
            com(m, d)
            jsite(m, d, jp1, jr1, s1)
            jsite(m, d, jp2, jr2, s2)
            kin[i] = pc() - t0
        solve = daqp.solve
        qp = np.empty(n)
        flags = np.empty(n, dtype=np.int64)
        for i, (H, c, G, upper, lower, sense) in enumerate(qps):
            t0 = pc()
            _, _, flag, _ = solve(H, c, G, upper, lower, sense)
            qp[i] = pc() - t0
            flags[i] = flag
        if np.any(flags < 1):
            raise RuntimeError(f"DAQP failed on {np.count_nonzero(flags < 1)} of the tick's QPs")
        return float(np.median(kin) * 1e6), float(np.median(qp) * 1e6), held / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=6000)
    ap.add_argument("--repeats", type=int, default=3, help="interleaved runs; best median kept")
    ap.add_argument("--rate", type=float, default=500.0, help="control rate (Hz)")
    args = ap.parse_args()
    mach = _machine.machine()
    print(_machine.line(mach), flush=True)
    dm = load_default()
    dt = 1.0 / args.rate
    runners = {(v, s): make_runner(v, dm, dt, scale)
               for s, scale in SCENARIOS.items() for v in VARIANTS}
    profiled = {key: Profiled(dm, dt, key[0], SCENARIOS[key[1]], args.ticks) for key in PROFILED}
    best: dict[tuple[str, str], tuple[float, float]] = {}
    parts: dict[tuple[str, str], dict[str, float]] = {}  # the repeat with the fastest total
    floor_kin = floor_qp = float("inf")
    held = 0.0
    for _ in range(args.repeats):
        for key, r in runners.items():
            med, p90 = _stats(timed(r, args.ticks))
            if key not in best or med < best[key][0]:
                best[key] = (med, p90)
        for key, pr in profiled.items():
            b = pr.fused_breakdown() if key == ("weighted", "far") else pr.breakdown()
            if key not in parts or b["total"] < parts[key]["total"]:
                parts[key] = b
        k_us, q_us, held = profiled[("weighted", "far")].floor()
        floor_kin, floor_qp = min(floor_kin, k_us), min(floor_qp, q_us)
    floor_us = floor_kin + floor_qp
    # untimed pass: active collision rows and minimum clearance of every variant
    pairs = default_pairs(dm)
    active: dict[tuple[str, str], dict[str, float]] = {}
    sub = max(1, args.ticks // 1000)
    for s in SCENARIOS:
        for v in VARIANTS:
            r = runners[(v, s)]
            r.reset()
            qs = np.empty((args.ticks, dm.n_joints))
            rows = np.zeros(args.ticks)
            for k in range(args.ticks):
                r.one()
                qs[k] = r.q()
                if v.endswith("collision"):
                    rows[k] = r.rows()
            clr = trajectory_clearance(dm, qs[::sub], pairs)
            active[(v, s)] = {
                "mean_rows": float(rows.mean()),
                "frac_ticks_with_rows": float(np.mean(rows > 0)),
                "min_distance_m": clr.min_distance,
            }
    cpu = _machine.text(mach)
    print(f"{args.ticks} ticks at {args.rate:g} Hz, best median of {args.repeats} interleaved "
          f"runs; {len(pairs)} geom pairs; scenarios: relative target "
          + ", ".join(f"{s} = {k:g} x home distance" for s, k in SCENARIOS.items()))
    for s in SCENARIOS:
        print(f"  scenario {s}:")
        for v in VARIANTS:
            med, p90 = best[(v, s)]
            extra = ""
            if (v, s) in active:
                a = active[(v, s)]
                extra = f"   min clearance {a['min_distance_m'] * 1e3:6.1f} mm"
                if v.endswith("collision"):
                    extra += (f", active rows mean {a['mean_rows']:.2f} "
                              f"({a['frac_ticks_with_rows'] * 100:.0f}% of ticks)")
            mark = " *" if HEADLINE[v] == s else "  "
            print(f"   {mark}{v:20s} median {med:7.1f} us   p90 {p90:7.1f} us{extra}")
    head = {v: best[(v, HEADLINE[v])] for v in VARIANTS}
    r1 = head["weighted"][0] / head["mink"][0]
    r2 = head["hierarchy_collision"][0] / head["mink_collision"][0]
    r1c = best[("weighted", "close")][0] / best[("mink", "close")][0]
    r2f = best[("hierarchy_collision", "far")][0] / best[("mink_collision", "far")][0]
    print("  (* headline figures)")
    print(f"  weighted / mink (far) = {r1:.3f} (1/{1 / r1:.1f}), target <= 0.2: {r1 <= 0.2}"
          f"   [close: {r1c:.3f}]")
    print(f"  hierarchy_collision / mink_collision (close) = {r2:.3f} (1/{1 / r2:.1f}), "
          f"target <= 0.5: {r2 <= 0.5}   [far: {r2f:.3f}]")
    d_stream = head["weighted_stream"][0] - head["weighted"][0]
    d_way = head["weighted_waypoints"][0] - head["weighted"][0]
    print(f"  streamed target - fixed goal = {d_stream:+.2f} us, waypoint reference - fixed goal "
          f"= {d_way:+.2f} us (target: within 1 us)")
    # issue 22: the floor, a tenth of mink, a quarter of mink with collisions; the breakdown
    w_med = head["weighted"][0]
    r_floor = w_med / floor_us
    r_floor_stream = head["weighted_stream"][0] / floor_us
    r_floor_way = head["weighted_waypoints"][0] / floor_us
    print(f"  floor (same run, on the weighted tick's {args.ticks} far states): MuJoCo's "
          f"kinematics {floor_kin:.2f} us + one DAQP solve of the tick's QP (14 variables, "
          f"box) {floor_qp:.2f} us = {floor_us:.2f} us")
    for key in PROFILED:
        b = parts[key]
        fused_key = key == ("weighted", "far")
        daqp_note = (f"; one compiled call after the kinematics (dualarm.control.fused); DAQP "
                     f"runs in {(1 - held) * 100:.0f} % of the ticks, the unconstrained "
                     "minimiser holds the box in the others"
                     if fused_key else "; the cascade of QPs in one compiled call "
                     "(dualarm.control.cascade, DAQP's C solver)")
        print(f"  breakdown of {key[0]} ({key[1]}), median us a tick over the same states, "
              f"the repeat with the fastest total{daqp_note}:")
        for part, label in (FUSED_PARTS if fused_key else PARTS):
            lab = label if part != "solve" or fused_key else (
                "solve (Assembler._solve_cascade)" if key[0].startswith("hierarchy")
                else "solve (Assembler._solve_weighted)")
            print(f"     {lab:74s} {b[part]:7.2f} us  {b[part] / b['total'] * 100:5.1f} %")
        print(f"     {'total (ControlTick.step on the recorded states)':74s} {b['total']:7.2f} us"
              f"   (free-running median {best[key][0]:.2f} us)")
    met_floor = r_floor <= TARGET_FLOOR
    met_mink = r1 <= TARGET_MINK
    met_coll = r2 <= TARGET_MINK_COLLISION
    print("  issue 22's targets:")
    print(f"    weighted / floor = {w_med:.2f} / {floor_us:.2f} = {r_floor:.2f}, target <= "
          f"{TARGET_FLOOR:g}: {'met' if met_floor else 'NOT met'}   [stream {r_floor_stream:.2f},"
          f" waypoints {r_floor_way:.2f}]")
    print(f"    weighted / mink (far) = {r1:.3f} (1/{1 / r1:.1f}), target <= {TARGET_MINK:g}: "
          f"{'met' if met_mink else 'NOT met'}")
    print(f"    hierarchy_collision / mink_collision (close) = {r2:.3f} (1/{1 / r2:.1f}), "
          f"target <= {TARGET_MINK_COLLISION:g}: {'met' if met_coll else 'NOT met'}")
    mean_rows = active[("hierarchy_collision", "close")]["mean_rows"]
    out: dict[str, object] = {}
    for v in VARIANTS:
        out[f"{v}_median_us"] = round(head[v][0], 2)
        out[f"{v}_p90_us"] = round(head[v][1], 2)
    out.update({
        "ratio_weighted_mink": round(r1, 4),
        "ratio_hierarchy_collision_mink_collision": round(r2, 4),
        "target_weighted_mink_met": r1 <= 0.2,
        "target_hierarchy_collision_mink_collision_met": r2 <= 0.5,
        "stream_minus_fixed_us": round(d_stream, 2),
        "waypoints_minus_fixed_us": round(d_way, 2),
        "mean_active_rows": round(mean_rows, 3),
        "mink_collision_mean_active_rows": round(
            active[("mink_collision", "close")]["mean_rows"], 3),
        "headline_scenario": HEADLINE,
        "by_scenario": {
            s: {v: {"median_us": round(best[(v, s)][0], 2), "p90_us": round(best[(v, s)][1], 2),
                    **({k: round(x, 4) for k, x in active[(v, s)].items()}
                       if (v, s) in active else {})}
                for v in VARIANTS}
            for s in SCENARIOS
        },
        "scenarios": SCENARIOS, "n_pairs": len(pairs),
        "ticks": args.ticks, "rate_hz": args.rate, "machine": cpu,
        "floor_us": round(floor_us, 2),
        "floor_kinematics_us": round(floor_kin, 2),
        "floor_daqp_us": round(floor_qp, 2),
        "daqp_fraction_weighted": round(1.0 - held, 4),
        "ratio_weighted_floor": round(r_floor, 4),
        "ratio_weighted_stream_floor": round(r_floor_stream, 4),
        "ratio_weighted_waypoints_floor": round(r_floor_way, 4),
        "target_weighted_floor_met": met_floor,
        "target_weighted_mink_tenth_met": met_mink,
        "target_hierarchy_collision_mink_collision_quarter_met": met_coll,
        "breakdown_us": {f"{v}_{sc}": {k: round(x, 2) for k, x in parts[(v, sc)].items()}
                         for v, sc in PROFILED},
        "machine_info": mach,
    })
    print(json.dumps(out))


if __name__ == "__main__":
    main()
