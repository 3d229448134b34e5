import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dualarm import laws as L
from dualarm.errors import DualArmError


@pytest.mark.parametrize("c", [-2.0, 0.0, 0.3, 3.0])
def test_asymmetric_step_is_exact_for_frozen_coupling(c):
    law = L.law1(100.0, 0.25)
    sol = solve_ivp(lambda t, a: law.alpha_rate(a, c), (0, 0.01), [0.5], rtol=1e-12,
                    atol=1e-14)
    np.testing.assert_allclose(law.step(0.5, c, 0.01), sol.y[0, -1], rtol=1e-9)


def test_explicit_euler_diverges_where_the_step_does_not():
    law = L.law1(100.0, 0.25)
    c, dt = 3.0, 0.01  # gamma (k + |c|) dt = 3.25 > 2
    a_euler, z = 0.5, 0.5
    for _ in range(50):
        a_euler = a_euler + dt * float(law.alpha_rate(a_euler, c))
        z = float(law.step(z, c, dt))
    assert abs(a_euler) > 1e10
    np.testing.assert_allclose(z, 0.5 + c / (0.25 + 3.0), rtol=1e-12)


@pytest.mark.parametrize("dt", [1e-3, 1e-2, 1.0, 100.0])
@pytest.mark.parametrize("c", [-50.0, -1.0, 0.0, 2.0, 50.0])
def test_barrier_step_keeps_alpha_inside_and_moves_toward_equilibrium(dt, c):
    law = L.law2(100.0, 0.25)
    z = law.initial_state()
    for _ in range(20):
        z_new = float(law.step(z, c, dt))
        a = float(law.alpha(z_new))
        # the logit stays finite (the step never jumps to +-inf), so alpha is inside (0, 1)
        # wherever a double can tell it from 0 and 1
        assert np.isfinite(z_new)
        if abs(z_new) < 36.0:
            assert 0.0 < a < 1.0
        # backward Euler on a decreasing scalar field never overshoots the equilibrium
        assert np.sign(law.drive(law.alpha(z_new), c)) in (0, np.sign(law.drive(law.alpha(z), c)))
        z = z_new


def test_barrier_rate_is_the_papers_law_2():
    law = L.law2(100.0, 0.25)
    for a, c in [(0.3, 1.0), (0.9, -2.0)]:
        z = float(L.logit(a))
        expected = 100.0 * a * (1 - a) * (c - (a - 0.5) * (0.25 + abs(c)))
        np.testing.assert_allclose(law.alpha_rate(z, c), expected, rtol=1e-12)
    law4 = L.law4(100.0, 0.25)
    z = float(L.logit(0.7))
    np.testing.assert_allclose(law4.alpha_rate(z, 1.0), 100 * 0.21 * (1.0 - 0.25 * 0.2),
                               rtol=1e-12)


def test_barrier_lyapunov_accurate_near_the_boundary():
    law = L.law2(1.0, 0.25)
    np.testing.assert_allclose(law.lyapunov(0.0), 0.0, atol=1e-16)
    a = 0.2
    np.testing.assert_allclose(law.lyapunov(L.logit(a)), -0.5 * np.log(4 * a * (1 - a)),
                               rtol=1e-13)
    # alpha within 1e-17 of 1 cannot be held as a double; V still is, and is symmetric
    v_lo, v_hi = law.lyapunov(-40.0), law.lyapunov(40.0)
    assert np.isfinite(v_hi)
    np.testing.assert_allclose(v_hi, v_lo, rtol=1e-14)
    np.testing.assert_allclose(v_lo, 0.5 * (40.0 - np.log(4.0)), rtol=1e-12)


def test_k_zero_has_no_restoring_term():
    law = L.law3(100.0, 0.0)
    assert float(law.step(0.8, 0.0, 0.01)) == pytest.approx(0.8, abs=1e-15)
    law = L.law1(100.0, 0.0)
    assert float(law.step(0.8, 0.0, 0.01)) == pytest.approx(0.8, abs=1e-15)


def test_fixed_laws():
    assert float(L.constant(1.0).step(1.0, 5.0, 0.1)) == 1.0
    assert not L.constant(0.8).adaptive and L.law2().adaptive
    assert isinstance(L.law1(), L.Asymmetric) and isinstance(L.law4(), L.Barrier)
    assert float(L.symmetric().lyapunov(0.5)) == 0.0


@pytest.mark.parametrize("kwargs,match", [
    ({"kind": "asymmetric", "gamma": 0.0}, "gamma"),
    ({"kind": "barrier", "gamma": -1.0}, "gamma"),
    ({"kind": "asymmetric", "k": -0.1}, "k must"),
    ({"kind": "barrier", "alpha0": 1.0}, r"\(0, 1\)"),
    ({"kind": "barrier", "alpha0": 0.0}, r"\(0, 1\)"),
    ({"kind": "master"}, "one of"),
    ({"kind": "asymmetric", "alpha0": float("nan")}, "finite"),
])
def test_bad_law_parameters(kwargs, match):
    with pytest.raises(DualArmError, match=match):
        L.make_law(**kwargs)


@pytest.mark.parametrize("law", [L.symmetric(), L.constant(1.0), L.constant(0.3), L.law1(),
                                 L.law2(), L.law3(), L.law4(), L.law2(gamma=1e4, k=0.0),
                                 L.law1(k=0.0)])
def test_scalar_fast_path_matches_the_vectorised_step(law):
    rng = np.random.default_rng(7)
    z = law.initial_state()
    for _ in range(300):
        c = float(rng.normal(scale=rng.choice([1e-3, 0.3, 5.0])))
        dt = float(rng.choice([1e-3, 2e-3, 1e-2]))
        ref = float(law.step(np.array([z, z]), np.array([c, c]), dt)[0])
        got = law.step_scalar(z, c, dt)
        assert got == pytest.approx(ref, rel=1e-12, abs=1e-12)
        assert law.alpha_scalar(got) == pytest.approx(float(law.alpha(ref)), rel=1e-12,
                                                      abs=1e-15)
        assert law.lyapunov_scalar(got) == pytest.approx(float(law.lyapunov(ref)), rel=1e-9,
                                                         abs=1e-14)
        z = ref
