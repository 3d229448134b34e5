"""The ``mink`` baseline of a robot sweep: the same task solved the way a mink user would.

mink (https://github.com/kevinzakka/mink, 1.3) has no cooperative (absolute) frame, so a user
who wants the pair at ``(p_d, Q_d)`` while the hands mate writes the goal as poses of the
tools. With the CTS definitions ``p_a = (p1 + p2)/2``, ``Q_a = Q1 (x) sqrt(Q1^-1 (x) Q2)`` and
the mating target ``p2 - p1 = R1 o``, ``Q1^-1 (x) Q2 = Q_rd`` (``o``: ``mating.offset`` in
tool 1's frame), the tool poses that realise both the absolute goal and the mating target,
split symmetrically, are::

    Q1* = Q_d (x) sqrt(Q_rd)^-1        Q2* = Q_d (x) sqrt(Q_rd) = Q1* (x) Q_rd
    p1* = p_d - R1* o / 2              p2* = p_d + R1* o / 2

(:func:`tool_goals`). The task set (what a careful user writes, and the closest to our
symmetric variant):

* the mating as mink's ``RelativeFrameTask`` (tool 2 in tool 1's frame, target
  ``(Q_rd, o)``), weight ``ik.relative_weight`` (1e3: the relative task dominates, as in our
  weighted QP);
* the absolute goal as FrameTasks of both tools toward ``p1*, Q1*`` and ``p2*, Q2*``,
  weight ``ik.absolute_weight / 2`` each: with ``J1 = J_a - J_r/2``, ``J2 = J_a + J_r/2``
  (positions) the two terms sum to ``w_a |J_a qdot - (v1* + v2*)/2|^2 + (w_a/4) |J_r qdot -
  (v2* - v1*)|^2``, our absolute term plus a relative one 4000 times lighter than the mating's.
  For positions the least-squares common motion
  ``(v1 + v2)/2`` then follows ``Kp ((p1* - p1) + (p2* - p2))/2 = Kp (p_d - p_a)``, our
  absolute command; for orientations it does so to first order. (A single FrameTask on
  tool 1 would be master-slave: tool 2 would do the whole mating);
* a ``PostureTask`` toward home (weight ``ik.posture_weight``, gain ``posture_gain dt``) when
  the experiment has one;
* weights as ours: mink's ``cost`` multiplies the residual, so a task's term in its QP is
  ``cost^2 |J qdot - gain e / dt|^2``, while ours is ``w |J qdot - v|^2``
  (:mod:`dualarm.control.qp`);
  every mink cost is therefore ``sqrt(w)`` (:func:`mink_cost`). Until 2026-12-15 the
  baseline passed the weights themselves (and ``w_a`` to each FrameTask): the mating weighed
  1e6 against 2 instead of 1e3 against 1, and mink's absolute position stalled 1-5 mm short
  of the goal;
* limits: ``ConfigurationLimit`` (gain ``ik.limit_gain``, the same box
  ``g (q_max - q)/dt``), ``VelocityLimit`` (the model's ``v_max``) and, when
  ``ik.collision`` is on (the schema's default), ``CollisionAvoidanceLimit`` on the same
  geom pairs as ours (:func:`dualarm.robot.collision.default_pairs`) with the same margin,
  detection distance and gain. mink keeps only pairs that pass MuJoCo's contype/conaffinity
  test, and our models zero the arm geoms' contact bits, so mink gets a copy of the MjModel
  with ``contype = conaffinity = 1`` on those geoms (kinematics unchanged);
* ``solve_ik(..., "daqp", damping=ik.damping)``; ``lm_damping = 0`` (mink's default: our
  QP has no error-scaled damping).

Gains, matched on the linearised error dynamics: mink's task asks for ``gain * error`` per
tick, a velocity ``gain error / dt``; its error is the SE(3) logarithm (full angle ``theta``
for rotations), ours ``K e_p`` for positions but ``K eps`` with ``|eps| = sin(theta/2) ~
theta/2`` for rotations. So the position parts get ``gain = K dt`` and the rotation parts
``gain = K dt / 2`` (with ``K dt`` mink's orientation errors would decay twice as fast as
ours, and its orientation IAE on the demo is half ours for that reason alone). A mink task
has one gain, so every task is split into a position-only and an orientation-only copy
(``Kr`` for the mating, ``Kp`` / ``Kw`` for the tools).

The loop is kinematic at ``rate_hz``: ``q <- q + qdot dt`` (the same exact integration as
our kinematic loop); a QP without solution applies ``qdot = 0`` and is counted as a
fallback, as ours does.

The run is recorded as a :class:`~dualarm.control.record.Record` with our definitions (CTS
absolute frame of the tool poses, :func:`dualarm.frames.carried_absolute_frame`, errors against
``(p_d, Q_d)`` with :func:`dualarm.feedback.orientation_error`, the relative errors of the
mating task, ``V = |e_p|^2/2 + 2 (1 - eta_e)``, couplings ``c_p``, ``c_w`` of the mating
task's ``v_rd``), so :func:`dualarm.experiments.robot.variant_metrics` applies unchanged.
``alpha_p`` and ``alpha_w`` are NaN (mink has no cooperation parameter).
"""

from __future__ import annotations

import copy
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from dualarm.control.record import Record
from dualarm.errors import InvalidInputError
from dualarm.feedback import orientation_error
from dualarm.frames import carried_absolute_frame, carry_branch
from dualarm.robot.kinematics import Kinematics
from dualarm.rotations import Array, quat_conj, quat_mul, quat_positive, quat_pow, quat_rotate

if TYPE_CHECKING:  # pragma: no cover
    from dualarm.experiments.robot.setup import Setup
    from dualarm.robot.model import DualArmModel

MISSING = "the 'mink' baseline needs mink: pip install 'dualarm[bench]'"


def require_mink() -> Any:
    """The ``mink`` module.

    Raises:
        InvalidInputError: mink is not installed (:data:`MISSING`).
    """
    try:
        import mink
    except ImportError:
        raise InvalidInputError(MISSING) from None
    return mink


def tool_goals(p_d: Array, q_d: Array, offset: Array, q_rd: Array) -> tuple[Array, Array,
                                                                              Array, Array]:
    """``(p1*, Q1*, p2*, Q2*)``: the tool poses that realise the goal and the mating.

    Their CTS absolute frame is ``(p_d, Q_d)`` and their relative pose ``(offset, Q_rd)``
    (``offset`` in tool 1's frame; m, quaternions ``(w, x, y, z)``; see the module docstring).
    """
    h = quat_pow(quat_positive(np.asarray(q_rd, dtype=np.float64)), 0.5)
    q1 = quat_positive(quat_mul(q_d, quat_conj(h)))
    q2 = quat_positive(quat_mul(q1, q_rd))
    half = 0.5 * quat_rotate(q1, np.asarray(offset, dtype=np.float64))
    return p_d - half, q1, p_d + half, q2


def mink_cost(weight: float) -> float:
    """The mink ``cost`` of a task of our weight ``w``: ``sqrt(w)`` (module docstring)."""
    return math.sqrt(float(weight))


def mink_model(dm: DualArmModel) -> Any:
    """A copy of the MjModel with ``contype = conaffinity = 1`` on the default pairs' geoms."""
    from dualarm.robot.collision import default_pairs

    model = copy.copy(dm.model)
    geoms = np.unique(default_pairs(dm).ids.ravel())
    model.geom_contype[geoms] = 1
    model.geom_conaffinity[geoms] = 1
    return model


def _se3(mink: Any, p: Array, q: Array) -> Any:
    return mink.SE3(np.concatenate([q, p]))


def run_mink(setup: Setup) -> Record:
    """Run the experiment's task through mink (module docstring); the :class:`Record`.

    Raises:
        InvalidInputError: mink is not installed, or the experiment is in dynamic mode (the
            baseline is kinematic only).
    """
    mink = require_mink()
    cfg = setup.cfg
    if cfg.mode != "kinematic":
        raise InvalidInputError("the 'mink' baseline runs in kinematic mode only")
    dm = setup.dm
    ik = cfg.ik
    dt = 1.0 / cfg.rate_hz
    n_ticks = max(1, int(round(cfg.duration * cfg.rate_hz)))
    s1, s2 = dm.site_names
    offset = np.asarray(setup.relative.offset or (0.0, 0.0, 0.0), dtype=np.float64)
    q_rd = np.asarray(setup.relative.q_rd, dtype=np.float64)
    kr = float(cfg.mating.kr)
    kp, kw = float(cfg.gains.kp), float(cfg.gains.kw)
    p1g, q1g, p2g, q2g = tool_goals(setup.p_d, setup.q_d, offset, q_rd)

    model = mink_model(dm) if ik.collision else dm.model
    conf = mink.Configuration(model, q=np.array(dm.qpos_home))
    # two FrameTasks of weight w_a / 2: with J1, J2 = J_a -/+ J_r / 2 their sum is
    # w_a |J_a qdot - mean|^2 + (w_a / 4) |J_r qdot - diff|^2, our absolute term (module doc)
    wr, w = mink_cost(ik.relative_weight), mink_cost(0.5 * ik.absolute_weight)
    tasks: list[Any] = []
    rel_tasks: list[Any] = []
    frame_tasks: list[tuple[int, Any]] = []
    for pc, oc, gain in ((wr, 0.0, kr * dt), (0.0, wr, 0.5 * kr * dt)):
        rel = mink.RelativeFrameTask(s2, "site", s1, "site", position_cost=pc,
                                     orientation_cost=oc, gain=gain, lm_damping=0.0)
        rel.set_target(_se3(mink, offset, q_rd))
        tasks.append(rel)
        rel_tasks.append(rel)
    for arm, (site, p, q) in enumerate(((s1, p1g, q1g), (s2, p2g, q2g))):
        for pc, oc, gain in ((w, 0.0, kp * dt), (0.0, w, 0.5 * kw * dt)):
            ft = mink.FrameTask(site, "site", position_cost=pc, orientation_cost=oc,
                                gain=gain, lm_damping=0.0)
            ft.set_target(_se3(mink, p, q))
            tasks.append(ft)
            frame_tasks.append((arm, ft))
    # a moving goal or relative pose: the targets are updated every tick, as a mink user
    # does (FrameTask has no velocity feed-forward: mink tracks with feedback alone)
    ts = np.arange(n_ticks) * dt
    goals = (None if setup.reference is None
             else setup.reference.sample(ts, setup.p_d, setup.q_d))
    traj = setup.relative.trajectory
    rel_goals = None if traj is None else traj.sample(ts, offset, q_rd)
    if ik.posture_weight > 0:
        post = mink.PostureTask(model, cost=mink_cost(ik.posture_weight), gain=ik.posture_gain * dt)
        post.set_target(np.array(dm.qpos_home))
        tasks.append(post)
    names = [j for arm in dm.joint_names for j in arm]
    limits: list[Any] = [
        mink.ConfigurationLimit(model, gain=ik.limit_gain),
        mink.VelocityLimit(model, {nm: float(v) for nm, v in zip(names, dm.v_max,
                                                                  strict=True)}),
    ]
    if ik.collision:
        from dualarm.robot.collision import default_pairs

        pairs = default_pairs(dm)
        limits.append(mink.CollisionAvoidanceLimit(
            model, geom_pairs=[([int(a)], [int(b)]) for a, b in pairs.ids],
            gain=ik.collision_gain, minimum_distance_from_collisions=ik.collision_margin,
            collision_detection_distance=ik.collision_detection))

    kin = Kinematics(dm)
    rec = Record.allocate(n_ticks, dm.n_joints, cfg.rate_hz, "kinematic")
    rec.alpha_p[:] = math.nan
    rec.alpha_w[:] = math.nan
    rec.residual_relative = rec.residual_absolute = rec.n_rows = None
    qpos = np.array(dm.qpos_home, dtype=np.float64)
    qidx, didx = np.asarray(dm.qpos_idx), np.asarray(dm.dof_idx)
    q = np.array(setup.q0, dtype=np.float64)
    lo, hi, vmax = dm.q_min, dm.q_max, dm.v_max
    tol = 1e-9
    fallbacks = 0
    branch = None  # the relative quaternion's branch, carried as the tick does
    for k in range(n_ticks):
        qpos[qidx] = q
        conf.update(qpos)
        ks = kin.update(q)
        status = 1
        g_p, g_q, o_k, r_k = setup.p_d, setup.q_d, offset, q_rd
        if goals is not None or rel_goals is not None:
            if goals is not None:
                g_p, g_q = goals[k, :3], goals[k, 3:7]
            if rel_goals is not None:
                o_k, r_k = rel_goals[k, :3], rel_goals[k, 3:7]
                for rel in rel_tasks:
                    rel.set_target(_se3(mink, o_k, r_k))
            tool = tool_goals(g_p, g_q, o_k, r_k)
            for arm, ft in frame_tasks:
                ft.set_target(_se3(mink, tool[2 * arm], tool[2 * arm + 1]))
        try:
            v = mink.solve_ik(conf, tasks, dt, "daqp", damping=ik.damping, limits=limits)
            qdot = np.asarray(v, dtype=np.float64)[didx]
            if not np.all(np.isfinite(qdot)):
                raise ValueError("non-finite solution")
        except (mink.NoSolutionFound, ValueError):
            qdot = np.zeros(dm.n_joints)
            status = -1
            fallbacks += 1
        branch = _put(rec, k, k * dt, q, qdot, status, ks, (g_p, g_q), o_k, r_k, kr, branch)
        if goals is not None:
            rec.put_goal(k, {"p_d": g_p, "q_d": g_q})
        up = ik.limit_gain * (hi - q) / dt
        dn = ik.limit_gain * (lo - q) / dt
        at = (((up < vmax) & (np.abs(qdot - up) <= tol * (1 + np.abs(up))))
              | ((dn > -vmax) & (np.abs(qdot - dn) <= tol * (1 + np.abs(dn))))
              | (np.abs(np.abs(qdot) - vmax) <= tol * vmax))
        rec.n_at_bound[k] = int(np.count_nonzero(at))
        q = q + qdot * dt
    rec.q_final = q.copy()
    rec.fallbacks = fallbacks
    return rec


def _put(rec: Record, k: int, t: float, q: Array, qdot: Array, status: int, ks: Any,
         goal: tuple[Array, Array], offset: Array, q_rd: Array, kr: float,
         branch: Array | None) -> Array:
    """Tick ``k``'s row, with the definitions of the ECTS tick (module docstring).

    ``goal``: ``(p_d, Q_d)`` at this tick; ``offset``, ``q_rd``: the relative pose at this
    tick; ``branch``: the previous tick's relative quaternion (``None`` at the first);
    returns this tick's, so that the absolute frame is the tick's, carried through pi.
    """
    q2 = carry_branch(ks.q1, ks.q2, branch)
    p_a, q_a = carried_absolute_frame(ks.p1, ks.q1, ks.p2, q2, branch)  # q2 already carried
    e_p = goal[0] - p_a
    q_e = orientation_error(goal[1], q_a)
    eps = q_e[1:]
    e_r = ks.p1 + quat_rotate(ks.q1, offset) - ks.p2
    f = quat_positive(quat_mul(quat_mul(ks.q1, q_rd), quat_conj(ks.q2)))
    rec.t[k] = t
    rec.q[k] = q
    rec.qdot[k] = qdot
    rec.error_p[k] = float(np.linalg.norm(e_p))
    rec.error_w[k] = float(np.linalg.norm(eps))
    rec.angle[k] = 2.0 * math.atan2(float(np.linalg.norm(eps)), abs(float(q_e[0])))
    rec.rel_pos[k] = float(np.linalg.norm(e_r))
    rec.rel_rot[k] = 2.0 * math.atan2(float(np.linalg.norm(f[1:])), float(f[0]))
    rec.V[k] = 0.5 * float(e_p @ e_p) + 2.0 * (1.0 - float(q_e[0]))
    rec.c_p[k] = float(e_p @ (kr * e_r))
    rec.c_w[k] = float(eps @ (kr * f[1:]))
    rec.status[k] = status
    return np.asarray(quat_mul(quat_conj(ks.q1), q2))


__all__ = ["MISSING", "mink_cost", "mink_model", "require_mink", "run_mink", "tool_goals"]
