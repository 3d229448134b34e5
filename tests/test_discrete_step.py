"""The V-safe law step of the digital controller (integrator ``"discrete"``).

Each law steps first (its own step with the coupling frozen), is moved back toward 1/2 as
far as needed so that its channel's part of ``V`` does not rise over the tick, and the held
commands use the new alphas (docs/math.md#discrete). Claims tested here, over the ranges
``gamma`` 1-1000, ``k`` 0-2, ``Kp``, ``Kw``, ``Kr`` 0.2-5 and 50 Hz - 1 kHz:

* translation (points, any dimension, feedback or periodic relative task): ``V`` never rises
  beyond round-off, ``1e-12 max(1, V0)``, for laws 1 and 2 including ``k = 0``;
* frames whose relative rotation keeps its axis (scalar rotation ``Kr``, ``Q_rd`` on the
  axis of the start, within 1.5 rad): the same for laws 1-4 in both channels;
* the former step ("discrete-frozen") raises ``V`` on the same ranges (so the ranges are
  not too easy), and the new step costs little IAE on the paper's scenarios.

Not claimed: a relative rotation whose axis turns (the CTS frame then does not turn by the
commanded average, erratum 2, docs/math.md#erratum-2) or that crosses pi (the CTS frame
flips): there ``V`` can still rise.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dualarm import PeriodicRelative, RelativeFeedback, TaskSpaceProblem, simulate_batch
from dualarm import laws as L
from dualarm.experiments import scenarios as S
from dualarm.rotations import quat_mul

GAMMA = st.floats(0.0, 3.0).map(lambda x: 10.0 ** x)  # 1 - 1000, log-uniform
K = st.one_of(st.just(0.0), st.floats(0.0, 2.0))
GAIN = st.floats(0.2, 5.0)
RATE = st.floats(50.0, 1000.0)
SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def _vec(n: int, lo: float, hi: float) -> st.SearchStrategy[list[float]]:
    return st.lists(st.floats(lo, hi), min_size=n, max_size=n)


def _rotation(axis: np.ndarray, angle: float) -> tuple[float, ...]:
    return (math.cos(angle / 2), *(math.sin(angle / 2) * axis))


def _safe(pb: TaskSpaceProblem, rate: float) -> float:
    """V's largest rise over a tick, relative to max(1, V0)."""
    r = simulate_batch([pb], "discrete", rate_hz=rate, trajectories=True)[0]
    assert r.trajectory is not None and not r.diverged
    return r.V_max_increase / max(1.0, float(r.trajectory.V[0]))


@st.composite
def translation_problems(draw: st.DrawFn) -> TaskSpaceProblem:
    n = draw(st.integers(1, 3))
    law = draw(st.sampled_from((L.law1, L.law2)))(draw(GAMMA), draw(K),
                                                   draw(st.floats(0.05, 0.95)))
    if draw(st.booleans()):
        rel = RelativeFeedback(tuple(draw(_vec(n, 0.2, 5.0))), tuple(draw(_vec(n, -0.5, 0.5))))
    else:
        rel = PeriodicRelative(amplitude=tuple(draw(_vec(n, -0.3, 0.3))),
                               frequency=draw(st.floats(0.1, 3.0)))
    return TaskSpaceProblem("points", draw(_vec(n, -1, 1)), draw(_vec(n, -1, 1)),
                            draw(_vec(n, -1, 1)), kp=tuple(draw(_vec(n, 0.2, 5.0))),
                            law_p=law, relative=rel, duration=1.5)


@st.composite
def fixed_axis_frame_problems(draw: st.DrawFn) -> TaskSpaceProblem:
    axis = np.array(draw(_vec(3, -1, 1)))
    axis = axis / n if (n := float(np.linalg.norm(axis))) > 1e-3 else np.array([0.0, 0.0, 1.0])
    q1 = np.array(draw(_vec(4, -1, 1)))
    q1 = q1 / n if (n := float(np.linalg.norm(q1))) > 1e-3 else np.array([1.0, 0, 0, 0])
    q2 = quat_mul(q1, _rotation(axis, draw(st.floats(-1.5, 1.5))))
    q_d = np.array(draw(_vec(4, -1, 1)))
    q_d = q_d / n if (n := float(np.linalg.norm(q_d))) > 1e-3 else np.array([1.0, 0, 0, 0])
    kr = draw(GAIN)
    rel = RelativeFeedback((*draw(_vec(3, 0.2, 5.0)), kr, kr, kr),
                           tuple(draw(_vec(3, -0.3, 0.3))),
                           q_rd=_rotation(axis, draw(st.floats(-1.5, 1.5))))
    law_p = draw(st.sampled_from((L.law1, L.law2)))(draw(GAMMA), draw(K),
                                                     draw(st.floats(0.05, 0.95)))
    law_w = draw(st.sampled_from((L.law3, L.law4)))(draw(GAMMA), draw(K),
                                                     draw(st.floats(0.05, 0.95)))
    return TaskSpaceProblem("frames", draw(_vec(3, -1, 1)), draw(_vec(3, -1, 1)),
                            draw(_vec(3, -1, 1)), q1=tuple(q1), q2=tuple(q2), q_d=tuple(q_d),
                            kp=tuple(draw(_vec(3, 0.2, 5.0))), kw=tuple(draw(_vec(3, 0.2, 5.0))),
                            law_p=law_p, law_w=law_w, relative=rel, duration=1.5)


@SETTINGS
@given(pb=translation_problems(), rate=RATE)
def test_translation_v_never_rises(pb: TaskSpaceProblem, rate: float) -> None:
    assert _safe(pb, rate) <= 1e-12


@SETTINGS
@given(pb=fixed_axis_frame_problems(), rate=RATE)
def test_both_channels_v_never_rises_with_a_fixed_relative_axis(pb: TaskSpaceProblem,
                                                               rate: float) -> None:
    assert _safe(pb, rate) <= 1e-12


def test_the_former_step_raises_v_on_these_ranges() -> None:
    # a fixed sample of the same ranges: the former step raises V on some of it
    rng = np.random.default_rng(7)
    pbs = []
    for i in range(200):
        law = (L.law1 if i % 2 else L.law2)(float(10 ** rng.uniform(0, 3)),
                                            float(rng.uniform(0, 2)) if i % 4 else 0.0,
                                            float(rng.uniform(0.05, 0.95)))
        pbs.append(TaskSpaceProblem(
            "points", list(rng.uniform(-1, 1, 3)), list(rng.uniform(-1, 1, 3)),
            list(rng.uniform(-1, 1, 3)), kp=tuple(rng.uniform(0.2, 5, 3)), law_p=law,
            relative=RelativeFeedback(tuple(rng.uniform(0.2, 5, 3)),
                                      tuple(rng.uniform(-0.5, 0.5, 3))), duration=1.5))
    former = simulate_batch(pbs, "discrete-frozen", rate_hz=100.0)
    safe = simulate_batch(pbs, "discrete", rate_hz=100.0)
    rises = sum(r.V_max_increase > 1e-9 for r in former)
    assert rises >= 3, rises  # 5 of the 200 with this seed
    assert max(r.V_max_increase for r in safe) <= 1e-12


def test_what_the_guarantee_costs_on_the_papers_scenarios() -> None:
    # the IAE of the V-safe step against the former one, at 100 Hz and 1 kHz: within 2 %
    def iae(m: dict) -> float:
        return float(m["position"]["iae"] if "position" in m else m["iae"])

    for sc in (S.one_d, S.planar, S.pose):
        for law in ("asymmetric", "barrier"):
            for rate in (100.0, 1000.0):
                a, b = (simulate_batch([sc(law)], integ, rate_hz=rate)[0].metrics
                        for integ in ("discrete", "discrete-frozen"))
                assert iae(a) <= 1.02 * iae(b), (sc.__name__, law, rate, iae(a), iae(b))
