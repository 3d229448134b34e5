"""Closed loops: integrators agree, V never increases, V' matches the proofs."""

import numpy as np
import pytest

from dualarm import laws as L
from dualarm.errors import DualArmError
from dualarm.experiments import scenarios as S
from dualarm.relative import PairState, PeriodicRelative
from dualarm.sim import TaskSpaceProblem, commands, simulate, state_vector

PROVEN = ("symmetric", "asymmetric", "barrier")  # laws with a Lyapunov proof


def _cases():
    for name in PROVEN:
        yield f"one_d-{name}", S.one_d(name)
        yield f"planar-{name}", S.planar(name)
        yield f"pose-{name}", S.pose(name)


CASES = dict(_cases())


@pytest.mark.parametrize("key", sorted(CASES))
def test_v_never_increases_continuous(key):
    tr = simulate(CASES[key], "rk4", dt=5e-4)
    assert np.max(np.diff(tr.V)) <= 1e-13
    assert tr.V[-1] < 1e-3 * tr.V[0]


@pytest.mark.parametrize("rate", [100.0, 1000.0])
@pytest.mark.parametrize("key", sorted(CASES))
def test_v_never_increases_at_control_rates(key, rate):
    tr = simulate(CASES[key], "discrete", rate_hz=rate)
    # measured worst increase over these cases: none (all steps decrease V); allow round-off
    assert np.max(np.diff(tr.V)) <= 1e-13
    assert np.all(np.isfinite(tr.alpha_p))


def test_constant_master_slave_is_not_a_lyapunov_decrease():
    """alpha = 1 is outside the theorems: V_a does increase in the planar case."""
    tr = simulate(S.planar("constant"), "rk4", dt=5e-4)
    assert np.max(np.diff(tr.V)) > 1e-7


@pytest.mark.parametrize("key", ["one_d-asymmetric", "planar-barrier", "pose-asymmetric",
                                 "pose-barrier", "pose-symmetric"])
def test_vdot_matches_the_proof(key):
    pb = CASES[key]
    tr = simulate(pb, "rk4", dt=1e-4, output_dt=1e-3)
    vdot_fd = np.gradient(tr.V, tr.t)
    for i in range(5, tr.t.size - 5, 97):
        if pb.plant == "points":
            zp = float(L.logit(tr.alpha_p[i])) if pb.law_p.kind == "barrier" else tr.alpha_p[i]
            x = state_vector(pb, tr.p1[i], None, tr.p2[i], None, zp)
            cmd = commands(pb, tr.t[i], x)
            expected = L.expected_vdot_translation(cmd["e_p"][:pb.dim], 1.0, pb.law_p, zp,
                                                   cmd["c_p"])
        else:
            def z(law, a):
                return float(L.logit(a)) if law.kind == "barrier" else float(a)
            zp, zw = z(pb.law_p, tr.alpha_p[i]), z(pb.law_w, tr.alpha_w[i])
            x = state_vector(pb, tr.p1[i], tr.q1[i], tr.p2[i], tr.q2[i], zp, zw)
            cmd = commands(pb, tr.t[i], x)
            expected = (L.expected_vdot_translation(cmd["e_p"], 1.0, pb.law_p, zp, cmd["c_p"])
                        + L.expected_vdot_rotation(cmd["q_e"][1:], 1.0, pb.law_w, zw,
                                                   cmd["c_w"]))
        scale = max(1e-3, abs(float(expected)))
        assert abs(vdot_fd[i] - expected) <= 2e-3 * scale, (i, vdot_fd[i], expected)


@pytest.mark.parametrize("key", ["one_d-asymmetric", "one_d-barrier", "planar-asymmetric",
                                 "pose-asymmetric", "pose-barrier"])
def test_compiled_rk4_matches_adaptive_reference(key):
    pb = CASES[key]
    a = simulate(pb, "rk4", dt=2.5e-4, output_dt=1e-3)
    b = simulate(pb, "adaptive", rtol=1e-10, atol=1e-12, output_dt=1e-3)
    np.testing.assert_allclose(a.alpha_p, b.alpha_p, atol=2e-6)
    np.testing.assert_allclose(a.error_p, b.error_p, atol=1e-7)
    np.testing.assert_allclose(a.V, b.V, rtol=1e-6, atol=1e-10)
    if pb.plant == "frames":
        np.testing.assert_allclose(a.q1, b.q1, atol=1e-7)
        np.testing.assert_allclose(a.alpha_w, b.alpha_w, atol=2e-6)


def test_compensated_law_equals_cts():
    base = S.planar("symmetric")
    comp = TaskSpaceProblem("points", base.p1, base.p2, base.p_d, law_p=L.constant(0.9),
                            relative=base.relative, duration=base.duration, compensate_p=True)
    a, b = simulate(base, "rk4"), simulate(comp, "rk4")
    np.testing.assert_allclose(a.p1, b.p1, atol=1e-12)
    np.testing.assert_allclose(a.p2, b.p2, atol=1e-12)
    pose_c = TaskSpaceProblem("frames", [1, 0, -.2], [0, .2, .25], [0, 0, 0],
                              law_p=L.constant(0.9), law_w=L.constant(0.1),
                              q1=S.POSE_Q1, q2=S.POSE_Q2, q_d=S.POSE_QD, compensate_p=True,
                              compensate_w=True)
    c, d = simulate(S.pose("symmetric"), "rk4"), simulate(pose_c, "rk4")
    np.testing.assert_allclose(c.q1, d.q1, atol=1e-12)
    np.testing.assert_allclose(c.error_w, d.error_w, atol=1e-12)


@pytest.mark.parametrize("integrator", ["rk4", "discrete", "adaptive"])
def test_quaternions_stay_unit(integrator):
    pb = TaskSpaceProblem("frames", [0, 0, 0], [0.2, 0, 0], [0.3, 0, 0.1],
                          law_p=L.law2(), law_w=L.law4(),
                          relative=PeriodicRelative((0, 0.05, 0, 0.4, 0.2, 0), 1.0),
                          q1=(1, 0, 0, 0), q2=(1, 0, 0, 0), q_d=(0.9, 0.1, 0.3, 0.0),
                          duration=2.0)
    opts = {"rk4": {}, "discrete": {"rate_hz": 200.0}, "adaptive": {}}[integrator]
    tr = simulate(pb, integrator, **opts)
    np.testing.assert_allclose(np.linalg.norm(tr.q1, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(tr.q2, axis=-1), 1.0, atol=1e-15)
    assert np.all((tr.alpha_p > 0) & (tr.alpha_p < 1))


def test_user_callable_relative_task():
    def pinch(t, state: PairState):
        return 0.5 * (state.p1 - state.p2) + np.array([0.0, 0.1 * np.cos(t)])

    pb = TaskSpaceProblem("points", [0, 0], [1, 0], [-0.1, 0.1], law_p=L.law1(),
                          relative=pinch, duration=5.0)
    a = simulate(pb, "adaptive")
    b = simulate(pb, "discrete", rate_hz=2000.0)
    np.testing.assert_allclose(a.error_p[::100], b.error_p[::200][: a.error_p[::100].size],
                               atol=2e-3)
    # a Python callable runs through RK4 too (Python steps over the compiled functions)
    c = simulate(pb, "rk4", dt=1e-3)
    np.testing.assert_allclose(c.error_p, a.error_p, atol=1e-7)
    np.testing.assert_allclose(c.alpha_p, a.alpha_p, atol=1e-7)


def test_bad_problem_inputs():
    with pytest.raises(DualArmError, match="p2"):
        TaskSpaceProblem("points", [0, 0], [1, 0, 0], [0, 0])
    with pytest.raises(DualArmError, match="duration"):
        TaskSpaceProblem("points", [0], [1], [0], duration=0.0)
    with pytest.raises(DualArmError, match="q1"):
        TaskSpaceProblem("frames", [0, 0, 0], [1, 0, 0], [0, 0, 0], q1=(0, 0, 0, 0))
    with pytest.raises(DualArmError, match="integrator"):
        simulate(S.one_d("symmetric"), "euler")


def test_rk4_rejects_an_unstable_step_and_a_diverged_run():
    stiff = TaskSpaceProblem("points", [0], [1], [3], law_p=L.law1(gamma=1e4))
    with pytest.raises(DualArmError, match="too large for RK4"):
        simulate(stiff, "rk4")
    simulate(stiff, "rk4", dt=5e-5, output_dt=1e-3)  # the suggested step works
    wild = TaskSpaceProblem("points", [0], [1], [3], law_p=L.constant(1e9))
    for integrator in ("rk4", "discrete"):
        with pytest.raises(DualArmError, match="diverged"):
            simulate(wild, integrator)


def test_run_size_is_bounded():
    with pytest.raises(DualArmError, match="too long"):
        simulate(TaskSpaceProblem("points", [0], [1], [3], duration=1e7), "rk4")
    with pytest.raises(DualArmError, match="too long"):
        simulate(S.one_d("symmetric"), "rk4", dt=1e-300, output_dt=1e-3)


def test_per_component_relative_gain_and_its_validation():
    from dualarm.relative import RelativeFeedback

    pb = TaskSpaceProblem("points", [0, 0], [1, 0.5], [-0.1, 0.1], law_p=L.law1(),
                          relative=RelativeFeedback((1.0, 2.0)), duration=3.0)
    a, b = simulate(pb, "rk4", dt=2.5e-4), simulate(pb, "adaptive")
    np.testing.assert_allclose(a.error_p, b.error_p, atol=1e-7)
    bad = TaskSpaceProblem("points", [0, 0], [1, 0], [0, 0],
                           relative=RelativeFeedback((1.0, 2.0, 3.0)))
    with pytest.raises(DualArmError, match="kr must be a scalar or 2"):
        simulate(bad, "rk4")
    with pytest.raises(DualArmError, match="kw must be a scalar or 3"):
        TaskSpaceProblem("frames", [0, 0, 0], [1, 0, 0], [0, 0, 0], kw=[1.0, 2.0])


def test_zero_initial_error_settles_at_zero_in_every_integrator():
    pb = TaskSpaceProblem("frames", [0, 0, 0], [0.2, 0, 0], [0.1, 0, 0], q1=(1, 0, 0, 0),
                          q2=(1, 0, 0, 0), q_d=(1, 0, 0, 0), duration=1.0)
    for integrator in ("rk4", "discrete", "adaptive"):
        m = simulate(pb, integrator).metrics
        assert m["orientation"]["settling_time"] == 0.0, integrator
        assert m["position"]["settling_time"] == 0.0, integrator


def test_problem_does_not_alias_the_callers_arrays():
    p1 = np.array([0.0, 0.0])
    pb = TaskSpaceProblem("points", p1, [1.0, 0.0], [0.0, 0.0])
    p1[0] = 5.0
    assert pb.p1[0] == 0.0
