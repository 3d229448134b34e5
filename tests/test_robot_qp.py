"""The open robot controller: tasks, limits, the weighted and hierarchical QP, solvers, alpha."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dualarm import laws
from dualarm.control import Controller, ControlTick, LoopState, run_kinematic
from dualarm.control.alpha import ManipulabilityRatio, QPAlpha
from dualarm.control.config import IKConfig
from dualarm.control.limits import JointAccelerationLimit, JointPositionLimit, JointVelocityLimit
from dualarm.control.tasks import (
    AbsoluteTask,
    FrameTask,
    NullSpacePostureTask,
    PostureTask,
    RelativeTask,
)
from dualarm.errors import InvalidInputError
from dualarm.experiments import robot as rx
from dualarm.experiments.robot.schema import parse_experiment
from dualarm.frames import absolute_frame
from dualarm.relative import RelativeFeedback
from dualarm.robot.collision import trajectory_clearance
from dualarm.robot.kinematics import Kinematics
from dualarm.robot.model import load_default
from dualarm.rotations import quat_conj, quat_from_rotvec, quat_mul, quat_rotate


@pytest.fixture(scope="module")
def dm():
    return load_default()


def _controller(dm, **kw):
    ks = Kinematics(dm).update(dm.q_home)
    p_a, q_a = absolute_frame(ks.p1, ks.q1, ks.p2, ks.q2)
    off = quat_rotate(quat_conj(ks.q1), ks.p2 - ks.p1) * 0.8
    rel = RelativeFeedback(kr=2.0, offset=tuple(off),
                           q_rd=tuple(quat_mul(quat_mul(quat_conj(ks.q1), ks.q2),
                                               quat_from_rotvec([0.0, 0.0, 0.2]))))
    base = dict(p_d=tuple(p_a + np.array([0.05, -0.04, 0.03])),
                q_d=tuple(quat_mul(quat_from_rotvec([0.0, 0.1, 0.2]), q_a)),
                law_p=laws.law1(), law_w=laws.law3(), relative=rel)
    base.update(kw)
    return Controller(**base)


def _state(dm, rng):
    q = np.clip(dm.q_home + rng.uniform(-0.3, 0.3, dm.n_joints), dm.q_min, dm.q_max)
    return LoopState(0.0, q, 0.6, 0.4, np.zeros(dm.n_joints))


# ------------------------------------------------------------------ strict priorities
@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("tight", [False, True])
def test_lower_levels_never_change_a_higher_level(dm, seed, tight):
    st = _state(dm, np.random.default_rng(seed))
    ik = IKConfig(hierarchical=True)
    # tight: velocity limits that bind, so the levels meet active bounds
    lims = ((JointPositionLimit(), JointVelocityLimit(v_max=(0.02,) * dm.n_joints))
            if tight else None)
    ks = Kinematics(dm).update(st.q)
    goal = FrameTask(arm=1, position=tuple(ks.p1 + [0.1, 0.0, -0.1]), gain_p=3.0)
    variants = [
        [[RelativeTask()], [AbsoluteTask()]],
        [[RelativeTask()], [AbsoluteTask()], [PostureTask(gain=5.0, weight=1.0)]],
        [[RelativeTask()], [AbsoluteTask(), goal]],
        [[RelativeTask()], [goal], [AbsoluteTask()]],
    ]
    res_rel = []
    res_abs = []
    for levels in variants:
        tick = ControlTick(dm, _controller(dm, ik=ik, tasks=levels, limits=lims), 0.002)
        info = tick.command(st)
        assert info.status in (1, 2)
        if tight:
            assert info.n_at_bound > 0
        res_rel.append(info.residual_relative)
        res_abs.append(info.residual_absolute)
    assert max(res_rel) - min(res_rel) < 1e-9, res_rel
    # the absolute level is the same whenever nothing is placed above it
    assert abs(res_abs[0] - res_abs[1]) < 1e-9


def test_weighted_lets_the_absolute_task_leak_into_the_relative_one():
    # the far goal drives arm 2 into its shoulder and elbow limits (robot_far_goal.toml);
    # along that run, change only the absolute goal and look at the relative residual
    setup = rx.build(rx.far_goal_experiment())
    rec = rx.run_variant(setup, "asymmetric")
    ticks = [k for k in range(len(rec.t) // 2, len(rec.t), 100) if rec.n_at_bound[k] > 0]
    assert len(ticks) >= 5  # the limits are active
    leak = {}
    for hier in (False, True):
        ik = IKConfig(hierarchical=hier)
        ctrl = dataclasses.replace(setup.controller("asymmetric"), ik=ik)
        moved = dataclasses.replace(ctrl, p_d=tuple(np.asarray(ctrl.p_d) + [0.1, -0.1, 0.1]))
        t1, t2 = ControlTick(setup.dm, ctrl, 0.002), ControlTick(setup.dm, moved, 0.002)
        diffs = []
        for k in ticks:
            st = LoopState(rec.t[k], rec.q[k], 0.5, 0.5, rec.qdot[k - 1])
            diffs.append(abs(t1.command(st).residual_relative
                             - t2.command(st).residual_relative))
        leak[hier] = max(diffs)
    assert leak[True] < 1e-9, leak  # strict priority: the absolute goal cannot reach it
    assert leak[False] > 1e-6, leak  # weights: moving the absolute goal moves it


def test_hierarchy_at_the_joint_limits_meets_the_relative_level_and_v_decreases():
    d = rx.far_goal_experiment().model_dump(mode="json")
    d["ik"] = dict(d["ik"], hierarchical=True)
    setup = rx.build(parse_experiment(d))
    rec = rx.run_variant(setup, "asymmetric")
    weighted = rx.run_variant(rx.build(rx.far_goal_experiment()), "asymmetric")
    assert rec.fallbacks == 0 and np.all(rec.status == 1)
    assert np.nanmax(rec.residual_relative) < 1e-7  # met exactly although limits bind
    # the absolute level is blocked by the limits (the goal is unreachable): it gets as far
    # as the weighted QP does
    assert rec.error_p[-1] < 1.05 * weighted.error_p[-1]
    # V (the paper's Lyapunov function) never increases along the run
    assert np.diff(rec.V).max() <= 1e-9


def test_hierarchy_against_a_collision_row_keeps_the_margin_without_chattering():
    d = rx.load_experiment("examples/robot_collision.toml").model_dump(mode="json")
    d["ik"] = dict(d["ik"], hierarchical=True)
    d["variants"] = ["asymmetric"]
    setup = rx.build(parse_experiment(d))
    rec = rx.run_variant(setup, "asymmetric")
    assert trajectory_clearance(setup.dm, rec.q).min_distance >= 0.01 - 1e-3
    assert rec.error_p[-1] < 0.01 * rec.error_p[0]  # the absolute position converges
    late = rec.qdot[len(rec.t) // 2:]
    # the relative task is blocked at the margin: the joints settle, no tick-to-tick flips
    assert np.abs(np.diff(late, axis=0)).max() < 0.05
    assert np.abs(late).max() < 0.05


def test_weights_within_a_hierarchy_level_act_as_in_the_weighted_qp(dm):
    st = _state(dm, np.random.default_rng(5))
    levels = [[RelativeTask(), AbsoluteTask()]]  # weights 1e3 and 1 in one level
    one = ControlTick(dm, _controller(dm, ik=IKConfig(hierarchical=True), tasks=levels),
                      0.002).command(st)
    weighted = ControlTick(dm, _controller(dm, ik=IKConfig(null_posture_weight=0.0)),
                           0.002).command(st)
    assert one.n_at_bound == 0
    # both tasks are compatible here (14 joints, 12 rows): both residuals are ~0
    assert one.residual_relative < 1e-6 and one.residual_absolute < 1e-6
    # (the weighted QP's damping is 1e-6, the exact level's 1e-9 x the smallest weight)
    np.testing.assert_allclose(one.qdot, weighted.qdot, atol=5e-4)
    # the default null-space posture changes the self-motion (0.12 rad/s here), not the
    # tasks: residuals 3e-9 and 2e-6 (without it 2e-9 and 1.3e-6)
    post = ControlTick(dm, _controller(dm), 0.002).command(st)
    assert post.residual_relative < 1e-7 and post.residual_absolute < 1e-5
    assert np.max(np.abs(post.qdot - weighted.qdot)) > 1e-2


def test_alpha_choices_refuse_compensation(dm):
    with pytest.raises(InvalidInputError, match="compensate"):
        _controller(dm, law_p=laws.constant(0.5), law_w=laws.constant(0.5),
                    compensate_p=True, cooperation=QPAlpha())
    with pytest.raises(InvalidInputError, match="hard_relative"):
        IKConfig(hierarchical=True, hard_relative=True)


# ------------------------------------------------------------------ solvers
def test_named_qpsolvers_backend_matches_daqp(dm):
    st = _state(dm, np.random.default_rng(7))
    lims = (JointPositionLimit(), JointVelocityLimit(v_max=(0.05,) * dm.n_joints))
    x = {}
    for solver in ("daqp", "quadprog"):
        tick = ControlTick(dm, _controller(dm, ik=IKConfig(solver=solver), limits=lims), 0.002)
        info = tick.command(st)
        assert info.status == 1 and info.n_at_bound != 0 or solver != "daqp"
        x[solver] = info.qdot
    np.testing.assert_allclose(x["quadprog"], x["daqp"], atol=1e-6)


def test_solver_names_are_checked():
    with pytest.raises(InvalidInputError, match="did you mean 'quadprog'"):
        IKConfig(solver="quadprgo")
    with pytest.raises(InvalidInputError, match="hierarchical"):
        IKConfig(solver="quadprog", hierarchical=True)


# ------------------------------------------------------------------ limits
def test_acceleration_limit_bounds_the_velocity_change(dm):
    a_max = 0.2
    ctrl = _controller(dm, ik=IKConfig(acceleration_limit=a_max))
    rec = run_kinematic(dm, ctrl, rate_hz=500.0, duration=0.6)
    dq = np.diff(np.vstack([np.zeros(dm.n_joints), rec.qdot]), axis=0)
    assert np.abs(dq).max() <= a_max / 500.0 + 1e-9
    free = run_kinematic(dm, _controller(dm), rate_hz=500.0, duration=0.6)
    assert np.abs(np.diff(free.qdot, axis=0)).max() > 2 * a_max / 500.0  # it did bind


def test_user_limits_and_tasks_are_validated(dm):
    with pytest.raises(InvalidInputError, match="Limit"):
        _controller(dm, limits=[object()])
    with pytest.raises(InvalidInputError, match="Task"):
        _controller(dm, tasks=[[RelativeTask()], ["absolute"]])
    with pytest.raises(InvalidInputError, match="a_max"):
        JointAccelerationLimit(a_max=-1.0)
    with pytest.raises(InvalidInputError, match="fixed"):
        _controller(dm, cooperation=QPAlpha())


# ------------------------------------------------------------------ collision avoidance
def test_collision_example_collides_without_avoidance_and_keeps_the_margin_with_it():
    cfg = rx.load_experiment("examples/robot_collision.toml")
    clear = {}
    for on in (False, True):
        d = cfg.model_dump(mode="json")
        d["ik"] = dict(d["ik"], collision=on)
        d["variants"] = ["asymmetric"]
        setup = rx.build(parse_experiment(d))
        rec = rx.run_variant(setup, "asymmetric")
        clear[on] = trajectory_clearance(setup.dm, rec.q).min_distance
        if on:
            assert rec.error_p[-1] < 0.02 * rec.error_p[0]  # the absolute position converges
            assert rec.n_rows.max() > 0
    assert clear[False] < -0.03  # the wrists and hands interpenetrate
    assert clear[True] >= cfg.ik.collision_margin - 1e-3


def test_default_demo_is_collision_free_and_converges():
    cfg = rx.builtin_experiment()
    assert cfg.ik.collision
    setup = rx.build(cfg)
    for v in cfg.variants:
        rec = rx.run_variant(setup, v)
        assert trajectory_clearance(setup.dm, rec.q).min_distance >= cfg.ik.collision_margin - 1e-3
        assert rec.error_p[-1] < 0.05 * rec.error_p[0], v
        assert rec.rel_pos[-1] < 0.01 * rec.rel_pos[0], v


# ------------------------------------------------------------------ choosing alpha
def test_qp_alpha_stays_in_range_and_follows_the_coupling(dm):
    ctrl = _controller(dm, law_p=laws.symmetric(), law_w=laws.symmetric(),
                       cooperation=QPAlpha())
    rec = run_kinematic(dm, ctrl, rate_hz=500.0, duration=1.0)
    assert np.all((rec.alpha_p >= 0.0) & (rec.alpha_p <= 1.0))
    assert np.all((rec.alpha_w >= 0.0) & (rec.alpha_w <= 1.0))
    # where nothing binds, u = c / rho: alpha moves to the side the coupling asks for
    k = int(np.argmax(np.abs(rec.c_p)))
    assert np.sign(rec.alpha_p[k] - 0.5) == np.sign(rec.c_p[k])
    assert np.diff(rec.V).max() <= 1e-9


def test_manipulability_ratio(dm):
    st = _state(dm, np.random.default_rng(3))
    ctrl = _controller(dm, law_p=laws.symmetric(), law_w=laws.symmetric(),
                       cooperation=ManipulabilityRatio())
    tick = ControlTick(dm, ctrl, 0.002)
    info = tick.command(st)
    ks = Kinematics(dm).update(st.q)
    a1, a2 = dm.arm_slices
    w1 = np.sqrt(np.linalg.det(ks.J1[:3, a1] @ ks.J1[:3, a1].T))
    w2 = np.sqrt(np.linalg.det(ks.J2[:3, a2] @ ks.J2[:3, a2].T))
    assert info.alpha_p == pytest.approx(w2 / (w1 + w2), rel=1e-9)


def test_default_weighted_tick_matches_the_former_fused_qp(dm):
    # the assembler reproduces H = w_r J_r^T J_r + w_a J_a^T J_a + lambda I of the former fused QP
    from dualarm.control.config import JointLimits
    from tests.fused_qp import build_problem

    st = _state(dm, np.random.default_rng(11))
    tick = ControlTick(dm, _controller(dm, ik=IKConfig(null_posture_weight=0.0)), 0.002)
    prob = tick.problem(st)
    ref = build_problem(tick.J[:6], tick.b[:6], tick.J[6:], tick.b[6:], st.q,
                        JointLimits.from_model(dm), 0.002)
    np.testing.assert_allclose(prob.H, ref.H, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(prob.c, ref.c, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(prob.lower, ref.lower, atol=1e-12)
    np.testing.assert_allclose(prob.upper, ref.upper, atol=1e-12)
    assert dataclasses.is_dataclass(tick.controller)
    # the default adds the null-space posture: w N to H and -w N k (q_home - q) to c, N the
    # damped null-space projector of each tool's Jacobian on its arm (numpy reference)
    w, mu = IKConfig().null_posture_weight, 1e-4
    dflt = ControlTick(dm, _controller(dm), 0.002).problem(st)
    n = dm.n_joints
    N = np.zeros((n, n))
    for sl in dm.arm_slices:
        J = tick.J[:6, sl]
        N[sl, sl] = np.eye(J.shape[1]) - J.T @ np.linalg.solve(J @ J.T + mu * np.eye(6), J)
    A = np.vstack([tick.J[:6], tick.J[6:]])
    assert np.abs(A @ N).max() < 1e-3 and np.abs(A).max() > 0.1  # (damped: not exactly 0)
    np.testing.assert_allclose(dflt.H - prob.H, w * N, rtol=0, atol=1e-10)
    post = N @ (np.asarray(dm.q_home) - st.q)  # gain 1/s
    np.testing.assert_allclose(dflt.c - prob.c, -w * post, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dflt.A[12:12 + n, :n], N, atol=1e-12)


@pytest.mark.parametrize("name", ["robot_mating", "robot_far_goal", "robot_yumi"])
def test_every_shipped_robot_example_is_collision_free(name):
    import importlib.util

    if name == "robot_yumi" and importlib.util.find_spec("robosuite_models") is None:
        pytest.skip("robosuite-models is not installed (pip install robosuite-models)")
    cfg = rx.load_experiment(f"examples/{name}.toml")
    assert cfg.ik.collision
    setup = rx.build(cfg)
    for v in cfg.variants:
        rec = rx.run_variant(setup, v)
        clear = trajectory_clearance(setup.dm, rec.q)
        # link geoms of the two arms, and the arms against the table
        assert clear.min_distance >= cfg.ik.collision_margin - 1e-3, (v, clear.pair)


def test_arm_table_collision_avoidance():
    # a goal below the table top: without avoidance the wrist goes through the table
    out = {}
    for on in (False, True):
        d = rx.builtin_experiment().model_dump(mode="json")
        d["goal"] = dict(d["goal"], position=[0.1, 0.0, -0.45])
        d["ik"] = dict(d["ik"], collision=on)
        d["variants"] = ["symmetric"]
        d["duration"] = 4.0
        setup = rx.build(parse_experiment(d))
        rec = rx.run_variant(setup, "symmetric")
        out[on] = trajectory_clearance(setup.dm, rec.q)
    assert out[False].min_distance < -0.02 and "table_top" in out[False].pair
    assert out[True].min_distance >= 0.01 - 1e-3


def test_frame_task_drives_a_tool_to_its_pose(dm):
    from dualarm.control.tasks import DampingTask

    ks = Kinematics(dm).update(dm.q_home)
    target_p = ks.p1 + np.array([0.05, 0.03, -0.04])
    target_q = quat_mul(quat_from_rotvec([0.0, 0.0, 0.2]), ks.q1)
    task = FrameTask(arm=1, position=tuple(target_p), orientation=tuple(target_q),
                     gain_p=2.0, gain_w=2.0)
    ctrl = _controller(dm, tasks=[[task, DampingTask(weight=1e-4)]])
    rec = run_kinematic(dm, ctrl, rate_hz=500.0, duration=3.0)
    end = Kinematics(dm).update(rec.q_final)
    assert np.linalg.norm(end.p1 - target_p) < 0.01 * 0.0707  # exp(-6) of 7 cm, roughly
    err = quat_mul(target_q, quat_conj(end.q1))
    assert 2 * np.arccos(min(1.0, abs(err[0]))) < 0.01 * 0.2
    with pytest.raises(InvalidInputError, match="arm"):
        FrameTask(arm=3, position=(0.0, 0.0, 0.0))


def test_null_space_posture_bad_input_and_hierarchy(dm):
    with pytest.raises(InvalidInputError, match="damping"):
        NullSpacePostureTask(damping=0.0)
    with pytest.raises(InvalidInputError, match="null_posture_weight"):
        IKConfig(null_posture_weight=-1.0)
    st = _state(dm, np.random.default_rng(3))
    bad = [RelativeTask(weight=1e3), AbsoluteTask(), NullSpacePostureTask(target_q=(0.0,) * 3)]
    with pytest.raises(InvalidInputError, match="target_q has 3 values"):
        ControlTick(dm, _controller(dm, tasks=bad), 0.002).command(st)
    # as a hierarchy level below the cooperative tasks (rows from fill, not add_weighted) it
    # leaves them exactly as they are and moves the joints like the weighted default
    lv = [[RelativeTask()], [AbsoluteTask()], [NullSpacePostureTask()]]
    hier = ControlTick(dm, _controller(dm, ik=IKConfig(hierarchical=True), tasks=lv), 0.002)
    two = ControlTick(dm, _controller(dm, ik=IKConfig(hierarchical=True)), 0.002)
    a, b = hier.command(st), two.command(st)
    # (measured: residuals 2e-9 and 4e-9; 0.14 rad/s from the hierarchy without it, 1.4e-3
    # from the weighted default)
    assert a.residual_relative < 1e-6 and a.residual_absolute < 1e-6
    assert np.max(np.abs(a.qdot - b.qdot)) > 1e-2
    w = ControlTick(dm, _controller(dm), 0.002).command(st)
    np.testing.assert_allclose(a.qdot, w.qdot, atol=5e-3)
