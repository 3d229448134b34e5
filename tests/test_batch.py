"""simulate_batch: the same kernel as simulate, any mix of scenarios, in input order."""

import numpy as np
import pytest

from dualarm import (
    DivergenceError,
    PeriodicRelative,
    RelativeFeedback,
    TaskSpaceProblem,
    simulate,
    simulate_batch,
)
from dualarm import laws as L
from dualarm.core.types import METRICS, SCENARIO, STATE_SIZE
from dualarm.errors import DualArmError
from dualarm.experiments import scenarios as S
from dualarm.sim import run_records


def _mix():
    shears = TaskSpaceProblem(
        "frames", [0.3, -0.1, 0.0], [0.3, 0.1, 0.0], [0.5, 0.1, 0.2],
        q1=(1, 0, 0, 0), q2=(1, 0, 0, 0), q_d=(0.966, 0.0, 0.259, 0.0),
        law_p=L.law2(), law_w=L.law4(), duration=3.0,
        relative=PeriodicRelative((0, 0.05, 0, 0.3, 0, 0), 0.5))
    return [S.one_d("barrier"), S.pose("asymmetric"), shears, S.planar("constant"),
            S.pose("symmetric"), S.one_d("asymmetric")]


@pytest.mark.parametrize("integrator,opts", [("rk4", {"dt": 5e-4}),
                                             ("discrete", {"rate_hz": 500.0})])
def test_batch_equals_one_at_a_time_in_input_order(integrator, opts):
    pbs = _mix()
    batch = simulate_batch(pbs, integrator, **opts)
    for pb, res in zip(pbs, batch, strict=True):
        assert res.metrics == simulate(pb, integrator, **opts).metrics
        assert res.trajectory is None  # metrics only unless asked
    # reversed input gives reversed output
    rev = simulate_batch(pbs[::-1], integrator, **opts)
    assert [r.metrics for r in rev] == [r.metrics for r in batch][::-1]


def test_two_threads_give_identical_results():
    pbs = _mix() * 3
    a = simulate_batch(pbs, threads=1, trajectories=True)
    b = simulate_batch(pbs, threads=2, trajectories=True)
    for x, y in zip(a, b, strict=True):
        assert x.metrics == y.metrics
        np.testing.assert_array_equal(x.trajectory.V, y.trajectory.V)


def test_trajectories_on_request_match_simulate():
    pb = S.pose("barrier")
    res = simulate_batch([pb], trajectories=True)[0]
    tr = simulate(pb)
    np.testing.assert_array_equal(res.trajectory.error_w, tr.error_w)
    np.testing.assert_array_equal(res.trajectory.q1, tr.q1)


def test_lyapunov_increase_is_reported():
    proven, master = simulate_batch([S.pose("barrier"), S.planar("constant")])
    assert proven.V_max_increase <= 1e-13  # V never increases (round-off)
    assert master.V_max_increase > 1e-7  # alpha = 1 is outside the theorems


def test_divergence_raises_or_is_flagged():
    wild = TaskSpaceProblem("points", [0], [1], [3], law_p=L.constant(1e9))
    pbs = [S.one_d("symmetric"), wild]
    with pytest.raises(DivergenceError, match="scenario 1"):
        simulate_batch(pbs)
    ok, bad = simulate_batch(pbs, errors="flag")
    assert not ok.diverged and bad.diverged
    assert ok.metrics == simulate(pbs[0]).metrics


def test_user_callable_in_a_batch_runs_beside_compiled_ones():
    def pinch(t, state):
        return 0.5 * (state.p1 - state.p2)

    a = TaskSpaceProblem("points", [0, 0], [1, 0], [-0.1, 0.1], law_p=L.law1(),
                         relative=pinch, duration=2.0)
    b = a.replace(relative=RelativeFeedback(0.5))  # the same task, compiled
    ra, rb = simulate_batch([a, b], dt=1e-3)
    for k in ("iae", "final_error", "alpha_p_min"):
        assert ra.metrics[k] == pytest.approx(rb.metrics[k], rel=1e-12)


def test_bad_batch_inputs():
    with pytest.raises(DualArmError, match="problems\\[1\\]"):
        simulate_batch([S.one_d("symmetric"), "pose"])
    with pytest.raises(DualArmError, match="threads"):
        simulate_batch([S.one_d("symmetric")], threads=0)
    with pytest.raises(DualArmError, match="errors"):
        simulate_batch([S.one_d("symmetric")], errors="ignore")
    with pytest.raises(DualArmError, match="x0 must have shape"):
        run_records(np.zeros(2, SCENARIO), np.zeros((3, STATE_SIZE)), 1e-3, 10)


def test_records_api_metrics_only():
    pbs = [S.pose("asymmetric"), S.pose("barrier")]
    recs = np.array([pb.record() for pb in pbs], dtype=SCENARIO)
    x0 = np.stack([pb.initial_vector() for pb in pbs])
    mets, trajs = run_records(recs, x0, 5e-4, 20000)
    assert mets.dtype == METRICS and trajs.shape == (2, 0)
    ref = simulate(pbs[0]).metrics
    assert float(mets[0]["position"]["iae"]) == ref["position"]["iae"]
