"""Closed loops of the ECTS controller on the default two-Panda model (dualarm.control)."""

from __future__ import annotations

import dataclasses
import math
import os
import zlib

import numpy as np
import pytest

from dualarm import laws
from dualarm.control import (
    Controller,
    ControlTick,
    LoopState,
    run_dynamic,
    run_kinematic,
    save_npz,
)
from dualarm.control.config import IKConfig, make_limits
from dualarm.control.qp import QPProblem
from dualarm.core.types import GIVEN, PERIODIC
from dualarm.errors import InvalidInputError, SolverError
from dualarm.feedback import absolute_command, orientation_error
from dualarm.frames import absolute_frame, absolute_twist_matrices, disturbance
from dualarm.relative import PairState, RelativeFeedback
from dualarm.robot.kinematics import Kinematics, cooperative_state
from dualarm.robot.model import load_default
from dualarm.rotations import quat_conj, quat_from_rotvec, quat_mul, quat_rotate

# (law_p, law_w, compensate): "compensated" is constant laws with the command compensating
LAW_PAIRS = {
    "symmetric": (laws.symmetric(), laws.symmetric(), False),
    "constant": (laws.constant(1.0), laws.constant(1.0), False),
    "compensated": (laws.constant(0.8), laws.constant(0.2), True),
    "law1+law3": (laws.law1(), laws.law3(), False),
    "law2+law4": (laws.law2(), laws.law4(), False),
}


@pytest.fixture(scope="module")
def dm():
    return load_default()


def _poses(dm, q):
    ks = Kinematics(dm).update(q)
    return ks.p1, ks.q1, ks.p2, ks.q2


def _hold_relative(dm, q, kr=2.0, shrink=1.0, twist=(0.0, 0.0, 0.0)):
    """Relative feedback whose target is the relative pose at ``q`` (offset scaled)."""
    p1, q1, p2, q2 = _poses(dm, q)
    off = quat_rotate(quat_conj(q1), p2 - p1) * shrink
    q_rd = quat_mul(quat_mul(quat_conj(q1), q2), quat_from_rotvec(np.asarray(twist)))
    return RelativeFeedback(kr=kr, offset=tuple(off), q_rd=tuple(q_rd))


def _controller(dm, q, dp=(0.03, 0.02, -0.02), drot=(0.05, -0.04, 0.03), pair="law1+law3",
                shrink=0.9, twist=(0.05, 0.0, -0.04), ik=None, kr=2.0):
    p1, q1, p2, q2 = _poses(dm, q)
    p_a, q_a = absolute_frame(p1, q1, p2, q2)
    lp, lw, compensate = LAW_PAIRS[pair]
    return Controller(
        p_d=tuple(p_a + np.asarray(dp)), q_d=tuple(quat_mul(quat_from_rotvec(drot), q_a)),
        law_p=lp, law_w=lw, relative=_hold_relative(dm, q, kr, shrink, twist),
        compensate_p=compensate, compensate_w=compensate, ik=ik or IKConfig(),
    )


# ------------------------------------------------------------------ compiled pieces = reference
@pytest.mark.parametrize("seed", range(5))
def test_kernel_matches_reference_functions(dm, seed):
    rng = np.random.default_rng(seed)
    q = dm.q_home + rng.uniform(-0.4, 0.4, dm.n_joints)
    q = np.clip(q, dm.q_min, dm.q_max)
    ctrl = _controller(dm, dm.q_home, pair="compensated")
    tick = ControlTick(dm, ctrl, 0.002)
    z_p, z_w = 0.8, 0.2
    tick.command(LoopState(0.0, q, z_p, z_w))
    info, J, b = tick.info, tick.J, tick.b
    ks = Kinematics(dm).update(q)
    cs = cooperative_state(ks)
    np.testing.assert_allclose(J[:6], cs.J_r, atol=1e-12)
    np.testing.assert_allclose(J[6:], cs.J_a, atol=1e-10)
    p_a, q_a = absolute_frame(ks.p1, ks.q1, ks.p2, ks.q2)
    np.testing.assert_allclose(info["p_a"], p_a, atol=1e-12)
    assert min(np.abs(info["q_a"] - q_a).max(), np.abs(info["q_a"] + q_a).max()) < 1e-10
    q_e = orientation_error(ctrl.q_d, q_a)
    np.testing.assert_allclose(info["q_e"][1:], q_e[1:], atol=1e-10)
    assert info["q_e"][0] >= 0.0
    v_rd = ctrl.relative(0.0, PairState(ks.p1, ks.q1, ks.p2, ks.q2))
    np.testing.assert_allclose(b[:6], v_rd, atol=1e-10)
    e_p = np.asarray(ctrl.p_d) - p_a
    v_ad = np.concatenate([
        absolute_command(e_p, 1.0, z_p, v_rd[:3], compensate=True),
        absolute_command(q_e[1:], 1.0, z_w, v_rd[3:], compensate=True),
    ])
    np.testing.assert_allclose(b[6:], disturbance(v_rd, v_ad, z_p, z_w), atol=1e-10)
    # compensated: v_a* = v_ad + (a - 1/2) v_rd = K e exactly
    np.testing.assert_allclose(b[6:], np.r_[e_p, q_e[1:]], atol=1e-10)


# ------------------------------------------------------------------ (a) task-space equivalence
def _task_space_reference(ctrl, p1, q1, p2, q2, dt, n, law_first=True):
    """The paper's task-space model: the two tool frames move with the resolved twists.

    ``law_first``: the robot tick's V-safe ordering (each law steps first and the command
    uses the new alphas; where these gains are, the V-safe step never has to bend the
    law's step back, which the test checks); else the former step's ordering.

    ``v_a* = (Lambda - I/2) v_rd + v_ad``; with the exact CTS map ``v_a = A1 v1 + A2 v2``
    (A1 + A2 = I, commuting), ``v2 - v1 = v_rd`` and ``A1 v1 + A2 v2 = v_a*`` give
    ``v1 = v_a* - A2 v_rd``, ``v2 = v_a* + A1 v_rd`` (linear part: the paper's
    ``v1d = v_ad - (I - Lambda) v_rd``, ``v2d = v_ad + Lambda v_rd``). Zero-order hold over
    ``dt``: ``p += v dt``, ``Q <- Exp(omega dt) (x) Q``; ``z <- law.step(z, c, dt)``.
    """
    lp, lw = ctrl.law_p, ctrl.law_w
    z_p, z_w = lp.initial_state(), lw.initial_state()
    out = np.zeros((n, 4))
    for k in range(n):
        p_a, q_a = absolute_frame(p1, q1, p2, q2)
        e_p = np.asarray(ctrl.p_d) - p_a
        q_e = orientation_error(ctrl.q_d, q_a)
        v_rd = ctrl.relative(k * dt, PairState(p1, q1, p2, q2))
        c_p, c_w = float(e_p @ v_rd[:3]), float(q_e[1:] @ v_rd[3:])
        a_p, a_w = float(lp.alpha(z_p)), float(lw.alpha(z_w))
        # the alphas at the tick's law states (the robot records those)
        out[k] = a_p, a_w, np.linalg.norm(e_p), 2 * math.atan2(np.linalg.norm(q_e[1:]), q_e[0])
        z_p, z_w = float(lp.step(z_p, c_p, dt)), float(lw.step(z_w, c_w, dt))
        if law_first:  # the command's alphas
            a_p, a_w = float(lp.alpha(z_p)), float(lw.alpha(z_w))
        v_ad = np.concatenate([
            absolute_command(e_p, ctrl.kp, a_p, v_rd[:3], ctrl.compensate_p),
            absolute_command(q_e[1:], ctrl.kw, a_w, v_rd[3:], ctrl.compensate_w),
        ])
        v_a = disturbance(v_rd, v_ad, a_p, a_w)
        a1, a2 = absolute_twist_matrices(q1, q2)
        v1 = v_a - a2 @ v_rd
        v2 = v_a + a1 @ v_rd
        p1 = p1 + v1[:3] * dt
        p2 = p2 + v2[:3] * dt
        q1 = quat_mul(quat_from_rotvec(v1[3:] * dt), q1)
        q2 = quat_mul(quat_from_rotvec(v2[3:] * dt), q2)
    return out


@pytest.mark.parametrize("pair", ["law1+law3", "law2+law4", "compensated", "constant"])
def test_joint_loop_reproduces_task_space_model(dm, pair):
    # gains chosen so alpha moves visibly (coupled translation and rotation tasks)
    q0 = dm.q_home
    ctrl = _controller(dm, q0, dp=(0.04, 0.03, -0.03), drot=(0.1, -0.08, 0.06), pair=pair,
                       shrink=0.85, twist=(0.1, 0.0, -0.08))
    rate, T = 1000.0, 1.5
    rec = run_kinematic(dm, ctrl, q0, rate_hz=rate, duration=T)
    assert rec.fallbacks == 0 and rec.n_at_bound.max() == 0
    ref = _task_space_reference(ctrl, *_poses(dm, q0), 1.0 / rate, len(rec.t))
    got = np.stack([rec.alpha_p, rec.alpha_w, rec.error_p, rec.angle], 1)
    err = np.abs(got - ref).max(0)
    scale = np.array([1.0, 1.0, ref[0, 2], ref[0, 3]])
    # O(dt) discretisation difference: the joint loop moves the tools along the arms'
    # nonlinear kinematics during a tick (second-order terms ~ |qdot|^2 dt^2 per tick),
    # the reference along constant twists; plus the soft-task/damping residual (~1e-7).
    # Measured worst (1 kHz): alphas 5e-7 absolute, errors 1.8e-5 relative (500 Hz: about
    # twice that, i.e. first order in dt); tolerances ~10x / ~5x above.
    assert np.all(err / scale < [5e-6, 5e-6, 1e-4, 1e-4]), (pair, err / scale)
    if pair in ("law1+law3", "law2+law4"):
        assert np.ptp(ref[:, 0]) > 1e-3 and np.ptp(ref[:, 1]) > 1e-3  # alphas really move


# ------------------------------------------------------------------ (b) limits, randomised
@pytest.mark.parametrize("pair", list(LAW_PAIRS))
def test_limits_never_exceeded_random_targets(dm, pair):
    rng = np.random.default_rng(zlib.crc32(pair.encode()))
    lim = make_limits(dm.q_min, dm.q_max, dm.v_max)
    worst_q = 0.0
    worst_v = 0.0
    hits = 0
    for _ in range(3):
        q0 = rng.uniform(dm.q_min, dm.q_max)
        ctrl = _controller(dm, q0, dp=rng.uniform(-1.5, 1.5, 3), drot=rng.uniform(-2, 2, 3),
                           pair=pair, shrink=float(rng.uniform(0.2, 2.0)),
                           twist=rng.uniform(-1, 1, 3), kr=5.0)
        ctrl = dataclasses.replace(ctrl, kp=4.0, kw=4.0)
        rec = run_kinematic(dm, ctrl, q0, rate_hz=200.0, duration=4.0, limits=lim)
        qs = np.vstack([rec.q, rec.q_final])
        worst_q = max(worst_q, float(np.max(np.maximum(lim.q_min - qs, qs - lim.q_max))))
        worst_v = max(worst_v, float(np.max(np.abs(rec.qdot) - lim.v_max)))
        hits += int(rec.n_at_bound.sum())
        assert rec.fallbacks == 0
    assert worst_q <= 1e-6, worst_q
    assert worst_v <= 1e-12, worst_v
    assert hits > 0  # the targets really drive joints into their limits


# ------------------------------------------------------------------ (c) Lyapunov
@pytest.mark.parametrize("pair", list(LAW_PAIRS))
@pytest.mark.parametrize("rate", [100.0, 1000.0])
def test_lyapunov_non_increasing_without_limits(dm, pair, rate):
    ctrl = _controller(dm, dm.q_home, pair=pair)
    rec = run_kinematic(dm, ctrl, dm.q_home, rate_hz=rate, duration=3.0)
    assert rec.n_at_bound.max() == 0 and rec.fallbacks == 0
    dv = np.diff(rec.V)
    # tolerance: the soft relative task (w_r = 1e3) and the damping (1e-6) leave a task
    # residual ~1e-7 of the commanded twists, and the ZOH tick a second-order term.
    assert dv.max() <= 1e-9 * max(1.0, rec.V[0]), dv.max()
    assert rec.V[-1] < 0.3 * rec.V[0]


# ------------------------------------------------------------------ (d) failures
def _infeasible_controller(dm):
    return _controller(dm, dm.q_home, pair="law1+law3", shrink=0.5, kr=20.0,
                       ik=IKConfig(hard_relative=True))


def test_forced_failure_raises_solver_error_with_problem(dm):
    tiny = make_limits(dm.q_min, dm.q_max, np.full(dm.n_joints, 1e-4))
    tick = ControlTick(dm, _infeasible_controller(dm), 0.002, limits=tiny)
    st = tick.initial_state()
    with pytest.raises(SolverError) as exc:
        tick.solve(st)
    prob = exc.value.problem
    assert isinstance(prob, QPProblem) and prob.A_eq.shape == (6, dm.n_joints)
    assert np.all(prob.upper <= 1e-4)
    qp = prob.to_qpsolvers()
    np.testing.assert_array_equal(qp.A, prob.A_eq)
    np.testing.assert_array_equal(qp.ub, prob.upper)


def test_closed_loop_falls_back_to_zero_velocity(dm):
    tiny = make_limits(dm.q_min, dm.q_max, np.full(dm.n_joints, 1e-4))
    rec = run_kinematic(dm, _infeasible_controller(dm), rate_hz=100.0, duration=0.2,
                        limits=tiny)
    assert rec.fallbacks == len(rec.t) and np.all(rec.status < 0)
    assert np.all(rec.qdot == 0.0)
    np.testing.assert_array_equal(rec.q_final, dm.q_home)
    # alpha is controller state: it keeps adapting during the fallback
    assert np.ptp(rec.alpha_p) > 0.0


def test_soft_relative_never_fails_where_hard_does(dm):
    # same infeasible situation, soft relative task: QP solved every tick
    tiny = make_limits(dm.q_min, dm.q_max, np.full(dm.n_joints, 1e-4))
    ctrl = _controller(dm, dm.q_home, pair="law1+law3", shrink=0.5, kr=20.0)
    rec = run_kinematic(dm, ctrl, rate_hz=100.0, duration=0.2, limits=tiny)
    assert rec.fallbacks == 0 and rec.n_at_bound.max() > 0


# ------------------------------------------------------------------ dynamic loop and I/O
def test_dynamic_loop_converges_within_limits(dm):
    ctrl = _controller(dm, dm.q_home, pair="law2+law4")
    rec = run_dynamic(dm, ctrl, rate_hz=250.0, duration=4.0)
    kin = run_kinematic(dm, ctrl, rate_hz=250.0, duration=4.0)
    assert rec.fallbacks == 0
    # the orientation error decays at Kw/2 (eps_e = sin(angle/2)): ~exp(-2) in 4 s
    for name in ("error_p", "angle", "rel_pos", "rel_rot"):
        d, k = getattr(rec, name), getattr(kin, name)
        assert d[-1] < 0.2 * d[0], name
        # velocity servos (kv 10-40, joint damping) lag the kinematic loop a little
        assert d[-1] < 1.5 * k[-1] + 1e-6, name
    assert np.all(rec.q >= dm.q_min - 1e-3) and np.all(rec.q <= dm.q_max + 1e-3)


def test_save_npz_atomic_roundtrip(dm, tmp_path):
    rec = run_kinematic(dm, _controller(dm, dm.q_home), rate_hz=100.0, duration=0.1)
    path = save_npz(rec, tmp_path / "run.npz")
    assert os.listdir(tmp_path) == ["run.npz"]
    with np.load(path) as f:
        np.testing.assert_array_equal(f["q"], rec.q)
        assert int(f["fallbacks"]) == rec.fallbacks
        np.testing.assert_array_equal(f["V"], rec.V)


def test_dynamic_loop_rejects_a_control_period_that_is_not_whole_physics_steps():
    dm = load_default()
    ctrl = Controller(p_d=(0.5, 0.0, 0.4))
    with pytest.raises(InvalidInputError, match="whole number"):
        run_dynamic(dm, ctrl, rate_hz=400.0, duration=0.1, physics_dt=0.0024)
    rec = run_dynamic(dm, ctrl, rate_hz=250.0, duration=0.2, physics_dt=1e-3)
    assert rec.t.size == 50 and rec.rate_hz == pytest.approx(250.0)


# ------------------------------------------------------------------ relative tasks, records, types
def test_python_relative_task_matches_the_compiled_one(dm):
    ctrl = _controller(dm, dm.q_home, pair="law2+law4")
    task = ctrl.relative
    wrapped = dataclasses.replace(ctrl, relative=lambda t, s: task(t, s))  # a Python callable
    a = run_kinematic(dm, ctrl, rate_hz=250.0, duration=0.5)
    b = run_kinematic(dm, wrapped, rate_hz=250.0, duration=0.5)
    np.testing.assert_allclose(b.q, a.q, atol=1e-12)
    np.testing.assert_allclose(b.alpha_p, a.alpha_p, atol=1e-12)
    assert np.all(np.isnan(b.rel_pos)) and np.all(np.isfinite(a.rel_pos))


def test_periodic_relative_task_is_compiled_and_matches_python(dm):
    from dualarm.relative import PeriodicRelative

    per = PeriodicRelative((0.02, 0.0, 0.01, 0.0, 0.1, 0.0), frequency=1.0, phase=0.3)
    ctrl = dataclasses.replace(_controller(dm, dm.q_home), relative=per)
    wrapped = dataclasses.replace(ctrl, relative=lambda t, s: per(t, s))
    assert ControlTick(dm, ctrl, 0.004).params["controller"]["relative"] == PERIODIC
    assert ControlTick(dm, wrapped, 0.004).params["controller"]["relative"] == GIVEN
    a = run_kinematic(dm, ctrl, rate_hz=250.0, duration=0.5)
    b = run_kinematic(dm, wrapped, rate_hz=250.0, duration=0.5)
    np.testing.assert_allclose(b.q, a.q, atol=1e-12)
    np.testing.assert_allclose(b.c_p, a.c_p, atol=1e-12)


def test_tick_info_record_and_aliases(dm):
    ctrl = _controller(dm, dm.q_home, pair="law1+law3")
    tick = ControlTick(dm, ctrl, 0.002)
    st = tick.initial_state()
    info = tick.command(st)
    rec = tick.info
    for name in ("alpha_p", "alpha_w", "error_p", "error_w", "angle", "V", "c_p", "c_w",
                 "z_p", "z_w"):
        assert rec[name] == getattr(info, name), name
    assert (info.a_p, info.a_w, info.e_p, info.eps_e) == (
        info.alpha_p, info.alpha_w, info.error_p, info.error_w)
    assert info.z_p == float(ctrl.law_p.step(st.z_p, info.c_p, 0.002))
    assert tick.params["controller"]["kp"].tolist() == list(ctrl.kp)
    r = run_kinematic(dm, ctrl, rate_hz=100.0, duration=0.05)
    assert r.a_p is r.alpha_p and r.a_w is r.alpha_w
    assert r.e_p is r.error_p and r.eps_e is r.error_w


def test_robot_controller_is_the_task_space_controller_with_a_3d_target():
    from dualarm.controller import Controller as TaskController

    ctrl = Controller(p_d=(0.5, 0.0, 0.4), law_p=laws.constant(0.7), compensate_p=True)
    assert isinstance(ctrl, TaskController) and isinstance(ctrl.ik, IKConfig)
    with pytest.raises(InvalidInputError, match="3-D p_d"):
        Controller(p_d=(0.5, 0.0))
    with pytest.raises(InvalidInputError, match="IKConfig"):
        Controller(p_d=(0.5, 0.0, 0.4), ik=None)


def test_a_start_outside_the_joint_limits_is_refused():
    """Every QP from there is infeasible and the arms would never move: refused by name
    (the CLI's robot command already refused such a start)."""
    from dualarm.control import Controller, make_limits, run_dynamic, run_kinematic
    from dualarm.errors import InvalidInputError
    from dualarm.robot import load_model

    dm = load_model("default")
    q0 = dm.q_home.copy()
    q0[0] = dm.q_max[0] + 0.5
    first = dm.joint_names[0][0]
    ctrl = Controller(p_d=(0.4, 0.0, 0.45))
    with pytest.raises(InvalidInputError, match=rf"q0 is outside the joint limits of 'default' "
                                                rf"\(farther than one tick at the velocity "
                                                rf"limit\): {first} = {q0[0]:.4g} not in"):
        run_kinematic(dm, ctrl, q0=q0, duration=0.02)
    # within one tick at the velocity limit (a chained run's last state, MuJoCo's soft
    # limits): the QP can still move the joint back, and does
    near = dm.q_home.copy()
    near[0] = dm.q_max[0] + 0.5 * dm.v_max[0] / 500.0 / ctrl.ik.limit_gain
    rec = run_kinematic(dm, ctrl, q0=near, duration=0.02)
    assert rec.fallbacks == 0 and rec.q_final[0] <= dm.q_max[0]
    with pytest.raises(InvalidInputError, match="q0 is outside the joint limits"):
        run_dynamic(dm, ctrl, q0=q0, duration=0.02)
    # narrower limits given to the loop are the ones checked
    inside = dm.q_home.copy()
    tight = make_limits(np.maximum(dm.q_min, inside - 0.01), np.minimum(dm.q_max, inside + 0.01),
                        dm.v_max)
    inside[1] += 0.05
    with pytest.raises(InvalidInputError, match="q0 is outside the joint limits"):
        run_kinematic(dm, ctrl, q0=inside, duration=0.02, limits=tight)
    assert len(run_kinematic(dm, ctrl, duration=0.02).t) == 10  # home is inside
