"""Property tests of the public API (hypothesis, derandomised: every run draws the same cases).

a. frames and resolution (:mod:`dualarm.frames`): unit quaternions to 1e-12, no NaN,
   ``v2 - v1 = v_rd`` and the ECTS round trip;
b. one law step (:meth:`CooperationLaw.step`) at any step ``dt``: the asymmetric step is the
   exact contraction towards ``alpha* = 1/2 + c / d``, the barrier step never overshoots and
   keeps ``alpha`` in ``(0, 1]``;
c. the controller (:func:`dualarm.sim.commands`) at random states: finite, resolution holds;
d. continuous time (``"rk4"`` at 0.1 ms, ``"adaptive"``): ``V`` non-increasing for the proven
   laws wherever the proofs apply (``k > 0`` not needed, scalar ``Kr``, ``Q_rd = 1``;
   docs/math.md#erratum-2), unit quaternions, barrier alpha in ``(0, 1)``;
e. discrete time (``"discrete"``, 100 Hz - 1 kHz): what holds for ANY gains (bounded alpha,
   unit quaternions, no divergence) and the sufficient condition under which ``V`` is
   non-increasing (found and checked with hypothesis; see docs/guide/reliability.md); the
   counterexamples found outside it are explicit regression tests;
f. the default discrete step is safe at 100 Hz on the paper's scenarios.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from dualarm import frames as F
from dualarm import laws as L
from dualarm.experiments import scenarios as S
from dualarm.relative import PeriodicRelative, RelativeFeedback
from dualarm.sim import TaskSpaceProblem, commands, simulate, simulate_batch

_HEALTH = [HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large]


def _settings(n: int) -> settings:
    return settings(max_examples=n, deadline=None, derandomize=True,
                    suppress_health_check=_HEALTH)


def fl(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vec(n: int, lo: float = -1.0, hi: float = 1.0) -> st.SearchStrategy[tuple[float, ...]]:
    return st.tuples(*[fl(lo, hi)] * n)


@st.composite
def quats(draw: st.DrawFn) -> np.ndarray:
    """A unit quaternion of either sign (norm of the draw kept away from 0)."""
    q = np.array(draw(vec(4)))
    n = float(np.linalg.norm(q))
    assume(n > 0.1)
    return q / n


def unit_err(q: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.norm(np.atleast_2d(q), axis=-1) - 1.0)))


# ------------------------------------------------------------------ a. frames and resolution
@_settings(300)
@given(q1=quats(), q2=quats(), p1=vec(3), p2=vec(3), a_p=fl(-0.5, 1.5), a_w=fl(-0.5, 1.5))
def test_frames_are_finite_and_unit(q1, q2, p1, p2, a_p, a_w) -> None:
    p_a, q_a = F.absolute_frame(p1, q1, p2, q2)
    p_e, q_e = F.extended_absolute_frame(p1, q1, p2, q2, a_p, a_w)
    _, q_r = F.relative_frame(p1, q1, p2, q2)
    for q in (q_a, q_e, q_r):
        assert np.all(np.isfinite(q)) and unit_err(q) <= 1e-12
    np.testing.assert_allclose(p_a, (np.asarray(p1) + np.asarray(p2)) / 2, atol=1e-15)
    np.testing.assert_allclose(p_e, a_p * np.asarray(p1) + (1 - a_p) * np.asarray(p2),
                               atol=1e-14)
    # alpha = 1 is frame 1, alpha = 0 frame 2 (as rotations: up to the sign of Q)
    for a, ref in ((1.0, q1), (0.0, q2)):
        _, q = F.extended_absolute_frame(p1, q1, p2, q2, a, a)
        assert abs(abs(float(np.dot(q, ref))) - 1.0) <= 1e-12


@_settings(300)
@given(v_ad=vec(6, -5, 5), v_rd=vec(6, -5, 5), a_p=fl(-0.5, 1.5), a_w=fl(-0.5, 1.5))
def test_resolution_round_trip(v_ad, v_rd, a_p, a_w) -> None:
    v1, v2 = F.resolve(v_ad, v_rd, a_p, a_w)
    np.testing.assert_allclose(v2 - v1, v_rd, rtol=0, atol=1e-13)
    v_ae, v_r = F.ects_twists(v1, v2, a_p, a_w)
    np.testing.assert_allclose(v_ae, v_ad, rtol=0, atol=1e-13)
    np.testing.assert_allclose(F.disturbance(v_r, v_ae, a_p, a_w), (v1 + v2) / 2, atol=1e-13)


# ------------------------------------------------------------------ b. one law step
@_settings(500)
@given(gamma=fl(1e-2, 1e3), k=fl(0.0, 5.0), use_abs=st.booleans(), alpha=fl(-2.0, 3.0),
       c=fl(-10.0, 10.0), dt=fl(1e-6, 10.0))
def test_asymmetric_step_is_the_exact_contraction(gamma, k, use_abs, alpha, c, dt) -> None:
    law = L.Asymmetric(0.5, gamma, k, use_abs)
    d = float(law.damping(c))
    assume(d > 1e-6)
    a_star = 0.5 + c / d
    nxt = law.step_scalar(alpha, c, dt)
    assert math.isfinite(nxt)
    # exact solution of alpha' = gamma (c - (alpha - 1/2) d) with c frozen: no overshoot
    expected = a_star + (alpha - a_star) * math.exp(-gamma * d * dt)
    assert abs(nxt - expected) <= 1e-12 * (1.0 + abs(alpha) + abs(a_star))
    assert abs(nxt - a_star) <= abs(alpha - a_star) * (1 + 1e-12) + 1e-15


@_settings(500)
@given(gamma=fl(1e-2, 1e3), k=fl(0.0, 5.0), use_abs=st.booleans(), alpha=fl(1e-6, 1 - 1e-6),
       c=fl(-10.0, 10.0), dt=fl(1e-6, 10.0))
def test_barrier_step_stays_inside_and_never_overshoots(gamma, k, use_abs, alpha, c,
                                                        dt) -> None:
    law = L.Barrier(0.5, gamma, k, use_abs)
    z = float(L.logit(alpha))
    z1 = law.step_scalar(z, c, dt)
    a1 = law.alpha_scalar(z1)
    # alpha = sigmoid(z) is in (0, 1) for every finite z; in doubles it rounds to 1.0 once
    # z > 36.7 and underflows to 0.0 once z < -745 (hypothesis: gamma = 249, k = 0, c = -3,
    # dt = 1 s takes z from 0 to -747); the state z itself stays finite and exact
    assert math.isfinite(z1) and 0.0 <= a1 <= 1.0
    if abs(z1) <= 36.0:
        assert 0.0 < a1 < 1.0
    drive0 = float(law.drive(alpha, c))
    drive1 = float(law.drive(a1, c))
    # backward Euler in z: the drive s = c - (alpha - 1/2) d keeps its sign (monotone)
    assert drive0 * drive1 >= -1e-9 * (abs(drive0) + 1.0)
    if drive0 > 0:
        assert z1 >= z
    elif drive0 < 0:
        assert z1 <= z


def test_barrier_step_where_plain_newton_cycled() -> None:
    # found by the test above: from alpha = 1/4 with gamma dt d = 16 (c = 0), the former
    # plain (clamped) Newton iteration cycled between y ~ +-3 and returned after 60 steps a
    # point that is no root, alpha+ = 0.999 (overshooting alpha* = 1/2). The root of
    # y - z + h (sigmoid(y) - 1/2) d = 0, found independently by bisection:
    from scipy.optimize import brentq

    law = L.Barrier(0.5, 1.0, 2.0, False)
    z = float(L.logit(0.25))
    root = brentq(lambda y: y - z + 8.0 * (float(L.sigmoid(y)) - 0.5) * 2.0, -20.0, 20.0,
                  xtol=1e-15)
    z1 = law.step_scalar(z, 0.0, 8.0)
    assert abs(z1 - root) <= 1e-12 and 0.25 < law.alpha_scalar(z1) < 0.5


# ------------------------------------------------------------------ scenarios
LAWS = ("law1", "law2", "law3", "law4")


def _law(name: str, gamma: float, k: float, alpha0: float) -> L.CooperationLaw:
    return {"law1": L.law1, "law2": L.law2, "law3": L.law3, "law4": L.law4}[name](
        gamma, k, alpha0)


@st.composite
def problems(draw: st.DrawFn, paper_gains: bool = False, periodic: bool = False,
             k_min: float = 0.0, plant: str | None = None,
             duration: float = 1.0) -> TaskSpaceProblem:
    """A random problem: frames or points (n = 1..3), a proven law on each channel."""
    plant = plant or draw(st.sampled_from(("points", "frames")))
    n = 3 if plant == "frames" else draw(st.integers(1, 3))
    names = ("law1", "law2") if plant == "points" else LAWS
    name = draw(st.sampled_from(names + ("symmetric",)))
    if paper_gains:
        gamma, k, kp, kw, kr = 100.0, 0.25, 1.0, 1.0, 1.0
    else:
        gamma, k = draw(fl(1.0, 500.0)), draw(fl(k_min, 2.0))
        kp, kw, kr = draw(fl(0.2, 5.0)), draw(fl(0.2, 5.0)), draw(fl(0.2, 5.0))
    a0 = draw(fl(0.05, 0.95))
    sym = L.symmetric()
    if name == "symmetric":
        lp, lw = sym, sym
    elif name in ("law3", "law4"):
        lp, lw = sym, _law(name, gamma, k, a0)
    else:
        lp = _law(name, gamma, k, a0)
        lw = _law("law4" if name == "law2" else "law3", gamma, k, draw(fl(0.05, 0.95)))
    if plant == "points":
        lw = sym
    rel: RelativeFeedback | PeriodicRelative
    m = 6 if plant == "frames" else n
    if periodic:
        rel = PeriodicRelative(draw(vec(m, -0.5, 0.5)), draw(fl(0.2, 2.0)), draw(fl(0, 6.3)))
    else:
        rel = RelativeFeedback(kr)
    frames = plant == "frames"
    return TaskSpaceProblem(plant, draw(vec(n)), draw(vec(n)), draw(vec(n)), law_p=lp,
                            law_w=lw, relative=rel, kp=kp, kw=kw,
                            q1=draw(quats()) if frames else None,
                            q2=draw(quats()) if frames else None,
                            q_d=draw(quats()) if frames else None, duration=duration)


def _check_bounded(pb: TaskSpaceProblem, tr) -> None:  # type: ignore[no-untyped-def]
    assert np.all(np.isfinite(tr.V)) and np.all(np.isfinite(tr.p1))
    if pb.plant == "frames":
        assert unit_err(tr.q1) <= 1e-12 and unit_err(tr.q2) <= 1e-12
    for law, a in ((pb.law_p, tr.alpha_p), (pb.law_w, tr.alpha_w)):
        if a is None or not law.adaptive:
            continue
        assert np.all(np.isfinite(a))
        if law.kind == "barrier":
            assert np.all((a > 0.0) & (a <= 1.0))
        elif law.use_abs:  # exact step: alpha - 1/2 a convex combination with c / (k + |c|)
            assert np.all(np.abs(a - 0.5) <= max(abs(law.alpha0 - 0.5), 1.0) + 1e-12)


# ------------------------------------------------------------------ c. controller
@_settings(200)
@given(pb=problems(), t=fl(0.0, 5.0), data=st.data())
def test_controller_is_finite_and_resolves_exactly(pb, t, data) -> None:
    x = pb.initial_vector()
    for law, i in ((pb.law_p, 14), (pb.law_w, 15)):
        if law.adaptive:
            x[i] = float(law.initial_state()) + data.draw(fl(-3.0, 3.0))
    ctl = commands(pb, t, x)
    for name in ("v1", "v2", "v_rd", "e_p", "q_e"):
        assert np.all(np.isfinite(ctl[name])), name
    np.testing.assert_allclose(ctl["v2"] - ctl["v1"], ctl["v_rd"], rtol=0, atol=1e-12)
    assert unit_err(ctl["q_e"]) <= 1e-12 and ctl["q_e"][0] >= 0.0
    lam = np.r_[[ctl["alpha_p"]] * 3, [ctl["alpha_w"]] * 3]
    v_ad = (ctl["v1"] + ctl["v2"]) / 2 - (lam - 0.5) * ctl["v_rd"]
    n = pb.dim
    np.testing.assert_allclose(v_ad[:n], pb.kp * ctl["e_p"][:n], rtol=1e-12, atol=1e-12)
    if pb.plant == "frames":
        np.testing.assert_allclose(v_ad[3:], pb.kw * ctl["q_e"][1:], rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ d. continuous time
@_settings(60)
@given(pb=problems())
def test_continuous_v_never_increases(pb) -> None:
    # RK4 at 0.1 ms; scalar Kr and Q_rd = 1 keep the relative rotation axis constant, which
    # the rotation proof needs (docs/math.md#erratum-2)
    r = simulate_batch([pb], "rk4", dt=1e-4, output_dt=1e-4, trajectories=True)[0]
    tr = r.trajectory
    _check_bounded(pb, tr)
    assert r.V_max_increase <= 1e-12 * max(1.0, float(tr.V[0])), r.V_max_increase


def test_barrier_alpha_rounds_to_one_with_k_zero() -> None:
    # found by test_continuous_v_never_increases: law 2 with k = 0 and a large gamma drives
    # z = logit(alpha) past 36.7, where sigmoid(z) rounds to 1.0 in doubles; z, V (from z,
    # overflow-free) and the closed loop stay finite and V still never increases
    pb = TaskSpaceProblem("points", [0.0], [1.0], [0.0], law_p=L.law2(332.0, 0.0),
                          relative=RelativeFeedback(5.0), duration=1.0)
    r = simulate_batch([pb], "rk4", dt=1e-4, output_dt=1e-4, trajectories=True)[0]
    tr = r.trajectory
    assert np.any(tr.alpha_p == 1.0) and np.all(np.isfinite(tr.V))
    assert r.V_max_increase <= 1e-12


@_settings(15)
@given(pb=problems(duration=0.5))
def test_adaptive_v_never_increases(pb) -> None:
    tr = simulate(pb, "adaptive", output_dt=5e-3)
    _check_bounded(pb, tr)
    # DOP853 at rtol 1e-10: V is sampled, the local error bound is the tolerance
    assert float(np.max(np.diff(tr.V))) <= 1e-9 * max(1.0, float(tr.V[0]))


# ------------------------------------------------------------------ e. discrete time
RATES = fl(100.0, 1000.0)


@_settings(150)
@given(pb=problems(periodic=True, duration=2.0), rate=RATES)
def test_discrete_any_gains_bounded_with_periodic_tasks(pb, rate) -> None:
    r = simulate_batch([pb], "discrete", rate_hz=rate, trajectories=True, errors="flag")[0]
    assert not r.diverged
    _check_bounded(pb, r.trajectory)


def stiffness(pb: TaskSpaceProblem, rate: float) -> float:
    """``N = gamma h |v_rd(0)|^2 / K`` of the adaptive channels (``h = 1 / rate``).

    Translation: ``|v_rd| = Kr |p1 - p2|``, ``K = Kp``; rotation: ``|w_rd| <= Kr``
    (``|eps_r| <= 1``), ``K = Kw``. The largest over the channels.
    """
    h = 1.0 / rate
    kr = float(np.max(np.atleast_1d(pb.relative.kr)))  # type: ignore[union-attr]
    n = 0.0
    if pb.law_p.adaptive:
        n = pb.law_p.gamma * h * (kr * float(np.linalg.norm(pb.p1 - pb.p2))) ** 2 \
            / float(np.min(pb.kp))
    if pb.plant == "frames" and pb.law_w.adaptive:
        n = max(n, pb.law_w.gamma * h * kr ** 2 / float(np.min(pb.kw)))
    return n


@_settings(200)
@given(pb=problems(k_min=0.05, duration=2.0), rate=RATES)
def test_discrete_v_never_increases_when_sampled_fast_enough(pb, rate) -> None:
    # Sufficient condition (empirical, docs/guide/reliability.md): k >= 0.05, N <= 1 and
    # Kp h, Kw h, Kr h <= 0.1. Under ZOH the law moves alpha within the tick while e is held,
    # so V_asym can grow by ~ gamma h s^2 / 2 per tick before the -(alpha - 1/2) c term of V_a
    # pays for it at the next one; N bounds that against the decrease -h e^T K e.
    h = 1.0 / rate
    kr = float(np.max(np.atleast_1d(pb.relative.kr)))  # type: ignore[union-attr]
    assume(stiffness(pb, rate) <= 1.0)
    assume(max(float(np.max(pb.kp)), float(np.max(pb.kw)), kr) * h <= 0.1)
    r = simulate_batch([pb], "discrete", rate_hz=rate, trajectories=True)[0]
    _check_bounded(pb, r.trajectory)
    assert r.V_max_increase <= 1e-12 * max(1.0, float(r.trajectory.V[0])), r.V_max_increase


_I = (1.0, 0.0, 0.0, 0.0)
_Z180 = (0.0, 0.0, 0.0, 1.0)


def _frames(law: L.CooperationLaw, rotation: bool, p2: tuple[float, ...], kp: float,
            kr: float, q1: tuple[float, ...] = _I, q2: tuple[float, ...] = _I
            ) -> TaskSpaceProblem:
    sym = L.symmetric()
    return TaskSpaceProblem("frames", (0.0, 0.0, 0.0), p2, (0.0, 0.0, 0.0),
                            law_p=sym if rotation else law, law_w=law if rotation else sym,
                            relative=RelativeFeedback(kr), kp=kp, kw=1.0, q1=q1, q2=q2,
                            q_d=_I, duration=2.0)


# Counterexamples hypothesis found (tests/test_properties.py searches, 300 examples per law,
# gains gamma in [1, 1000], k in [0, 2], Kp, Kw, Kr in [0.2, 5], 100 Hz - 1 kHz), shrunk.
# Each raises V at 100 Hz (by the measured amount), is outside the sufficient condition
# (N > 1 or k < 0.05) and is safe at 1 kHz (and its continuous run never increases V).
COUNTEREXAMPLES = {
    # N = 12 * 0.01 * 25 / 1 = 3: +1.29e-5 at the first tick
    "law1": (_frames(L.law1(12.0, 1.0, 0.5), False, (0.0, 0.0, 1.0), 1.0, 5.0), 1.29e-5),
    # N = 24 * 0.01 * 25 / 0.5 = 12: +2.97e-5 at the first tick
    "law2": (_frames(L.law2(24.0, 1.0, 0.5), False, (0.0, 0.0, 1.0), 0.5, 5.0), 2.97e-5),
    # k = 0.0117 < 0.05 (N = 0.16), relative rotation of pi: +3.84e-5 at tick 52
    "law3": (_frames(L.law3(1.0, 0.01171875, 0.25), True, (0.0, 0.0, 0.0), 1.0, 4.0,
                     q1=_Z180), 3.84e-5),
    # N = 41 * 0.01 * 25 / 1 = 10.25, relative rotation of pi
    "law4": (_frames(L.law4(41.0, 1.0, 0.5), True, (0.0, 0.0, 0.0), 1.0, 5.0, q2=_Z180),
             4.79e-5),
}


@pytest.mark.parametrize("name", sorted(COUNTEREXAMPLES))
def test_discrete_counterexample(name: str) -> None:
    # found against the former step ("discrete-frozen"), which still raises V by as much;
    # the V-safe step of "discrete" does not raise it, at 100 Hz or 50 Hz
    pb, increase = COUNTEREXAMPLES[name]
    slow = simulate_batch([pb], "discrete-frozen", rate_hz=100.0)[0]
    assert slow.V_max_increase == pytest.approx(increase, rel=0.01)
    for rate in (50.0, 100.0):
        safe = simulate_batch([pb], "discrete", rate_hz=rate, trajectories=True)[0]
        assert safe.trajectory is not None
        assert safe.V_max_increase <= 1e-12 * max(1.0, float(safe.trajectory.V[0]))
    assert stiffness(pb, 100.0) > 1.0 or pb.law_p.k < 0.05 or pb.law_w.k < 0.05
    fast = simulate_batch([pb], "discrete", rate_hz=1000.0)[0]
    assert fast.V_max_increase <= 1e-12
    cont = simulate_batch([pb], "rk4", dt=1e-4)[0]
    assert cont.V_max_increase <= 1e-12


def test_k_zero_raises_v_at_any_rate_with_the_former_step() -> None:
    # k = 0 leaves V' = 0 where e_p = 0 and c = 0: the held split then moves e_p and V grows by
    # (h (alpha - 1/2) |p_rd|)^2 / 2 at the first tick, at every rate (O(h^2), not round-off),
    # under the former step; the V-safe step moves alpha toward 1/2 first and V does not rise
    pb = TaskSpaceProblem("points", [0.0], [0.0], [0.0], law_p=L.law1(1.0, 0.0, 0.25),
                          relative=RelativeFeedback(1.0, (0.5,)), duration=0.1)
    for rate in (100.0, 1000.0):
        h = 1.0 / rate
        r = simulate_batch([pb], "discrete-frozen", rate_hz=rate)[0]
        assert r.V_max_increase == pytest.approx((h * 0.25 * 0.5) ** 2 / 2, rel=1e-6)
        safe = simulate_batch([pb], "discrete", rate_hz=rate, trajectories=True)[0]
        assert safe.trajectory is not None and safe.trajectory.alpha_p[-1] > 0.25  # it moved
        assert safe.V_max_increase <= 1e-12 * max(1.0, float(safe.trajectory.V[0]))


# ------------------------------------------------------------------ f. 100 Hz, paper
PAPER = [(f"{sc.__name__}-{name}", sc(name)) for sc in (S.one_d, S.planar, S.pose)
         for name in ("symmetric", "asymmetric", "barrier")]


@pytest.mark.parametrize("label,pb", PAPER, ids=[p[0] for p in PAPER])
def test_default_discrete_step_is_safe_at_100_hz(label: str, pb: TaskSpaceProblem) -> None:
    r = simulate_batch([pb], "discrete", rate_hz=100.0, trajectories=True)[0]
    tr = r.trajectory
    _check_bounded(pb, tr)
    assert r.V_max_increase <= 1e-12 * max(1.0, float(tr.V[0])), r.V_max_increase
    assert tr.V[-1] < 1e-3 * tr.V[0]  # and it converges


def test_master_slave_is_not_a_lyapunov_law() -> None:
    # the constant law (alpha = 1) on the planar scenario: V = 1/2 |e_p|^2 grows in continuous
    # time too (V' = -e^T Kp e - (alpha - 1/2) c, c > 0), by ~2e-3 V' per ms at any step: no
    # control period makes it "safe" in the V sense (docs/guide/reliability.md)
    pb = S.planar("constant")
    incs = [simulate_batch([pb], "discrete", rate_hz=rate)[0].V_max_increase
            for rate in (1000.0, 10000.0)]
    assert incs[0] > 0 and incs[1] > 0
    assert incs[0] / incs[1] == pytest.approx(10.0, rel=0.05)  # per-step increase ~ h V'
