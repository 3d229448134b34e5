"""Every path through the compiled closed loop against an independent oracle (property tests).

Hypothesis draws scenarios (points of dimension 1-3 and frames; per-axis gains; offsets;
non-unit ``q_rd``; each law kind on each channel; feedback and periodic relative tasks;
random, non-normalised quaternions of either sign; T in [1, 2] s) and checks

a. the compiled controller (:func:`dualarm.sim.commands`) against :mod:`tests.oracle` at
   random states;
b. ``"rk4"``, ``"adaptive"``, ``"discrete"`` at 20 kHz and :func:`simulate_batch`
   (serial and threads=2) against each other and against the oracle's DOP853 run;
c. the digital controller at 100 Hz - 1 kHz on the proven laws: bounded alphas (barrier
   in (0, 1)), unit quaternions, no divergence; ``V`` non-increasing with the paper's
   gains. With other gains ``V`` can increase under zero-order hold: the counterexamples
   hypothesis found against the former law step (``"discrete-frozen"``) pass with the
   V-safe step of ``"discrete"`` and still fail with the former one (docs/math.md#discrete);
d. the former ``q_rd`` normalisation bug.

Frames runs compare against the oracle only where the closed loop is continuous: the
strategy keeps runs away from shortest-path boundaries (see :func:`specs`).

All tests are derandomised (reproducible). The tolerances are the measured worst
differences over many more examples than the suite runs, times a safety factor; the
figures are in the comments.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, event, example, given, settings
from hypothesis import strategies as st

from dualarm import laws as L
from dualarm.relative import PeriodicRelative, RelativeFeedback
from dualarm.sim import TaskSpaceProblem, commands, simulate, simulate_batch, state_vector
from tests import oracle as O

# DUALARM_PATHS_SCALE=k runs k times more examples (how the tolerances were measured)
_SCALE = int(os.environ.get("DUALARM_PATHS_SCALE", "1"))
_HEALTH = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]


def _examples(n: int) -> settings:
    return settings(max_examples=n * _SCALE, deadline=None, derandomize=True,
                    suppress_health_check=_HEALTH)


FAST = _examples(200)  # compiled runs only (a few ms each)
SLOW = _examples(30)   # oracle or Python-stepped runs (up to 0.7 s each)

LAW_KINDS = ("symmetric", "constant", "asymmetric", "barrier", "compensated")
PROVEN = ("symmetric", "asymmetric", "barrier")


# ------------------------------------------------------------------------- scenarios
@dataclass(frozen=True)
class LawSpec:
    kind: str          # one of LAW_KINDS
    alpha0: float
    gamma: float
    k: float

    def package(self, translation: bool) -> L.CooperationLaw:
        if self.kind == "symmetric":
            return L.symmetric()
        if self.kind in ("constant", "compensated"):
            return L.constant(self.alpha0)
        if self.kind == "asymmetric":
            f = L.law1 if translation else L.law3
        else:
            f = L.law2 if translation else L.law4
        return f(self.gamma, self.k, self.alpha0)

    def oracle(self, translation: bool) -> O.Law:
        if self.kind == "symmetric":
            return O.Law("fixed", 0.5)
        if self.kind in ("constant", "compensated"):
            return O.Law("fixed", self.alpha0)
        return O.Law(self.kind, self.alpha0, self.gamma, self.k, use_abs=translation)

    @property
    def compensate(self) -> bool:
        return self.kind == "compensated"


@dataclass(frozen=True)
class Spec:
    """One scenario, built both as a :class:`TaskSpaceProblem` and as an oracle one."""

    plant: str
    p1: tuple[float, ...]
    p2: tuple[float, ...]
    p_d: tuple[float, ...]
    kp: tuple[float, ...]
    kw: tuple[float, ...]
    law_p: LawSpec
    law_w: LawSpec
    relative: str      # "feedback" or "periodic"
    kr: tuple[float, ...]
    offset: tuple[float, ...]
    q_rd: tuple[float, ...]
    amplitude: tuple[float, ...]
    frequency: float
    phase: float
    q1: tuple[float, ...]
    q2: tuple[float, ...]
    q_d: tuple[float, ...]
    duration: float

    @property
    def frames(self) -> bool:
        return self.plant == "frames"

    @property
    def n(self) -> int:
        return len(self.p_d)

    def relative_task(self) -> RelativeFeedback | PeriodicRelative:
        if self.relative == "feedback":
            return RelativeFeedback(self.kr, self.offset, self.q_rd if self.frames
                                    else (1.0, 0.0, 0.0, 0.0))
        return PeriodicRelative(self.amplitude, self.frequency, self.phase)

    def problem(self) -> TaskSpaceProblem:
        f = self.frames
        return TaskSpaceProblem(
            self.plant, self.p1, self.p2, self.p_d, law_p=self.law_p.package(True),
            law_w=self.law_w.package(False), relative=self.relative_task(), kp=self.kp,
            kw=self.kw, q1=self.q1 if f else None, q2=self.q2 if f else None,
            q_d=self.q_d if f else None, duration=self.duration,
            compensate_p=self.law_p.compensate, compensate_w=self.law_w.compensate and f)

    def oracle(self) -> O.Scenario:
        rel: O.Feedback | O.Periodic
        if self.relative == "feedback":
            rel = O.Feedback(self.kr, self.offset, self.q_rd if self.frames
                             else (1.0, 0.0, 0.0, 0.0))
        else:
            rel = O.Periodic(self.amplitude, self.frequency, self.phase)
        f = self.frames
        return O.Scenario(
            self.plant, self.p_d, self.kp, self.law_p.oracle(True), rel, self.p1, self.p2,
            self.duration, q_d=self.q_d, kw=self.kw,
            law_w=self.law_w.oracle(False) if f else O.Law("fixed", 0.5),
            q1=self.q1, q2=self.q2, compensate_p=self.law_p.compensate,
            compensate_w=self.law_w.compensate and f)


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def _vec(n: int, lo: float, hi: float) -> st.SearchStrategy[tuple[float, ...]]:
    return st.tuples(*([_floats(lo, hi)] * n))


# a quaternion of any sign and a norm in [0.2, 2] (the package and the oracle normalise)
QUATS = _vec(4, -1.0, 1.0).map(
    lambda q: q if math.sqrt(sum(c * c for c in q)) >= 0.2 else (q[0] + 1.0,) + q[1:])


@st.composite
def rotations(draw: st.DrawFn, max_angle: float) -> np.ndarray:
    """A unit quaternion of angle at most ``max_angle`` (rad), ``w >= 0``."""
    axis = np.array(draw(_vec(3, -1.0, 1.0)))
    n = float(np.linalg.norm(axis))
    angle = draw(_floats(0.0, max_angle))
    return O.qexp(axis / n * angle) if n > 1e-6 else np.array([1.0, 0.0, 0.0, 0.0])


@st.composite
def scaled(draw: st.DrawFn, q: np.ndarray) -> tuple[float, ...]:
    """``q`` times a random sign and norm in [0.3, 3] (what callers may pass)."""
    s = draw(_floats(0.3, 3.0)) * draw(st.sampled_from((1.0, -1.0)))
    return tuple(float(c) for c in s * q)


@st.composite
def law_specs(draw: st.DrawFn, kinds: tuple[str, ...] = LAW_KINDS) -> LawSpec:
    kind = draw(st.sampled_from(kinds))
    lo, hi = {"symmetric": (0.5, 0.5), "constant": (0.0, 1.0), "compensated": (0.0, 1.0),
              "asymmetric": (0.05, 0.95), "barrier": (0.02, 0.98)}[kind]
    alpha0 = draw(_floats(lo, hi))
    return LawSpec(kind, alpha0, draw(_floats(1.0, 100.0)), draw(_floats(0.0, 1.0)))


@st.composite
def specs(draw: st.DrawFn, plants: tuple[str, ...] = ("points", "frames"),
          kinds: tuple[str, ...] = LAW_KINDS,
          relatives: tuple[str, ...] = ("feedback", "periodic"),
          any_rotation: bool = False, scalar_rotation_kr: bool = False,
          unit_q_rd: bool = False) -> Spec:
    """A scenario. Orientations: with ``any_rotation`` all quaternions are arbitrary;
    otherwise ``Q1^-1 Q2`` and ``Q_rd`` are within 1.5 rad of identity and ``Q_d`` within
    2.5 rad of the initial CTS orientation, so that no run reaches a shortest-path
    boundary (relative angle pi, ``eta_e = 0``), where the CTS and the controller are
    discontinuous (random quaternions put a third of the runs across one)."""
    plant = draw(st.sampled_from(plants))
    frames = plant == "frames"
    n = 3 if frames else draw(st.integers(1, 3))
    m = 6 if frames else n
    kr = draw(_vec(m, 0.5, 3.0))
    if scalar_rotation_kr and frames:
        kr = kr[:3] + (kr[3],) * 3
    p1, p2 = draw(_vec(n, -1.0, 1.0)), draw(_vec(n, -1.0, 1.0))
    if any_rotation:
        q1, q2, q_d, q_rd = (draw(QUATS) for _ in range(4))
    else:
        u1 = O.qunit(draw(QUATS))
        u2 = O.qmul(u1, draw(rotations(1.5)))
        _, q_a = O.cts(np.zeros(3), u1, np.zeros(3), u2)
        q1, q2 = draw(scaled(u1)), draw(scaled(u2))
        q_d = draw(scaled(O.qmul(draw(rotations(2.5)), q_a)))
        q_rd = draw(scaled(draw(rotations(1.5))))
    if unit_q_rd:
        q_rd = (1.0, 0.0, 0.0, 0.0)
    return Spec(
        plant=plant, p1=p1, p2=p2, p_d=draw(_vec(n, -1.0, 1.0)), kp=draw(_vec(n, 0.5, 4.0)),
        kw=draw(_vec(3, 0.5, 4.0)), law_p=draw(law_specs(kinds)), law_w=draw(law_specs(kinds)),
        relative=draw(st.sampled_from(relatives)), kr=kr,
        offset=draw(_vec(3 if frames else n, -0.5, 0.5)), q_rd=q_rd,
        amplitude=draw(_vec(m, -0.3, 0.3)), frequency=draw(_floats(0.2, 2.0)),
        phase=draw(_floats(-math.pi, math.pi)), q1=q1, q2=q2, q_d=q_d,
        duration=draw(st.integers(1000, 2000)) / 1000.0)


def _z(law: L.CooperationLaw, alpha: float) -> float:
    return float(L.logit(alpha)) if law.kind == "barrier" else float(alpha)


def _state_alpha(law: L.CooperationLaw, drawn: float) -> float:
    """The alpha of a state: drawn for adaptive laws, the constant for fixed ones."""
    return drawn if law.adaptive else law.alpha0


# ------------------------------------------------------------- the oracle's own primitives
@FAST
@given(q1=QUATS, q2=QUATS, v=_vec(3, -1.0, 1.0))
def test_oracle_primitives_agree_with_scipy_rotations(q1: tuple, q2: tuple, v: tuple) -> None:
    # the oracle's Hamilton product, rotation, Log and CTS midpoint against
    # scipy.spatial.transform (scalar-last quaternions, its own algorithms)
    from scipy.spatial.transform import Rotation, Slerp

    a, b = O.qunit(q1), O.qunit(q2)
    ra, rb = (Rotation.from_quat(np.roll(q, -1)) for q in (a, b))
    np.testing.assert_allclose(Rotation.from_quat(np.roll(O.qmul(a, b), -1)).as_matrix(),
                               (ra * rb).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(O.qrot(a, np.array(v)), ra.apply(v), atol=1e-14)
    np.testing.assert_allclose(O.qexp(O.qlog(a)), O.qflip(a), atol=1e-14)
    if abs(a[0]) > 1e-6:  # (angle pi: +-axis)
        np.testing.assert_allclose(O.qlog(a), ra.as_rotvec(), atol=1e-12)
    if abs(O.qmul(O.qconj(a), b)[0]) > 1e-6:  # (relative angle pi: two midpoints)
        _, q_a = O.cts(np.zeros(3), a, np.zeros(3), b)
        mid = Slerp([0.0, 1.0], Rotation.concatenate([ra, rb]))(0.5)
        np.testing.assert_allclose(Rotation.from_quat(np.roll(q_a, -1)).as_matrix(),
                                   mid.as_matrix(), atol=1e-12)


# ------------------------------------------------------------------ a. the controller
# Measured over 2000 states (any quaternions, including near-zero components): every
# output within 2e-15 of the oracle, z rates within 1.4e-13 (gamma up to 100 times terms
# of order 10); assert 1e-12 relative + 1e-12 absolute.
CTRL = {"rtol": 1e-12, "atol": 1e-12}


@FAST
@given(spec=specs(any_rotation=True), data=st.data())
def test_controller_matches_oracle_at_random_states(spec: Spec, data: st.DataObject) -> None:
    pb, sc = spec.problem(), spec.oracle()
    event(f"{spec.plant} {spec.relative} {spec.law_p.kind}/{spec.law_w.kind}")
    n, m = spec.n, 6 if spec.frames else spec.n
    p1, p2 = data.draw(_vec(n, -2.0, 2.0)), data.draw(_vec(n, -2.0, 2.0))
    q1, q2 = data.draw(QUATS), data.draw(QUATS)
    t = data.draw(_floats(0.0, 2.0))
    # barrier states within logit(1e-6); asymmetric alphas also outside [0, 1]
    a_p = _state_alpha(pb.law_p, data.draw(
        _floats(1e-6, 1 - 1e-6) if pb.law_p.kind == "barrier" else _floats(-0.5, 1.5)))
    a_w = _state_alpha(pb.law_w, data.draw(
        _floats(1e-6, 1 - 1e-6) if pb.law_w.kind == "barrier" else _floats(-0.5, 1.5)))
    if spec.frames:
        # within round-off of a shortest-path boundary (w = 0 of Q_r, Q_e or
        # Q1 Q_rd Q2^-1) either sign is right; hypothesis does generate such states
        margin = float(O.flip_margin(sc, q1, q2))
        if margin < 1e-9:
            return
        # the oracle's frame is the shortest path; the kernels take the branch the state's
        # signs give (docs/math.md#branch), so the state is put on the shortest one
        if np.dot(q1, q2) < 0.0:
            q2 = -np.asarray(q2)
    z_p, z_w = _z(pb.law_p, a_p), _z(pb.law_w, a_w)
    got = commands(pb, t, state_vector(pb, p1, q1, p2, q2, z_p, z_w))
    ref = O.controller(sc, t, p1, p2, a_p, a_w if spec.frames else 0.5, q1, q2)
    for name, value in (("v1", ref.v1), ("v2", ref.v2), ("v_rd", ref.v_rd)):
        np.testing.assert_allclose(got[name][:m], value, **CTRL, err_msg=name)
        if not spec.frames:  # unused components stay zero
            assert not np.any(got[name][n:]), name
    np.testing.assert_allclose(got["e_p"][:n], ref.e_p, **CTRL)
    np.testing.assert_allclose(got["q_e"], ref.q_e, **CTRL)
    assert got["q_e"][0] >= 0.0
    np.testing.assert_allclose(got["c_p"], ref.c_p, **CTRL)
    np.testing.assert_allclose(got["c_w"], ref.c_w, **CTRL)
    np.testing.assert_allclose(got["alpha_p"], a_p, **CTRL)
    np.testing.assert_allclose(pb.law_p.z_rate(z_p, got["c_p"]), ref.zdot_p, **CTRL)
    if spec.frames:
        np.testing.assert_allclose(got["alpha_w"], a_w, **CTRL)
        np.testing.assert_allclose(pb.law_w.z_rate(z_w, got["c_w"]), ref.zdot_w, **CTRL)


# ------------------------------------------------------- b. integrators against the oracle
# Oracle: DOP853 at rtol 1e-12, atol 1e-13, sampled every 2.5e-4 s (its metrics on that
# grid). Measured worst differences over 500 drawn scenarios (250 points, 250 frames):
#
#   path (vs oracle)    alpha    |e_p|, |eps_e|   p, q      V (rel)   IAE      final
#   rk4, dt 2.5e-4      1.8e-6   8.8e-8           8.8e-8    2.1e-8    2.0e-8   4.9e-9
#   adaptive (1e-10)    1.1e-6   2.4e-9           1.9e-8    6.5e-9    5.1e-7   6.0e-10
#   discrete 20 kHz     1.1e-3   8.8e-5           1.7e-4    8.9e-5    5.3e-5   7.0e-5
#   discrete, 2 x(40 kHz) - x(20 kHz)   6e-8 (alpha), 8e-8 (errors) (100 scenarios)
#
# RK4 and DOP853 lose their order where the vector field has a kink: d = k + |c| at c = 0
# (laws 1, 2), which every run with a sign change of c crosses; the rk4 alpha error then
# decreases only ~h^2 (3.5e-6, 3.1e-7, 1.0e-7 at h = 2.5e-4, 1.25e-4, 6.25e-5 on the
# worst case seen). The adaptive IAE differs by the trapezoid on its 1 ms samples. The
# digital controller is first order: its differences halve with the step (4.5e-3,
# 2.3e-3, 1.1e-3 in alpha_w at 20, 40, 80 kHz on the worst case seen), and the Richardson
# extrapolation 2 x(dt/2) - x(dt) agrees with the oracle to 1e-7: it converges to the
# same solution. Settling times are checked by bracketing (``_settling_bracket``), since
# where an error touches its 2 % band they jump (by 0.09 s between paths, measured).
# Tolerances: 5x to 10x the measured figures; DUALARM_PATHS_SCALE=10 passes. The adaptive
# path's final error and V were 1e-8 and 1e-7 until the example set drawn by a newer
# hypothesis met 1.98e-8 (a final error of 0.29, periodic task) and 1.02e-7: the final error
# is now held to its error trace's 2e-7 (the sample it is), V to 5x the worst seen.
TOL = {  # path: (alpha, errors and poses, V relative, IAE, final error)
    "rk4": (2e-5, 5e-7, 2e-7, 2e-7, 5e-8),
    "adaptive": (1e-5, 2e-7, 5e-7, 3e-6, 2e-7),
    # discrete, richardson: 5-10x the worst examples seen since the V-safe step (a stiff
    # k = 0 rotation law, gamma 80, periodic task at 2 Hz: alpha 1.9e-2, errors 1.6e-3,
    # V 2.0e-3, IAE 6.3e-4, final 1.6e-3 at 20 kHz; Richardson up to 8.2e-6 in alpha and
    # 4.4e-6 in the errors), which the former step gives as well: the example set changes
    # whenever this test's source does, and these stiff cases were not among the first
    "discrete": (1e-1, 1e-2, 1e-2, 5e-3, 1e-2),
    "richardson": (1e-4, 4e-5, 5e-5, 0.0, 0.0),
}
GRID = {"rk4": 2.5e-4, "adaptive": 1e-3, "discrete": 5e-5}  # metrics' sampling (s)


def _on_ms_grid(tr: object, every: int) -> dict[str, np.ndarray | None]:
    return {k: (None if getattr(tr, k) is None else getattr(tr, k)[::every])
            for k in ("t", "alpha_p", "alpha_w", "error_p", "error_w", "V", "p1", "p2",
                      "q1", "q2")}


def _compare(path: str, got: dict, ref: dict, frames: bool) -> None:
    ta, te, tv = TOL[path][:3]
    k = ref["t"].size
    np.testing.assert_allclose(got["t"][:k], ref["t"], atol=1e-12)
    assert got["t"].size == k, path

    def close(name: str, tol: float, rel: bool = False) -> None:
        a, b = np.asarray(got[name]), np.asarray(ref[name])
        scale = np.maximum(1.0, np.abs(b)) if rel else 1.0
        worst = float(np.max(np.abs(a - b) / scale))
        assert worst <= tol, f"{path}: {name} differs by {worst:.3g} > {tol:.3g}"

    close("alpha_p", ta)
    close("error_p", te)
    close("p1", te)
    close("p2", te)
    close("V", tv, rel=True)
    if frames:
        close("alpha_w", ta)
        close("error_w", te)
        for q in ("q1", "q2"):  # the same rotation (the package keeps the sign it has)
            s = np.sign(np.sum(got[q] * ref[q], axis=1, keepdims=True))
            got[q] = got[q] * s
            close(q, te)


def _settling_bracket(t: np.ndarray, e: np.ndarray, got: float | None, tol_e: float,
                      grid: float, path: str) -> None:
    """The 2 % settling time of a run whose error is within ``tol_e`` of the oracle's ``e``.

    It lies between the oracle's settling times for the bands ``thr + tol_e`` (earlier)
    and ``thr - tol_e`` (later), up to one sampling step: a robust check even where the
    error touches the band (where the settling time itself jumps).
    """
    e0 = float(e[0])
    if e0 <= tol_e:  # a band of 2 % of round-off: any answer is right
        return
    thr = O.SETTLING_FRACTION * e0
    early = O.settling_time(t, e, (thr + tol_e) / e0)
    late = O.settling_time(t, e, (thr - tol_e) / e0) if thr > tol_e else None
    if early is None:
        assert got is None, f"{path}: settled at {got}, the oracle never does"
    elif got is None:
        assert late is None, f"{path}: never settled, the oracle does by {late}"
    else:
        assert early - grid <= got, f"{path}: settled at {got} < {early}"
        assert late is None or got <= late + grid, f"{path}: settled at {got} > {late}"


def _compare_metrics(path: str, got: dict, ref_tr: O.Reference, frames: bool) -> None:
    _, te, _, ti, tf = TOL[path]
    chans = [("position", ref_tr.error_p)] + ([("orientation", ref_tr.error_w)]
                                               if frames else [])
    for name, e in chans:
        g = got[name] if frames else got
        r = ref_tr.metrics[name] if frames else ref_tr.metrics
        assert abs(g["iae"] - r["iae"]) <= ti, (path, name, g["iae"], r["iae"])
        assert abs(g["final_error"] - r["final_error"]) <= tf, (path, name)
        _settling_bracket(ref_tr.t, e, g["settling_time"], te, GRID[path], f"{path} {name}")


# 40 examples in three tests, so that the test workers share them (one test took 325 s on
# one worker); the frames runs, whose oracle costs more, in two of them
@_examples(14)
@given(spec=specs(plants=("points",)))
def test_integrators_agree_with_the_oracle_points(spec: Spec) -> None:
    _integrators_agree(spec)


@_examples(13)
@given(spec=specs(plants=("frames",), relatives=("feedback",)))
def test_integrators_agree_with_the_oracle_frames_feedback(spec: Spec) -> None:
    _integrators_agree(spec)


@_examples(13)
@given(spec=specs(plants=("frames",), relatives=("periodic",)))
def test_integrators_agree_with_the_oracle_frames_periodic(spec: Spec) -> None:
    _integrators_agree(spec)


def _integrators_agree(spec: Spec) -> None:
    pb = spec.problem()
    event(f"{spec.plant} {spec.relative} {spec.law_p.kind}/{spec.law_w.kind}")
    ref_tr = O.simulate(spec.oracle(), dt=2.5e-4)
    # the strategy keeps runs away from shortest-path boundaries; if one still gets within
    # 1e-3 of one, its vector field jumps there and fixed-step paths differ by O(dt)
    assume(float(ref_tr.flip_margin.min()) >= 1e-3)  # counted by hypothesis as a discard
    ref = _on_ms_grid(ref_tr, 4)
    # rk4 as a member of a threaded batch with other problems (metrics at every step),
    # which is bit-identical to the single run
    others = [COUNTEREXAMPLES["law1-frames-100Hz"][0].problem(),
              COUNTEREXAMPLES["law1-2d-500Hz"][0].problem()]
    batch = simulate_batch([others[0], pb, others[1]], "rk4", dt=2.5e-4, output_dt=1e-3,
                           trajectories=True, threads=2)
    rk4 = batch[1].trajectory
    _same(rk4, simulate(pb, "rk4", dt=2.5e-4, output_dt=1e-3))
    adaptive = simulate(pb, "adaptive")  # (metrics from its 1 ms samples)
    runs = {"rk4": _on_ms_grid(rk4, 1), "adaptive": _on_ms_grid(adaptive, 1)}
    # the former ZOH step is the consistent discretisation of the laws; the V-safe step
    # ("discrete") bends alpha where the laws let V rise, which with a turning relative axis
    # they do in continuous time too (erratum 2), so it follows the laws' flow only where
    # the relative axis stays put (points; feedback with a scalar rotation gain, Q_rd = 1)
    safe_agrees = not spec.frames or (
        spec.relative == "feedback" and spec.kr[3] == spec.kr[4] == spec.kr[5]
        and np.allclose(np.abs(np.asarray(spec.q_rd) / np.linalg.norm(spec.q_rd)),
                        [1.0, 0.0, 0.0, 0.0]))
    step = "discrete" if safe_agrees else "discrete-frozen"
    d20 = simulate(pb, step, rate_hz=20_000.0)
    d40 = simulate(pb, step, rate_hz=40_000.0)
    runs["discrete"] = _on_ms_grid(d20, 20)
    for path, got in runs.items():
        _compare(path, got, ref, spec.frames)
    # first-order convergence of the digital controller to the same solution
    a, b = _on_ms_grid(d20, 20), _on_ms_grid(d40, 40)
    rich = {k: (None if a[k] is None else 2 * b[k] - a[k]) for k in a}
    rich["t"] = a["t"]
    if spec.frames:
        rich["q1"], rich["q2"] = ref["q1"], ref["q2"]  # (not a linear quantity)
    _compare("richardson", rich, ref, spec.frames)
    _compare_metrics("rk4", rk4.metrics, ref_tr, spec.frames)
    _compare_metrics("adaptive", adaptive.metrics, ref_tr, spec.frames)
    _compare_metrics("discrete", d20.metrics, ref_tr, spec.frames)


def _same(a: object, b: object) -> None:
    """Bit-identical trajectories and metrics."""
    assert a.metrics == b.metrics  # type: ignore[attr-defined]
    for k in ("t", "p1", "p2", "q1", "q2", "alpha_p", "alpha_w", "error_p", "error_w", "V"):
        x, y = getattr(a, k), getattr(b, k)
        assert (x is None) == (y is None), k
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=k)


@SLOW
@given(batch=st.lists(specs(), min_size=3, max_size=6))
def test_batch_serial_and_threaded_equal_single_runs(batch: list[Spec]) -> None:
    # simulate is a batch of one and every record runs the same compiled kernel (no
    # fastmath), so serial, threaded and single runs are bit-identical
    pbs = [s.problem() for s in batch]
    for integrator, opts in (("rk4", {"dt": 2.5e-4}), ("discrete", {"rate_hz": 1000.0})):
        single = [simulate(pb, integrator, **opts) for pb in pbs]
        serial = simulate_batch(pbs, integrator, trajectories=True, **opts)
        threaded = simulate_batch(pbs, integrator, trajectories=True, threads=2, **opts)
        for one, s, p in zip(single, serial, threaded, strict=True):
            _same(one, s.trajectory)
            _same(one, p.trajectory)
            assert s.V_max_increase == p.V_max_increase
            if integrator == "discrete":  # the streamed figure is that of the samples
                assert s.V_max_increase == float(np.max(np.diff(one.V)))


@SLOW
@given(spec=specs())
def test_callable_relative_task_equals_the_compiled_one(spec: Spec) -> None:
    # a Python callable runs in Python steps over the same compiled functions; only the
    # periodic task's cos differs (math.cos per stage vs an exact rotation recurrence in
    # the kernel; feedback: the callable's numpy vs the kernel's tuples): measured
    # 1.3e-13 (periodic, alpha_p) and 5e-15 (feedback) over 200 scenarios. The digital
    # controller's V-safe step, where it bends alpha, solves V+(alpha) = V for alpha; where V
    # changes little with alpha that root moves by up to ~1e-10 for a round-off change of
    # v_rd (measured 1.0e-10 and 2.4e-11 in alpha_w), hence its wider tolerance
    pb = spec.problem()
    task = spec.relative_task()
    wrapped = pb.replace(relative=lambda t, s: task(t, s))
    for integrator, opts, tol in (("rk4", {"dt": 1e-3}, 1e-11),
                                  ("discrete", {"rate_hz": 1000.0}, 1e-9),
                                  ("discrete-frozen", {"rate_hz": 1000.0}, 1e-11)):
        a = simulate(pb, integrator, **opts)
        b = simulate(wrapped, integrator, **opts)
        for k in ("alpha_p", "error_p", "V", "p1", "p2") + (
                ("alpha_w", "error_w", "q1", "q2") if spec.frames else ()):
            np.testing.assert_allclose(getattr(b, k), getattr(a, k), rtol=0, atol=tol,
                                       err_msg=f"{integrator} {k}")


# ------------------------------------------- c. the digital controller at control rates
@FAST
@given(spec=specs(kinds=PROVEN, relatives=("feedback",)), rate=st.floats(100.0, 1000.0))
def test_discrete_controller_stays_bounded(spec: Spec, rate: float) -> None:
    r = simulate_batch([spec.problem()], "discrete", rate_hz=rate, trajectories=True)[0]
    tr = r.trajectory
    assert not r.diverged and np.all(np.isfinite(tr.V))
    for law, a in ((spec.law_p, tr.alpha_p), (spec.law_w, tr.alpha_w)):
        if law.kind == "barrier" and a is not None:
            # alpha = sigmoid(z) with z finite (V, which has the term log(4 a (1 - a))
            # evaluated from z, is finite); near 0 it is representable down to 1e-308,
            # near 1 it rounds to 1.0 once z > 36.7 (hypothesis finds law 4 with k = 0
            # and a persistent c_w > 0 getting there within 1 s): 0 < alpha <= 1
            assert np.all((a > 0.0) & (a <= 1.0))
    if spec.frames:
        for q in (tr.q1, tr.q2):
            np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, rtol=0, atol=1e-12)
    # law 1's exact step makes alpha - 1/2 a convex combination of its previous value and
    # c / (k + |c|), which is in [-1, 1]: alpha_p stays in [min(alpha0, -1/2), max(.., 3/2)]
    if spec.law_p.kind == "asymmetric":
        bound = max(abs(spec.law_p.alpha0 - 0.5), 1.0) + 1e-12
        assert np.all(np.abs(tr.alpha_p - 0.5) <= bound)


def _paper_gains(spec: Spec) -> Spec:
    """The paper's gains (Kp = Kw = Kr = 1, gamma = 100, k = 0.25, no offset, Q_rd = 1)."""
    from dataclasses import replace

    def law(ls: LawSpec) -> LawSpec:
        return replace(ls, gamma=100.0, k=0.25)

    return replace(spec, kp=(1.0,) * spec.n, kw=(1.0,) * 3, kr=(1.0,) * len(spec.kr),
                   offset=(0.0,) * len(spec.offset), q_rd=(1.0, 0.0, 0.0, 0.0),
                   law_p=law(spec.law_p), law_w=law(spec.law_w))


@FAST
@given(spec=specs(kinds=PROVEN, relatives=("feedback",)).map(_paper_gains),
       rate=st.floats(100.0, 1000.0))
def test_discrete_v_never_increases_with_the_papers_gains(spec: Spec, rate: float) -> None:
    # any initial poses, orientations, alpha0 and rate: no increase beyond round-off in
    # 2000 drawn scenarios (DUALARM_PATHS_SCALE=10) nor in 6000 of a wider search with
    # the same gains; with other gains it can increase, see below. (Kr scalar and
    # Q_rd = 1 also keep the relative rotation axis constant, which the rotation proof
    # needs (docs/math.md#erratum-2): with Kr = diag(1, 1, 1, 1, 1, 2) and Q_rd = Exp(1 rad z)
    # V increases in continuous time too, by 1.05e-9 per ms under rk4 and the oracle.)
    r = simulate_batch([spec.problem()], "discrete", rate_hz=rate)[0]
    assert r.V_max_increase <= 1e-13


# Counterexamples hypothesis found to "V non-increasing at any rate from 100 Hz to 1 kHz"
# (docs/math.md#numerics) for the proven laws with gains other than the paper's. Expected
# V(k+1) <= V(k) + round-off; got (V_max_increase):
_BASE = Spec(plant="points", p1=(0.0,), p2=(1.0,), p_d=(0.0,), kp=(1.0,), kw=(1.0,) * 3,
             law_p=LawSpec("symmetric", 0.5, 100.0, 0.25),
             law_w=LawSpec("symmetric", 0.5, 100.0, 0.25), relative="feedback", kr=(1.0,),
             offset=(0.0,), q_rd=(1.0, 0.0, 0.0, 0.0), amplitude=(0.0,), frequency=1.0,
             phase=0.0, q1=(1.0, 0.0, 0.0, 0.0), q2=(1.0, 0.0, 0.0, 0.0),
             q_d=(1.0, 0.0, 0.0, 0.0), duration=1.0)


def _ce(**changes: object) -> Spec:
    from dataclasses import replace

    return replace(_BASE, **changes)  # type: ignore[arg-type]


COUNTEREXAMPLES = {
    # +9.33e-4 at the first tick (V 0.1253125 -> 0.1262459): the paper's gamma and k, law 1
    # with alpha0 = 0.25 and Kr = 2. c = e_p . p_rd = 1, d = 1.25, v_a = Kp e_p + (a - 1/2)
    # p_rd = 0, so e_p is frozen over the tick while the exact frozen-c law step takes
    # alpha from 0.25 to 0.499 (gamma d dt = 1.25): V_asym grows by 9.33e-4 and the
    # decrease of V_a it pays for (the -(a - 1/2) c term) only comes at the next tick.
    # A separate numpy re-implementation of this ZOH step gives the same +9.3335e-4.
    "law1-1d-100Hz": (_ce(law_p=LawSpec("asymmetric", 0.25, 100.0, 0.25), kr=(2.0,)), 100.0),
    # the same in a frames problem (translation channel): +9.33e-4 at the first tick
    "law1-frames-100Hz": (_ce(plant="frames", p1=(0.0,) * 3, p2=(1.0, 0.0, 0.0),
                              p_d=(0.0,) * 3, kp=(1.0,) * 3,
                              law_p=LawSpec("asymmetric", 0.25, 100.0, 0.25),
                              kr=(2.0, 1.0, 1.0, 1.0, 1.0, 1.0), offset=(0.0,) * 3,
                              amplitude=(0.0,) * 6), 100.0),
    # 500 Hz, k = 1: +3.6e-9 at tick 17
    "law1-2d-500Hz": (_ce(p1=(0.0, 1.0), p2=(0.0, -1.0), p_d=(0.0, 0.0), kp=(1.0, 1.0),
                          law_p=LawSpec("asymmetric", 0.25, 34.0, 1.0), kr=(1.0, 3.0),
                          offset=(0.0, 0.0), amplitude=(0.0, 0.0)), 500.0),
    # k = 0 (outside the asymptotic guarantee): e_p = 0 and c = 0 at t = 0, so V_dot = 0
    # and the held split moves e_p: +(dt (a - 1/2) |p_rd|)^2 / 2 = 7.8125e-7 exactly
    "law1-k0-100Hz": (_ce(p2=(0.0,), law_p=LawSpec("asymmetric", 0.25, 1.0, 0.0),
                          offset=(0.5,)), 100.0),
}


@settings(max_examples=1, deadline=None, derandomize=True, phases=[Phase.explicit])
@given(spec=specs(kinds=PROVEN, relatives=("feedback",), scalar_rotation_kr=True,
                  unit_q_rd=True), rate=st.floats(100.0, 1000.0))
@example(spec=COUNTEREXAMPLES["law1-1d-100Hz"][0], rate=100.0)
@example(spec=COUNTEREXAMPLES["law1-frames-100Hz"][0], rate=100.0)
@example(spec=COUNTEREXAMPLES["law1-2d-500Hz"][0], rate=500.0)
def test_discrete_v_never_increases_with_any_gains(spec: Spec, rate: float) -> None:
    # the V-safe law step (the default "discrete"): these examples were found against the
    # former step, which raised V on them (test_former_step_raises_v_on_the_counterexamples)
    r = simulate_batch([spec.problem()], "discrete", rate_hz=rate)[0]
    assert r.V_max_increase <= 1e-13, r.V_max_increase


@pytest.mark.parametrize("name", sorted(COUNTEREXAMPLES))
def test_discrete_v_counterexample(name: str) -> None:
    spec, rate = COUNTEREXAMPLES[name]
    r = simulate_batch([spec.problem()], "discrete", rate_hz=rate)[0]
    assert r.V_max_increase <= 1e-13, f"V increases by {r.V_max_increase:.4g}"


@pytest.mark.parametrize("name", sorted(COUNTEREXAMPLES))
def test_former_step_raises_v_on_the_counterexamples(name: str) -> None:
    # the former step (law after the held command, "discrete-frozen") still fails on them,
    # so the test above passes because of the new step, not because the cases went away
    spec, rate = COUNTEREXAMPLES[name]
    r = simulate_batch([spec.problem()], "discrete-frozen", rate_hz=rate)[0]
    assert r.V_max_increase > 1e-10, r.V_max_increase


# ------------------------------------------------------------ d. the former q_rd bug
def test_non_unit_q_rd_is_normalised_once_for_every_path() -> None:
    q = RelativeFeedback(q_rd=(0.9, 0.1, 0.0, 0.0)).q_rd
    assert abs(math.sqrt(sum(c * c for c in q)) - 1.0) <= 1e-15
    np.testing.assert_allclose(q, np.array([0.9, 0.1, 0.0, 0.0]) / math.hypot(0.9, 0.1),
                               rtol=0, atol=1e-16)
    pose = _ce(plant="frames", p1=(1.0, 0.0, -0.2), p2=(0.0, 0.2, 0.25), p_d=(0.0,) * 3,
               kp=(1.0,) * 3, law_p=LawSpec("asymmetric", 0.5, 100.0, 0.25),
               law_w=LawSpec("asymmetric", 0.5, 100.0, 0.25), kr=(1.0,) * 6,
               offset=(0.0,) * 3, q_rd=(0.9, 0.1, 0.0, 0.0), amplitude=(0.0,) * 6,
               q1=(0.9, 0.261, 0.0, 0.348), q2=(0.9, -0.195, -0.389, 0.0),
               q_d=(0.921, 0.275, 0.0, 0.275), duration=1.0)
    pb = pose.problem()
    # before the fix: |eps_e| and alpha_w at 1 s differed by 1e-2 and 3e-2 between these
    a = simulate(pb, "rk4", dt=2.5e-4)
    b = simulate(pb, "adaptive")
    ref = O.simulate(pose.oracle(), dt=1e-3)  # normalises q_rd itself
    for tr in (a, b):
        assert abs(tr.error_w[-1] - ref.error_w[-1]) <= 1e-6
        assert abs(tr.alpha_w[-1] - ref.alpha_w[-1]) <= 1e-6
    assert abs(a.error_w[-1] - b.error_w[-1]) <= 1e-6
    assert abs(a.alpha_w[-1] - b.alpha_w[-1]) <= 1e-6
    # the record holds the unit quaternion: the normalised input gives the same runs
    unit = pose.problem().replace(relative=RelativeFeedback(1.0, None, q))
    np.testing.assert_array_equal(unit.record()["q_rd"], pb.record()["q_rd"])
    _same(simulate(unit, "rk4", dt=2.5e-4), a)
