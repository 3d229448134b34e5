"""Moving goals (issue 20): references, the feed-forward, and V along tracking runs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dualarm import laws as L
from dualarm.errors import InvalidInputError
from dualarm.problem import TaskSpaceProblem
from dualarm.references import FunctionReference, PeriodicPath, Waypoints
from dualarm.relative import RelativeFeedback
from dualarm.rotations import quat_conj, quat_mul, quat_to_rotvec
from dualarm.sim import simulate, simulate_batch

T4 = [0.0, 1.5, 3.0, 4.5]
P4 = [[0, 0, 0], [0.05, -0.1, 0], [0.1, 0, 0.05], [0, 0, 0]]
R4 = [[0, 0, 0], [0, 0, 0.3], [0.2, 0, 0], [0, 0, 0]]


def _numeric_twist(ref, t, h=1e-6):
    """Central differences of P and of Q_m: (v, omega) with omega from Q(t+h) Q(t-h)^-1."""
    pa, qa, _, _ = ref(t - h)
    pb, qb, _, _ = ref(t + h)
    v = (pb - pa) / (2 * h)
    w = quat_to_rotvec(quat_mul(qb, quat_conj(qa))) / (2 * h)
    return v, w


# ---------------------------------------------------------------------------- references
@pytest.mark.parametrize("interp", ["minimum-jerk", "spline"])
def test_waypoints_pass_through_knots_and_their_twist_is_the_derivative(interp):
    ref = Waypoints(T4, P4, R4, interp)
    for k, t in enumerate(T4):
        p, q, _, _ = ref(t)
        np.testing.assert_allclose(p, P4[k], atol=1e-12)
        np.testing.assert_allclose(quat_to_rotvec(q), R4[k], atol=1e-12)
    for t in np.linspace(0.05, 4.45, 37):
        _, _, v, w = ref(t)
        vn, wn = _numeric_twist(ref, t)
        np.testing.assert_allclose(v, vn, atol=1e-7)
        np.testing.assert_allclose(w, wn, atol=1e-7)
    # it holds after the last knot, at rest
    p, q, v, w = ref(10.0)
    np.testing.assert_allclose(p, P4[-1], atol=1e-12)
    assert np.all(v == 0) and np.all(w == 0)


def test_minimum_jerk_is_the_quintic_and_stops_at_every_knot():
    ref = Waypoints(T4, P4, R4)
    for tau in (0.0, 0.25, 0.5, 0.9):
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        p, _, _, _ = ref(1.5 + 1.5 * tau)
        np.testing.assert_allclose(p, np.add(P4[1], s * np.subtract(P4[2], P4[1])), atol=1e-13)
    for t in T4:
        _, _, v, w = ref(t)
        assert np.linalg.norm(v) < 1e-12 and np.linalg.norm(w) < 1e-12
    # the orientation moves on the geodesic: a fixed axis within the segment
    r = quat_to_rotvec(quat_mul(ref(2.0)[1], quat_conj(ref(1.5)[1])))
    full = quat_to_rotvec(quat_mul(ref(3.0)[1], quat_conj(ref(1.5)[1])))
    assert abs(abs(np.dot(r, full)) - np.linalg.norm(r) * np.linalg.norm(full)) < 1e-12


def test_spline_moves_through_inner_knots_with_a_continuous_twist():
    ref = Waypoints(T4, P4, R4, "spline")
    for t in T4[1:-1]:
        a = ref(t - 1e-9)
        b = ref(t + 1e-9)
        assert np.linalg.norm(a[2]) > 1e-3  # it does not stop there
        np.testing.assert_allclose(a[2], b[2], atol=1e-6)
        np.testing.assert_allclose(a[3], b[3], atol=1e-6)


def test_periodic_path_twist_is_the_derivative():
    ref = PeriodicPath((0.05, 0.05, 0.0, 0.1, 0.0, 0.2), 0.5, (math.pi / 2, 0, 0, 0, 0, 1.0))
    for t in np.linspace(0.1, 3.0, 13):
        _, _, v, w = ref(t)
        vn, wn = _numeric_twist(ref, t)
        np.testing.assert_allclose(v, vn, atol=1e-7)
        np.testing.assert_allclose(w, wn, atol=1e-7)


@pytest.mark.parametrize("bad, match", [
    (dict(t=[0.5, 1.0], position=[[0, 0, 0]] * 2), "starting at 0"),
    (dict(t=[0.0, 1.0, 1.0], position=[[0, 0, 0]] * 3), "increasing"),
    (dict(t=[0.0, 1.0], position=[[0, 0, 0]]), "2 x 3"),
    (dict(t=[0.0, 1.0], position=[[0, 0, 0]] * 2, rotation=[[0, 0, 0], [0, 0, 3.5]]),
     "less than pi"),
    (dict(t=[0.0, 1.0], position=[[0, 0, 0]] * 2, interpolation="linear"), "interpolation"),
    (dict(t=list(range(40)), position=[[0, 0, 0]] * 40), "2 to 17"),
])
def test_bad_waypoints_name_the_value(bad, match):
    with pytest.raises(InvalidInputError, match=match):
        Waypoints(**bad)


def test_bad_periodic_and_function_and_controller_inputs():
    with pytest.raises(InvalidInputError, match="frequency"):
        PeriodicPath((0.1, 0, 0), 0.0)
    with pytest.raises(InvalidInputError, match="amplitude"):
        PeriodicPath((0.1, 0), 1.0)
    with pytest.raises(InvalidInputError, match="callable"):
        FunctionReference(3.0)
    with pytest.raises(InvalidInputError, match="reference must be"):
        TaskSpaceProblem("frames", [0.5, 0, 0], [-0.5, 0, 0], [0, 0, 0], reference="path")
    bad = FunctionReference(lambda t: ((0, 0), (1, 0, 0, 0), (0, 0, 0), (0, 0, 0)))
    with pytest.raises(InvalidInputError, match="P \\(3\\)"):
        bad(0.0)


# ---------------------------------------------------------------------------- tracking
def _problem(ref, law_p=None, law_w=None, kp=1.0, kw=1.0, ff=True, duration=5.0,
             start=(0.0, 0.0, 0.0), relative=None, exact=False):
    return TaskSpaceProblem(
        "frames", np.add(start, [0.3, 0, 0]), np.add(start, [-0.3, 0, 0]), [0.0, 0.0, 0.0],
        law_p=law_p or L.symmetric(), law_w=law_w or L.symmetric(), kp=kp, kw=kw,
        relative=relative, q1=[1, 0, 0, 0], q2=[1, 0, 0, 0], duration=duration,
        reference=ref, feedforward=ff, exact_rotation=exact)


def test_feedforward_removes_the_lag_of_a_moving_goal():
    ref = Waypoints([0.0, 4.0], [[0, 0, 0], [0.4, 0, 0]], [[0, 0, 0], [0, 0, 0.5]])
    with_ff = simulate(_problem(ref))
    without = simulate(_problem(ref, ff=False))
    # started on the goal: with the goal's twist fed forward the error stays at round-off;
    # with feedback only it lags by about v_d / Kp (peak speed 1.875 * 0.1 m/s)
    assert with_ff.error_p.max() < 1e-12 and with_ff.angle.max() < 1e-12
    assert 0.08 < without.error_p.max() < 0.2
    assert without.angle.max() > 0.05


@pytest.mark.parametrize("pair", [(L.law1(50, 0.1), L.law3(50, 0.25)),
                                  (L.law2(50, 0.1), L.law4(50, 0.25)),
                                  (L.symmetric(), L.symmetric())])
def test_a_tracking_run_from_an_error_converges_and_V_never_rises(pair):
    ref = Waypoints(T4, P4, R4, "spline")
    pb = _problem(ref, *pair, kp=2.0, kw=2.0, duration=6.0, start=(0.1, -0.05, 0.08),
                  relative=RelativeFeedback(kr=2.0, offset=(-0.5, 0.0, 0.0)))
    tr = simulate(pb, dt=5e-4)
    assert np.max(np.diff(tr.V)) <= 1e-12
    assert tr.error_p[-1] < 1e-3 * tr.error_p[0]


REFS = st.one_of(
    st.builds(lambda k, d, s: Waypoints(np.cumsum([0.0] + list(d[:k])).tolist(),
                                        (np.asarray(s[:k + 1]) * [0.1, 0.1, 0.1, 0, 0, 0]
                                         )[:, :3].tolist(),
                                        (np.asarray(s[:k + 1]) * 0.5)[:, 3:].tolist(),
                                        "spline" if k % 2 else "minimum-jerk"),
              st.integers(1, 4), st.lists(st.floats(0.4, 2.0), min_size=4, max_size=4),
              st.lists(st.lists(st.floats(-1, 1), min_size=6, max_size=6), min_size=5,
                       max_size=5)),
    st.builds(lambda a, f: PeriodicPath(np.asarray(a) * [0.1, 0.1, 0.1, 0.3, 0.3, 0.3], f),
              st.lists(st.floats(-1, 1), min_size=6, max_size=6), st.floats(0.1, 0.8)),
)
LAWS = [(L.law1, L.law3), (L.law2, L.law4)]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ref=REFS, which=st.integers(0, 2), gamma=st.floats(1.0, 200.0), k=st.floats(0.0, 1.0),
       kp=st.floats(0.3, 3.0), kw=st.floats(0.3, 3.0), kr=st.floats(0.3, 3.0),
       start=st.lists(st.floats(-0.2, 0.2), min_size=3, max_size=3), moving=st.booleans())
def test_V_is_non_increasing_along_continuous_time_tracking_runs(ref, which, gamma, k, kp,
                                                                 kw, kr, start, moving):
    # laws 1 + 3, laws 2 + 4, or the symmetric split; the relative pose fixed in frame 1 or
    # moving along a trajectory (its rates and frame 1's turning fed forward; its axis turns,
    # so the rotation channel is resolved through the exact map, erratum 2)
    lp, lw = LAWS[which] if which < 2 else (lambda g, k: L.symmetric(),) * 2
    traj = Waypoints([0.0, 2.0], [[0, 0, 0], [0.1, 0, 0]], [[0, 0, 0], [0, 0, 1.0]], "spline")
    pb = _problem(ref, lp(gamma, k), lw(gamma, k), kp=kp, kw=kw, duration=3.0, start=start,
                  relative=RelativeFeedback(kr=kr, offset=(-0.4, 0.1, 0.0),
                                            q_rd=(0.96, 0.0, 0.28, 0.0), feedforward=moving,
                                            trajectory=traj if moving else None),
                  exact=moving)
    tr = simulate(pb, dt=1e-3)
    rise = float(np.max(np.diff(tr.V)))
    assert rise <= 1e-10 * max(1.0, float(tr.V[0])), rise


def test_function_reference_runs_the_same_as_the_compiled_one():
    ref = Waypoints(T4, P4, R4)
    fn = FunctionReference(lambda t: ref(t))
    a = simulate(_problem(ref, L.law1(), L.law3(), start=(0.05, 0, 0), duration=2.0), dt=1e-3)
    b = simulate(_problem(fn, L.law1(), L.law3(), start=(0.05, 0, 0), duration=2.0), dt=1e-3)
    np.testing.assert_allclose(a.error_p, b.error_p, atol=1e-12)
    np.testing.assert_allclose(a.V, b.V, atol=1e-12)


def test_batch_of_moving_and_fixed_goals_matches_single_runs():
    refs = [Waypoints(T4, P4, R4), None, PeriodicPath((0.05, 0.0, 0.02), 0.5),
            Waypoints(T4, P4, R4, "spline")]
    pbs = [_problem(r, L.law2(), L.law4(), start=(0.03, 0.02, 0), duration=2.0) for r in refs]
    batch = simulate_batch(pbs, dt=1e-3)
    for pb, res in zip(pbs, batch, strict=True):
        one = simulate(pb, dt=1e-3)
        assert res.metrics["position"]["iae"] == pytest.approx(one.metrics["position"]["iae"],
                                                                rel=1e-12, abs=1e-15)
    discrete = simulate_batch(pbs, "discrete", rate_hz=500)
    assert all(np.isfinite(r.metrics["position"]["iae"]) for r in discrete)


def test_relative_trajectory_is_followed_with_its_rates_fed_forward():
    # the relative pose turns 2 rad about z in frame 1 and the offset opens by 0.1 m
    traj = Waypoints([0.0, 3.0], [[0, 0, 0], [0.1, 0, 0]], [[0, 0, 0], [0, 0, 2.0]])
    rel = RelativeFeedback(kr=2.0, offset=(-0.6, 0.0, 0.0), trajectory=traj, feedforward=True)
    pb = _problem(None, relative=rel, duration=4.0)
    tr = simulate(pb, dt=5e-4)
    # at the end: p2 - p1 = R1 (offset + P), Q1^-1 Q2 = Exp(2 z)
    q1, q2 = tr.q1[-1], tr.q2[-1]
    qr = quat_mul(quat_conj(q1), q2)
    np.testing.assert_allclose(abs(quat_to_rotvec(qr)[2]), 2.0, atol=1e-6)
    from dualarm.rotations import quat_rotate
    np.testing.assert_allclose(quat_rotate(quat_conj(q1), tr.p2[-1] - tr.p1[-1]),
                               [-0.5, 0.0, 0.0], atol=1e-6)
    # and along the way it tracks (the rates fed forward): small relative error throughout
    t_mid = np.searchsorted(tr.t, 1.5)
    qr = quat_mul(quat_conj(tr.q1[t_mid]), tr.q2[t_mid])
    _, qm, _, _ = traj(tr.t[t_mid])
    assert np.linalg.norm(quat_to_rotvec(quat_mul(qr, quat_conj(qm)))) < 1e-6


def test_scenario_file_targets_are_checked():
    from dualarm.config import parse_scenario
    from dualarm.errors import ScenarioError

    base = {"plant": "frames", "initial": {"p1": [0.3, 0, 0], "p2": [-0.3, 0, 0]},
            "target": {"p": [0, 0, 0]}}
    moving = dict(base, target={"p": [0, 0, 0], "kind": "waypoints", "t": [0.0, 1.0],
                                "position": [[0, 0, 0], [0.1, 0, 0]]})
    pb = parse_scenario(moving).problem()
    assert isinstance(pb.reference, Waypoints) and pb.feedforward
    for target, match in (
            ({"p": [0, 0, 0], "t": [0.0, 1.0]}, "do not apply to kind 'fixed'"),
            ({"p": [0, 0, 0], "kind": "periodic"}, "needs 'amplitude'"),
            ({"p": [0, 0, 0], "kind": "waypoints", "t": [0.0, 1.0],
              "position": [[0, 0, 0]]}, "2 x 3"),
            ({"p": [0, 0, 0], "kind": "periodic", "amplitude": [0.1, 0, 0],
              "t": [0.0, 1.0]}, "do not apply to kind 'periodic'")):
        with pytest.raises(ScenarioError, match=match):
            parse_scenario(dict(base, target=target)).problem()
    points = {"plant": "points", "initial": {"p1": [0.3, 0], "p2": [-0.3, 0]},
              "target": {"p": [0, 0], "kind": "periodic", "amplitude": [0.1, 0.0, 0.2]}}
    with pytest.raises(ScenarioError, match="2 position components"):
        parse_scenario(points)
    points["target"]["amplitude"] = [0.1, 0.0]
    tr = simulate(parse_scenario(points).problem(), dt=1e-3)
    assert tr.p1.shape[1] == 2 and np.all(np.isfinite(tr.error_p))


def test_reference_tables_are_checked():
    from dualarm.core.reference import REFERENCE
    from dualarm.sim import run_records

    pb = _problem(Waypoints(T4, P4, R4), duration=1.0)
    rec = np.array([pb.record()])
    rec[0]["reference"] = 1
    bad = np.zeros(2, REFERENCE)
    bad[1] = Waypoints(T4, P4, R4).record()
    bad[1]["count"] = 40
    with pytest.raises(InvalidInputError, match="1 to 16 segments"):
        run_records(rec, pb.initial_vector()[None, :], 1e-3, 10, refs=bad)
    with pytest.raises(InvalidInputError, match="indices must be in"):
        run_records(rec, pb.initial_vector()[None, :], 1e-3, 10)


def test_relative_feedback_called_directly_follows_its_trajectory():
    from dualarm.relative import PairState

    traj = Waypoints([0.0, 2.0], [[0, 0, 0], [0.1, 0, 0]], [[0, 0, 0], [0, 0, 1.0]])
    rel = RelativeFeedback(kr=2.0, offset=(-0.6, 0.0, 0.0), trajectory=traj)
    g = traj.sample([1.0], (-0.6, 0.0, 0.0), rel.q_rd)[0]
    # at the trajectory's pose there is no feedback: only its rates remain
    q1 = np.array([1.0, 0, 0, 0])
    st = PairState(np.zeros(3), q1, g[:3], g[3:7])
    np.testing.assert_allclose(rel(1.0, st), g[7:13], atol=1e-12)


@pytest.mark.parametrize("law_step", ["discrete", "discrete-frozen"])
def test_discrete_tracking_with_the_feedforward(law_step):
    ref = Waypoints(T4, P4, R4, "spline")
    pb = _problem(ref, L.law1(100, 0.1), L.law3(100, 0.25), duration=5.0,
                  start=(0.05, -0.03, 0.02), relative=RelativeFeedback(kr=2.0))
    tr = simulate(pb, law_step, rate_hz=500)
    lag = simulate(pb.replace(feedforward=False), law_step, rate_hz=500)
    assert tr.error_p[-1] < 0.01 * tr.error_p[0]
    mid = slice(int(0.4 * tr.t.size), int(0.8 * tr.t.size))  # along the path, past the start
    assert lag.error_p[mid].max() > 10 * tr.error_p[mid].max()
    rise = float(np.max(np.diff(tr.V)))
    if law_step == "discrete":
        # the V-safe step predicts with the goal moving at its twist: what is left is the
        # reference's O(h^2) residue over a tick (docs/math.md#tracking)
        assert rise < 1e-8, rise
