"""Exact relative motion: the relative feedback feeds forward frame 1's turning.

docs/math.md#feedforward: tool 2's target ``p1 + R1 o`` moves at ``v1 + omega_1 x R1 o``;
with ``p_rd = Kr e + omega_1 x R1 o`` the relative position error obeys ``e' = -Kr e``
exactly on the frames plant, while the pair turns. Without it, it lags by about
``omega_1 x R1 o / Kr``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualarm import RelativeFeedback, TaskSpaceProblem, law1, law3, simulate
from dualarm.rotations import quat_from_rotvec, quat_rotate


def _turning_pair(feedforward: bool) -> TaskSpaceProblem:
    """The pair turns 1.2 rad about a tilted axis while the hands keep a 0.3 m offset."""
    q1 = (1.0, 0.0, 0.0, 0.0)
    q_d = quat_from_rotvec(1.2 * np.array([0.3, 0.2, 0.93]))
    return TaskSpaceProblem(
        "frames", p1=[0.2, 0.1, 0.0], p2=[-0.1, 0.3, 0.1], p_d=[0.0, 0.0, 0.2],
        q1=q1, q2=q1, q_d=q_d, law_p=law1(k=0.1), law_w=law3(), kp=1.0, kw=2.0,
        relative=RelativeFeedback(2.0, (0.0, 0.3, 0.0), feedforward=feedforward),
        duration=3.0)


def _relative_error(pb: TaskSpaceProblem, tr) -> np.ndarray:  # type: ignore[no-untyped-def]
    off = np.asarray(pb.controller.relative.offset)
    return tr.p1 + quat_rotate(tr.q1, off) - tr.p2


def test_relative_position_error_decays_at_kr_while_the_pair_turns():
    pb = _turning_pair(True)
    tr = simulate(pb, "rk4", dt=5e-4, output_dt=5e-4)
    e = _relative_error(pb, tr)
    expected = e[0][None, :] * np.exp(-2.0 * tr.t)[:, None]  # e(t) = e(0) exp(-Kr t)
    # RK4 at 0.5 ms: measured 4e-13 m
    np.testing.assert_allclose(e, expected, atol=1e-10)
    # without the feed-forward the error lags while the pair turns
    pb0 = _turning_pair(False)
    tr0 = simulate(pb0, "rk4", dt=5e-4, output_dt=5e-4)
    e0 = _relative_error(pb0, tr0)
    assert np.abs(e0 - expected).max() > 1e-3
    # V of the paper is unchanged by it: non-increasing in both
    for r in (tr, tr0):
        assert np.diff(r.V).max() <= 1e-12 * max(1.0, r.V[0])


@pytest.mark.parametrize("rate", [100.0, 1000.0])
def test_feedforward_under_sampling(rate: float) -> None:
    """Digital loop: the error follows ``e_k = e_0 (1 - Kr h)^k`` up to an O(h) residue.

    The feed-forward is held over the tick while the target moves on an arc. Measured
    largest deviation from the sampled exponential: 3.5e-4 m at 100 Hz, 3.5e-5 m at 1 kHz
    (first order in h), against 7.5e-2 m without the feed-forward.
    """
    h = 1.0 / rate
    dev = {}
    for ff in (True, False):
        pb = _turning_pair(ff)
        tr = simulate(pb, "discrete", rate_hz=rate)
        e = _relative_error(pb, tr)
        ref = e[0][None, :] * ((1.0 - 2.0 * h) ** np.round(tr.t / h))[:, None]
        dev[ff] = float(np.abs(e - ref).max())
        assert np.diff(tr.V).max() <= 1e-12 * max(1.0, tr.V[0])
    assert dev[True] < 0.05 * h and dev[False] > 0.05


def test_the_papers_form_is_kept_without_an_offset():
    """Zero offset: the feed-forward term vanishes, the paper's scenarios are as they were."""
    from dualarm.experiments import scenarios as S

    pb = S.pose("asymmetric")
    ff = pb.replace(relative=RelativeFeedback(1.0, feedforward=True))
    a = simulate(pb, "rk4", dt=1e-3).metrics
    b = simulate(ff, "rk4", dt=1e-3).metrics
    assert a["position"]["iae"] == b["position"]["iae"]
    assert a["orientation"]["iae"] == b["orientation"]["iae"]


def test_robot_demo_lags_without_the_feedforward(tmp_path):
    """The same demo with ``[mating] feedforward = false``: the hands lag while the pair
    turns (with it, every variant ends within 1e-6 m: tests/test_robot_experiment.py)."""
    from dualarm.experiments import robot as rx

    cfg = rx.builtin_experiment().model_dump()
    off = rx.parse_experiment({**cfg, "variants": ["symmetric"],
                               "mating": {**cfg["mating"], "feedforward": False}})
    lag = rx.run_experiment(off, tmp_path, figure=False)
    m = lag.metrics["variants"]["symmetric"]
    # measured: 9.0e-5 m (with the feed-forward 1.9e-7 m)
    assert m["relative"]["position_final"] > 1e-5
    assert math.isfinite(m["position"]["iae"])
