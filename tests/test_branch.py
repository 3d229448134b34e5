"""The carried branch: a continuous absolute frame through a relative rotation of pi.

docs/math.md#branch: the CTS frame ``Q1 sqrt(Q1^-1 Q2)`` takes the square root of the
relative quaternion on the branch its sign carries, and the loops keep that sign continuous
(the integrated states; the robot tick by ``r . r_prev >= 0``). Before, the shortest path
was taken at every instant, and the frame flipped by pi where the relative rotation crossed
pi (V jumped by up to 2).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from dualarm import RelativeFeedback, TaskSpaceProblem, simulate
from dualarm import laws as L
from dualarm.control import Controller
from dualarm.core.frames import cts_orientation
from dualarm.core.quat import qmul, qsqrt, qsqrt_branch
from dualarm.feedback import orientation_error
from dualarm.frames import absolute_frame, carried_absolute_frame, relative_rotvec
from dualarm.rotations import quat_from_rotvec, quat_mul


def _unit(v):
    return v / np.linalg.norm(v)


def test_branch_root_squares_to_the_quaternion_itself():
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = tuple(_unit(rng.normal(size=4)))
        r = qsqrt_branch(q)
        np.testing.assert_allclose(qmul(r, r), q, atol=1e-14)  # q, not -q
        assert r[0] >= 0.0
        if q[0] >= 0.0:
            assert r == qsqrt(q)
    # near a full turn (w -> -1) the cancellation-free form keeps its accuracy
    for t in (1e-3, 1e-6, 1e-9):
        q = (-math.cos(t), math.sin(t), 0.0, 0.0)
        r = qsqrt_branch(q)
        np.testing.assert_allclose(qmul(r, r), q, atol=1e-15)


def test_the_frame_is_continuous_through_pi_and_the_shortest_path_is_not():
    rng = np.random.default_rng(3)
    q1 = _unit(rng.normal(size=4))
    n = _unit(rng.normal(size=3))
    thetas = np.linspace(0.0, 1.9 * math.pi, 2001)
    # a continuous path of q2: the relative rotation turns about n from 0 to 1.9 pi
    q2s = [quat_mul(q1, quat_from_rotvec(th * n)) for th in thetas]
    carried = np.array([cts_orientation(tuple(q1), tuple(q2)) for q2 in q2s])
    shortest = np.array([absolute_frame(np.zeros(3), q1, np.zeros(3), q2)[1] for q2 in q2s])

    def steps(qs):  # rotation angle between successive frames (rad)
        d = np.abs(np.einsum("ij,ij->i", qs[1:], qs[:-1]))
        return 2.0 * np.arccos(np.minimum(d, 1.0))

    dth = thetas[1] - thetas[0]
    assert steps(carried).max() < 0.6 * dth  # the frame turns at half the relative rate
    assert steps(shortest).max() > 3.0  # the shortest path flips by pi at theta = pi
    # the public sequence form, given quaternions of arbitrary sign (as read from matrices)
    signs = rng.choice([-1.0, 1.0], size=(len(q2s), 1))
    _, seq = carried_absolute_frame(np.zeros((len(q2s), 3)), np.tile(q1, (len(q2s), 1)),
                                    np.zeros((len(q2s), 3)), np.array(q2s) * signs)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", seq, carried)), 1.0, atol=1e-12)
    assert steps(seq).max() < 0.6 * dth


def _crossing_task(rng, exact):
    """Start 150-175 deg from the goal's branch side; the relative goal lies beyond pi."""
    n = _unit(rng.normal(size=3))
    q1 = _unit(rng.normal(size=4))
    th0 = rng.uniform(math.radians(150.0), math.radians(175.0))
    q2 = quat_mul(q1, quat_from_rotvec(th0 * n))
    m = _unit(n + 0.3 * rng.normal(size=3))  # the relative axis turns on the way
    q_rd = quat_mul(quat_from_rotvec(th0 * n), quat_from_rotvec(rng.uniform(0.4, 0.8) * m))
    lp = (L.law1, L.law2)[rng.integers(2)](10 ** rng.uniform(0, 3), rng.uniform(0, 2))
    lw = (L.law3, L.law4)[rng.integers(2)](10 ** rng.uniform(0, 3), rng.uniform(0, 2))
    kp, kw = rng.uniform(0.2, 5.0, 2)
    kr = tuple(rng.uniform(0.2, 5.0, 6))
    return TaskSpaceProblem(
        "frames", 0.3 * rng.normal(size=3), 0.3 * rng.normal(size=3), 0.3 * rng.normal(size=3),
        law_p=lp, law_w=lw, kp=kp, kw=kw, relative=RelativeFeedback(kr, (0.1, 0.0, 0.0), q_rd),
        q1=q1, q2=q2, q_d=rng.normal(size=4), duration=6.0, exact_rotation=exact)


def _shortest_path_v(pb, tr):
    """V recomputed with the shortest-path absolute frame at each sample (the former frame)."""
    _, q_a = absolute_frame(tr.p1, tr.q1, tr.p2, tr.q2)
    q_e = orientation_error(np.asarray(pb.q_d), q_a)
    return 2.0 * (1.0 - q_e[:, 0])


def test_v_is_continuous_through_pi_and_never_rises_with_the_exact_map():
    """40 random crossings of pi with a turning relative axis, both maps, RK4 at 0.2 ms.

    Measured (seed 1): the paper's split lets V rise in 2 of the 40 tasks, by up to 2.6e-9
    a step (erratum 2, in continuous time); the exact map in none (at most 8.9e-16).
    """
    rng = np.random.default_rng(1)
    crossed = 0
    worst = {False: 0.0, True: 0.0}
    for _ in range(40):
        state = rng.bit_generator.state
        for exact in (False, True):
            rng.bit_generator.state = state  # the same task under both maps
            pb = _crossing_task(rng, exact)
            tr = simulate(pb, "rk4", dt=2e-4, output_dt=2e-4)
            w = np.einsum("ij,ij->i", tr.q1, tr.q2)  # w of Q1^-1 Q2 on the carried branch
            dv = np.diff(tr.V)
            assert np.abs(dv).max() < 5e-3  # continuous: no step of the size of a flip
            worst[exact] = max(worst[exact], dv.max() / max(1.0, tr.V[0]))
            if exact and w.min() < -0.05:
                crossed += 1
                # the former (shortest-path) frame jumps on this very motion; V does not
                assert np.abs(np.diff(_shortest_path_v(pb, tr))).max() > 1e-3
    assert crossed >= 25  # the tasks really go through pi (measured: 29 of 40)
    assert worst[True] <= 1e-12  # continuous-time promise, at round-off over an RK4 run
    assert worst[False] > 1e-10  # erratum 2 is real: the paper's split lets V rise here


def test_first_tick_rule_and_the_sign_of_the_inputs():
    """A run starts on the shortest path whatever the sign of q2; inputs stay as given."""
    from dualarm.sim import run_records

    rng = np.random.default_rng(2)
    pb = _crossing_task(rng, True).replace(duration=1.0)
    flipped = pb.replace(q2=-np.asarray(pb.q2))
    a = simulate(pb, "rk4", dt=5e-4)
    b = simulate(flipped, "rk4", dt=5e-4)
    np.testing.assert_allclose(a.V, b.V, rtol=1e-14)  # the same run, to round-off
    c = flipped.controller
    x0 = np.array([flipped.state_vector(flipped.p1, flipped.q1, flipped.p2, flipped.q2,
                                        c.law_p.initial_state(), c.law_w.initial_state())])
    assert x0[0, 3:7] @ x0[0, 10:14] < 0.0  # state_vector keeps the sign it is given
    keep = x0.copy()
    mets, _ = run_records(np.array([flipped.record()]), x0, 5e-4, 2000)
    np.testing.assert_array_equal(x0, keep)  # the caller's array is not changed
    assert mets[0]["V_initial"] == pytest.approx(a.V[0], rel=1e-14)


def test_robot_tick_flips_tool_2_to_carry_the_branch():
    from dualarm.control import ControlTick, LoopState
    from dualarm.robot import load_model

    dm = load_model("default")
    ctrl = Controller(p_d=(0.4, 0.0, 0.4), relative=RelativeFeedback(1.0))
    tick = ControlTick(dm, ctrl, 2e-3)
    state = tick.initial_state()
    first = tick.command(state)
    assert first.branch is not None and first.branch[0] >= 0.0  # first tick: shortest path
    # the same tick told that the previous relative quaternion had the other sign: it flips
    # tool 2 to stay on that branch, and the absolute frame is the other root
    other = tick.command(LoopState(state.t, state.q, state.z_p, state.z_w, state.qdot,
                                   -first.branch))
    np.testing.assert_allclose(other.branch, -first.branch, atol=1e-15)
    q_a0 = tick.info["q_a"].copy()
    tick.command(state)
    assert abs(float(np.dot(tick.info["q_a"], q_a0))) < 0.999


def _face_to_face_model(tmp_path: Path) -> Path:
    """The default model with a tool site on arm 2 turned by 180 - 11.5 deg about x."""
    from dualarm.robot.model import DEFAULT_MODEL_FILE

    a = math.pi - math.radians(11.5)
    site = '<site name="right_tcp" pos="0 0 0.1034"/>'
    src = Path(DEFAULT_MODEL_FILE).read_text()
    assert site in src
    face = (f'<site name="right_face" pos="0 0 0.1034" '
            f'quat="{math.cos(a / 2):.17g} {math.sin(a / 2):.17g} 0 0"/>')
    path = tmp_path / "face_to_face.xml"
    path.write_text(src.replace(site, site + face))
    return path


def test_robot_with_face_to_face_tools_settles_through_pi(tmp_path):
    """The issue's case: home relative rotation 168.5 deg, the mating goal 0.4 rad beyond."""
    from dualarm.experiments.robot.metrics import variant_metrics
    from dualarm.experiments.robot.runs import run_variant
    from dualarm.experiments.robot.schema import builtin_experiment, parse_experiment
    from dualarm.experiments.robot.setup import build
    from dualarm.render.panels import panel_track
    from dualarm.robot.kinematics import Kinematics
    from dualarm.rotations import quat_conj

    cfg = builtin_experiment().model_dump()
    cfg["model"] = {"path": str(_face_to_face_model(tmp_path)),
                    "sites": ["left_tcp", "right_face"],
                    "joints": [[f"left_joint{i}" for i in range(1, 8)],
                               [f"right_joint{i}" for i in range(1, 8)]]}
    cfg["start"]["wrist_twist"] = 0.0
    cfg["duration"] = 4.5
    cfg["variants"] = ["symmetric", "asymmetric"]
    dm = build(parse_experiment(cfg)).dm
    home = Kinematics(dm).update(dm.q_home)
    r_home = quat_mul(quat_conj(home.q1), home.q2)
    assert 2 * math.degrees(math.acos(abs(r_home[0]))) == pytest.approx(168.5, abs=0.5)
    cfg["mating"]["q_rd"] = [float(v) for v in quat_mul(r_home, quat_from_rotvec([0.4, 0, 0]))]
    setup = build(parse_experiment(cfg))
    for variant in cfg["variants"]:
        rec = run_variant(setup, variant)
        m = variant_metrics(setup.dm, rec)
        # the relative rotation passes pi: its shortest rotation vector turns to the other
        # side (168.5 deg about +x at the start, about 168.6 deg about -x at the end)
        kin = Kinematics(setup.dm)
        ends = [kin.update(rec.q[i]) for i in (0, -1)]
        phi = [relative_rotvec(k.q1, k.q2) for k in ends]
        assert min(np.linalg.norm(phi[0]), np.linalg.norm(phi[1])) > math.radians(150.0)
        assert float(phi[0] @ phi[1]) < 0.0
        assert m["lyapunov"]["monotone"], (variant, m["lyapunov"])
        # measured: settles in 2.7 s (asymmetric) and 3.9 s (symmetric), ends 0.1-0.4 mm away
        assert m["position"]["settling_time"] is not None and \
            m["position"]["settling_time"] < 4.5, (variant, m["position"])
        assert m["qp"]["residual_absolute_max"] < 1e-3
        assert m["relative"]["rotation_final"] < 1e-3
        # the video panel draws and measures the frame the controller used (with the
        # shortest path its error angle ended at pi)
        track = panel_track(setup, variant, rec)
        assert abs(track.angle[-1] - rec.angle[-1]) < 1e-3


@pytest.mark.parametrize("rate", [50.0, 100.0, 1000.0])
def test_v_safe_step_with_the_exact_map_never_raises_v_through_pi(rate):
    """Sampled loop: the V-safe step with the exact map, relative axis turning through pi.

    Measured over 60 such tasks per rate: no rise beyond -5e-16 (the paper's split: rises up
    to 1e-7 in 3 of 60, its O(h) erratum-2 term).
    """
    rng = np.random.default_rng(int(rate))
    for _ in range(12):
        pb = _crossing_task(rng, True)
        tr = simulate(pb, "discrete", rate_hz=rate)
        assert np.diff(tr.V).max() <= 1e-12 * max(1.0, tr.V[0])


def test_exact_map_from_a_scenario_file_and_in_a_batch():
    from dualarm.config import parse_scenario
    from dualarm.sim import simulate_batch

    base = {"plant": "frames", "duration": 2.0,
            "initial": {"p1": [0.3, 0.0, 0.0], "p2": [-0.3, 0.0, 0.0],
                        "q1": [1.0, 0.0, 0.0, 0.0], "q2": [0.0, 0.0, 0.6, 0.8]},
            "target": {"p": [0.1, 0.1, 0.0], "q": [1.0, 0.0, 0.0, 0.0]},
            "law": {"translation": {"kind": "barrier"}, "rotation": {"kind": "barrier"}},
            "relative": {"kr": 2.0, "q_rd": [0.2, 0.1, 0.6, 0.77]}}
    paper = parse_scenario(base).problem()
    exact = parse_scenario({**base, "exact_rotation": True}).problem()
    assert not paper.exact_rotation and exact.exact_rotation
    # a batch mixing both (the lanes take the paper's split, the one-scenario kernel the
    # exact map) gives each problem's own single run
    batch = simulate_batch([paper, exact, paper, exact], "rk4", dt=5e-4)
    singles = simulate_batch([paper, exact], "rk4", dt=5e-4, trajectories=True)  # one kernel
    for r, single in zip(batch, singles + singles, strict=True):
        for ch in ("position", "orientation"):
            assert r.metrics[ch]["iae"] == pytest.approx(single.metrics[ch]["iae"], rel=1e-12)
        assert r.V_max_increase == pytest.approx(single.V_max_increase, rel=1e-9, abs=1e-15)
    # the maps differ on this task (the relative axis turns)
    assert batch[0].metrics["orientation"]["iae"] != pytest.approx(
        batch[1].metrics["orientation"]["iae"], rel=1e-9)


def test_batch_lanes_carry_the_branch_like_the_one_scenario_kernel():
    """The lane kernel (metrics only, the paper's split) through pi: the same metrics."""
    from dualarm.sim import simulate_batch

    rng = np.random.default_rng(11)
    problems = [_crossing_task(rng, False) for _ in range(8)]
    lanes = simulate_batch(problems, "rk4", dt=2e-4)
    for pb, r in zip(problems, lanes, strict=True):
        one = simulate(pb, "rk4", dt=2e-4)
        for ch in ("position", "orientation"):
            assert r.metrics[ch]["iae"] == pytest.approx(one.metrics[ch]["iae"], rel=1e-11)
        assert r.V_max_increase < 1e-6  # no jump of the frame (a flip raises V by up to 2)
