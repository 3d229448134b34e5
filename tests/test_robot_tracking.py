"""Moving tasks on the robot (issue 20): references in the tick, streamed targets, examples."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from dualarm.control import Controller, ControlTick, TargetLimits, run_kinematic
from dualarm.errors import InvalidInputError, ScenarioError
from dualarm.experiments import robot as rx
from dualarm.experiments.robot.schema import _with
from dualarm.references import FunctionReference, Waypoints
from dualarm.robot.model import load_default

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def dm():
    return load_default()


def _setup(name: str, **changes):
    cfg = rx.load_experiment(EXAMPLES / name)
    return rx.build(_with(cfg, **changes) if changes else cfg)


def _run(setup, variant="symmetric", duration=None):
    cfg = setup.cfg
    return run_kinematic(setup.dm, setup.controller(variant), setup.q0, cfg.rate_hz,
                         duration or cfg.duration)


def test_track_example_follows_the_waypoints_and_the_lag_without_feedforward():
    s = _setup("robot_track.toml")
    with_ff = _run(s)
    without = _run(_setup("robot_track.toml", **{"goal.feedforward": False}))
    # the goal is recorded at every tick, and it is the waypoint path about the start pose
    assert with_ff.p_d is not None and with_ff.p_d.shape == (with_ff.t.size, 3)
    k = int(np.searchsorted(with_ff.t, 1.5))
    np.testing.assert_allclose(with_ff.p_d[k] - s.p_d, [0.05, -0.1, 0.0], atol=1e-9)
    assert with_ff.error_p.max() < 1e-3 and with_ff.angle.max() < 2e-3
    assert without.error_p.max() > 30 * with_ff.error_p.max()
    assert without.error_p.max() > 0.03  # about v_d / Kp behind
    assert with_ff.rel_pos[-1] < 1e-5  # the hands stay mated


def test_screw_example_turns_the_relative_pose_three_quarter_turns():
    s = _setup("robot_screw.toml")
    from dualarm.experiments.robot.metrics import variant_metrics

    rec = _run(s)
    info = variant_metrics(s.dm, rec)
    # the relative rotation follows its 3 pi / 2 path to a milliradian, the absolute task to
    # a few millimetres, collision-free (the margin is 10 mm)
    assert rec.rel_rot[-1] < 1e-3 and rec.rel_pos[-1] < 1e-4
    assert rec.error_p.max() < 5e-3
    assert rec.fallbacks == 0
    assert info["clearance"]["min_distance"] > 0.009
    # and the relative rotation did turn by +3 pi / 2 about tool 1's z: unwrap its angle along
    # the run (the rel_rot error is against the moving target, so it cannot show this)
    from dualarm.robot.kinematics import Kinematics
    from dualarm.rotations import quat_conj, quat_mul

    kin = Kinematics(s.dm)
    ang = []
    for q in rec.q[::10]:
        k = kin.update(q)
        r = quat_mul(quat_conj(k.q1), k.q2)
        ang.append(2.0 * math.atan2(r[3], r[0]))
    turn = np.unwrap(np.array(ang))
    assert turn[-1] - turn[0] == pytest.approx(1.5 * math.pi, abs=2e-3)


def test_tracking_columns_in_the_table(tmp_path):
    from dualarm.experiments.robot.metrics import TABLE_HEADER, table_rows, variant_metrics

    s = _setup("robot_track.toml", duration=1.0)
    m = variant_metrics(s.dm, _run(s))
    tr = m["tracking"]
    assert 0 < tr["position_rms"] <= tr["position_max"] < 1e-3
    row = table_rows({"variants": {"symmetric": m}})[0]
    cell = row[TABLE_HEADER.index("track p (mm)")]
    rms, top = (float(c) for c in cell.split("/"))
    assert rms == pytest.approx(1e3 * tr["position_rms"], rel=1e-2)
    assert top == pytest.approx(1e3 * tr["position_max"], rel=1e-2)


@pytest.mark.parametrize("bad, match", [
    ({"goal": {"kind": "waypoints", "t": [0.0, 1.0], "position": [[0, 0, 0]]}}, "2 rows"),
    ({"goal": {"kind": "waypoints", "t": [1.0, 2.0], "position": [[0, 0, 0]] * 2}},
     "increase from 0"),
    ({"goal": {"kind": "periodic"}}, "amplitude"),
    ({"goal": {"kind": "offset", "t": [0.0, 1.0]}}, "keys \\['t'\\] do not apply"),
    ({"goal": {"kind": "periodic", "amplitude": [0.1, 0, 0], "quaternion": [1, 0, 0, 0]}},
     "keys \\['quaternion'\\] do not apply"),
    ({"mating": {"trajectory": {"t": [0.0, 1.0], "rotation": [[0, 0, 0], [0, 0, 4.0]]}}},
     "less than pi"),
])
def test_bad_moving_goals_in_files_are_scenario_errors(bad, match):
    with pytest.raises(ScenarioError, match=match):
        rx.build(rx.parse_experiment(bad))


# ---------------------------------------------------------------------------- the tick
def test_reference_in_the_tick_is_the_python_reference(dm):
    ref = Waypoints([0.0, 0.5, 1.0], [[0, 0, 0], [0.02, 0.01, 0], [0, 0, 0]],
                    [[0, 0, 0], [0, 0, 0.1], [0, 0, 0]], "spline")
    base = Controller(p_d=(0.4, 0.0, 0.45))
    import dataclasses

    tick = ControlTick(dm, dataclasses.replace(base, reference=ref), 0.002)
    fn = ControlTick(dm, dataclasses.replace(base, reference=FunctionReference(ref)), 0.002)
    st = tick.initial_state()
    for t in (0.0, 0.3, 0.77):
        st = st._replace(t=t)
        a = tick.command(st)
        goal = ref.sample([t], base.p_d, base.q_d)[0]
        np.testing.assert_allclose(tick.info["p_d"], goal[:3], atol=1e-14)
        np.testing.assert_allclose(tick.info["v_d"][:3], goal[7:10], atol=1e-14)
        b = fn.command(st)
        np.testing.assert_allclose(a.qdot, b.qdot, atol=1e-12)


def test_stream_passes_through_without_limits_and_is_bounded_with_them(dm):
    ctrl = Controller(p_d=(0.4, 0.0, 0.45))
    free = ControlTick(dm, ctrl, 0.002)
    lim = TargetLimits(max_speed=0.2, max_acceleration=2.0, max_angular_speed=1.0,
                       max_angular_acceleration=5.0)
    limited = ControlTick(dm, ctrl, 0.002, target_limits=lim)
    sf, sl = free.initial_state(), limited.initial_state()
    p0 = np.array([0.4, 0.0, 0.45])
    goals, speeds = [], []
    last = p0
    for k in range(400):
        t = k * 0.002
        p = p0 + [0.03 * math.sin(t), 0, 0]
        if k == 200:
            p = p + [0.2, 0.0, 0.0]  # a jump
        if k != 100:  # a drop
            free.set_target(p, None, [0.03 * math.cos(t), 0, 0])
            limited.set_target(p, None, [0.03 * math.cos(t), 0, 0])
        sf, inf = free.step(sf)
        sl, inl = limited.step(sl)
        if k not in (100, 200):
            np.testing.assert_allclose(free.info["p_d"], p, atol=1e-15)  # passed through
        if k == 100:  # the dropped sample: the last target holds, at rest
            np.testing.assert_allclose(free.info["p_d"], last, atol=1e-15)
            assert np.all(free.info["v_d"] == 0.0)
        last = p
        goals.append(limited.info["p_d"].copy())
        speeds.append((np.abs(inf.qdot).max(), np.abs(inl.qdot).max()))
    g = np.array(goals)
    v = np.diff(g, axis=0) / 0.002
    sp = np.linalg.norm(v, axis=1)
    acc = np.linalg.norm(np.diff(v, axis=0), axis=1) / 0.002
    assert sp.max() <= 0.2 + 1e-9
    assert acc.max() <= 2.0 + 1e-6
    assert np.linalg.norm(g[210] - p0) < 0.05  # the jump moved the goal by little
    qd = np.array(speeds)
    assert qd[195:215, 1].max() < qd[195:215, 0].max()
    assert free.info["p_d"][0] == pytest.approx(p0[0] + 0.03 * math.sin(399 * 0.002), abs=1e-12)


def test_non_finite_samples_are_rejected_and_counted(dm):
    tick = ControlTick(dm, Controller(p_d=(0.4, 0.0, 0.45)), 0.002)
    st = tick.initial_state()
    tick.set_target([0.41, 0.0, 0.45])
    st, _ = tick.step(st)
    tick.set_target([math.nan, 0.0, 0.45])
    st, info = tick.step(st)
    assert tick.stream_rejected == 1
    np.testing.assert_allclose(tick.info["p_d"], [0.41, 0.0, 0.45])
    assert np.all(np.isfinite(info.qdot))
    st, _ = tick.step(st)  # a drop after the rejection: the goal still holds
    np.testing.assert_allclose(tick.info["p_d"], [0.41, 0.0, 0.45])
    tick.set_target([0.42, 0.0, 0.45], [0.0, 0.0, 0.0, 0.0])  # a zero quaternion
    st, info = tick.step(st)
    assert tick.stream_rejected == 2 and np.all(np.isfinite(info.qdot))
    np.testing.assert_allclose(tick.info["p_d"], [0.41, 0.0, 0.45])
    for bad in ([0.4, 0.0], 0.4, "x"):
        with pytest.raises(InvalidInputError, match="p must be 3 numbers"):
            tick.set_target(bad)
    with pytest.raises(InvalidInputError, match="q must be 4 numbers"):
        tick.set_target([0.4, 0.0, 0.45], [1.0, 0.0, 0.0])


def test_set_target_arrays_write_what_lists_write_and_a_refused_sample_writes_nothing(dm):
    ctrl = Controller(p_d=(0.4, 0.0, 0.45))
    fast, slow = ControlTick(dm, ctrl, 0.002), ControlTick(dm, ctrl, 0.002)
    rows = np.arange(40.0).reshape(10, 4) / 100.0  # strided columns and row views
    samples = [
        (np.array([0.41, 0.01, 0.45]), np.array([0.9, 0.1, 0.0, 0.0]), np.zeros(3),
         np.array([0.0, 0.0, 0.1])),
        (rows[:3, 1], None, rows[2, :3], None),  # q kept, w zero
        (rows[4, 1:], np.array([1.0, 0.0, 0.0, 0.0]), None, rows[:3, 0]),
        (np.array([0.43, 0.0, 0.45], dtype=np.float32), None, None, None),  # converted
    ]
    for p, q, v, w in samples:
        fast.set_target(p, q, v, w)
        slow.set_target(*[None if x is None else [float(e) for e in x] for x in (p, q, v, w)])
        np.testing.assert_array_equal(fast.target, slow.target)
    before = fast.target.copy()
    with pytest.raises(InvalidInputError, match="w must be 3 numbers"):
        fast.set_target(np.array([0.5, 0.0, 0.45]), np.array([1.0, 0.0, 0.0, 0.0]),
                        np.zeros(3), np.zeros(4))
    np.testing.assert_array_equal(fast.target, before)  # nor the counter moved
    st = fast.initial_state()
    np.testing.assert_array_equal(fast.command(st).qdot, slow.command(st).qdot)
    # q left out at the first sample: the controller's own orientation, on both paths
    fresh, listed = ControlTick(dm, ctrl, 0.002), ControlTick(dm, ctrl, 0.002)
    fresh.set_target(np.array([0.42, 0.0, 0.45]))
    listed.set_target([0.42, 0.0, 0.45])
    np.testing.assert_array_equal(fresh.target, listed.target)
    np.testing.assert_array_equal(fresh.target[3:7], np.asarray(ctrl.q_d, float))


def test_the_stream_filter_state_is_in_the_loop_state(dm):
    ctrl = Controller(p_d=(0.4, 0.0, 0.45))
    lim = TargetLimits(max_speed=0.1, max_acceleration=1.0)
    tick = ControlTick(dm, ctrl, 0.002, target_limits=lim)
    st = tick.initial_state()
    for _ in range(30):
        tick.set_target([0.45, 0.0, 0.45])
        st, _ = tick.step(st)
    assert st.goal is not None
    # the same state gives the same command (nothing hidden advances)
    a = tick.command(st)
    b = tick.command(st)
    np.testing.assert_array_equal(a.qdot, b.qdot)
    np.testing.assert_array_equal(a.goal, b.goal)
    # a new tick resumes the filter from the state: the same next goal
    other = ControlTick(dm, ctrl, 0.002, target_limits=lim)
    other.set_target([0.45, 0.0, 0.45])
    c = other.command(st)
    keep = np.r_[0:14, 15:17]  # all but the sample counter, which is the tick's own
    np.testing.assert_allclose(c.goal[keep], a.goal[keep], atol=1e-15)
    # the filter started at the goal before the stream and moves toward the target at most
    # v_max a tick (it has not arrived)
    assert 0.0 < a.goal[0] - 0.4 <= 0.1 * 0.002 * 31 + 1e-12
    tick.stop_stream()  # back to the controller's own (fixed) goal
    tick.command(st)
    np.testing.assert_allclose(tick.info["p_d"], ctrl.p_d)


def test_bad_target_limits():
    with pytest.raises(InvalidInputError, match="max_speed"):
        TargetLimits(max_speed=0.0)
    with pytest.raises(InvalidInputError, match="max_acceleration"):
        TargetLimits(max_acceleration=float("nan"))
