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


def _flat(m, prefix=""):
    out = {}
    for k, v in m.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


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
        one = simulate(pb, integrator, **opts).metrics
        barrier_lanes = (integrator == "rk4" and pb.plant == "frames"
                         and "barrier" in (pb.controller.law_p.kind, pb.controller.law_w.kind))
        if barrier_lanes:  # the lane kernel's call-free exp: within 2 ulp (test_lanes.py)
            a, b = _flat(res.metrics), _flat(one)
            assert a.keys() == b.keys()
            for k, v in a.items():
                if v is None or b[k] is None or isinstance(v, bool):
                    assert v == b[k], k
                elif k.startswith("V_max_increase"):  # a difference of nearly equal values
                    assert v == pytest.approx(b[k], rel=1e-12, abs=1e-14), k
                else:
                    assert v == pytest.approx(b[k], rel=1e-12, nan_ok=True), k
        else:
            assert res.metrics == one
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


def test_records_api_rejects_bad_sizes_and_states():
    pb = S.pose("barrier")
    recs = np.array([pb.record()], dtype=SCENARIO)
    x0 = pb.initial_vector()[None]
    for kw, match in (({"dt": -1.0, "steps": 10}, "dt must"), ({"dt": 1e-3, "steps": -5},
                      "steps must"), ({"dt": 1e-3, "steps": 10, "every": 0}, "every must"),
                      ({"dt": 1e-3, "steps": 100, "samples": 3}, "samples = 3 is too small")):
        with pytest.raises(DualArmError, match=match):
            run_records(recs, x0, **kw)
    bad = x0.copy()
    bad[0, 3:7] = 0.0
    with pytest.raises(DualArmError, match="unit quaternion q1"):
        run_records(recs, bad, 1e-3, 10)


def test_a_diverged_run_keeps_only_real_samples():
    # kr dt = 10: RK4 is unstable on the relative feedback, the state grows ~10x a step
    wild = TaskSpaceProblem("points", [0], [1], [3], law_p=L.constant(0.9),
                            relative=RelativeFeedback(1e4), duration=1.0)
    res = simulate_batch([wild], dt=1e-3, output_dt=1e-3, trajectories=True, errors="flag")[0]
    tr = res.trajectory
    assert res.diverged and 1 <= tr.t.size < 1001
    assert np.all(np.diff(tr.t) > 0)  # no zeroed record appended after the last real one
    assert np.all(np.isfinite(tr.V))


def test_a_subclassed_task_with_its_own_call_runs_its_call():
    class Slower(RelativeFeedback):
        def __call__(self, t, state):
            return 0.5 * super().__call__(t, state)

    base = S.one_d("asymmetric")
    a = simulate(base.replace(relative=Slower(1.0)), dt=1e-3)
    b = simulate(base.replace(relative=RelativeFeedback(0.5)), dt=1e-3)
    assert a.metrics["iae"] == pytest.approx(b.metrics["iae"], rel=1e-10)


def test_batch_records_are_simulate_batch_as_arrays():
    from dualarm.sim import commands, initial_couplings, simulate_batch_records

    pbs = _mix()
    for integrator, opts in (("rk4", {"dt": 5e-4}), ("discrete", {"rate_hz": 500.0})):
        got = simulate_batch_records(pbs, integrator, **opts)
        ref = simulate_batch(pbs, integrator, **opts)
        assert got.metrics.shape == (len(pbs),) and got.trajectories.shape == (len(pbs), 0)
        for met, res, pb in zip(got.metrics, ref, pbs, strict=True):
            frames = pb.plant == "frames"
            pos = res.metrics["position"] if frames else res.metrics
            assert float(met["position"]["iae"]) == pos["iae"]
            assert float(met["V_max_increase"]) == res.V_max_increase
        c0 = np.array([[float(commands(pb, 0.0, pb.initial_vector())[k]) for k in ("c_p", "c_w")]
                       for pb in pbs])
        assert np.array_equal(got.couplings, c0)
        assert np.array_equal(initial_couplings(pbs), c0)
        assert np.all(c0[[0, 3, 5], 1] == 0.0) and np.any(c0[:, 0] != 0.0)  # points: c_w = 0
    with pytest.raises(DualArmError, match="'rk4' or 'discrete'"):
        simulate_batch_records(pbs, "adaptive")


BIG_BATCH = r"""
import sys, time
from dualarm import TaskSpaceProblem, simulate_batch, laws as L
threads = int(sys.argv[1])
pbs = [TaskSpaceProblem("frames", [0, 0, 0], [0.2 + 1e-4 * i, 0, 0], [0.3, 0.1, 0],
                        q_d=(0.9, 0.1, 0.3, 0.2), law_p=L.law4(20.0, 0.5, 0.5),
                        law_w=L.law4(20.0, 0.5, 0.5), duration=100.0) for i in range(2048)]
warm = TaskSpaceProblem("frames", [0, 0, 0], [0.2, 0, 0], [0.3, 0.1, 0], duration=0.01)
simulate_batch([warm, warm], "rk4", dt=1e-3)  # the kernels compiled or loaded first
t = time.perf_counter()
simulate_batch(pbs[:64], "rk4", dt=1e-3)  # one block of 64 lanes: the shortest call here
print(f"started {time.perf_counter() - t:.3f}", flush=True)
t = time.perf_counter()
try:
    simulate_batch(pbs, "rk4", dt=1e-3, threads=threads)  # 2e8 scenario-steps: >= 6 s
except KeyboardInterrupt:
    print(f"interrupted after {time.perf_counter() - t:.2f} s", flush=True)
    sys.exit(130)
print("finished", flush=True)
"""


@pytest.mark.parametrize("threads", [1, 2])
def test_ctrl_c_stops_a_long_batch_within_about_a_second(threads):
    """A batch runs as compiled calls of about 2.5e6 scenario-steps and at least one block of
    64 lanes (a compiled call cannot be interrupted): Ctrl-C during a 2e8-step batch raises
    KeyboardInterrupt after the running call(s), not at the end of the batch.

    The bound is relative to the time of one block, measured in the same process: here a
    block is 64 x 1e5 steps (0.4 s on an AVX-512 core, 2.5 s on a loaded AVX2 core), and the
    batch is 32 blocks."""
    import signal
    import subprocess
    import sys
    import time

    proc = subprocess.Popen([sys.executable, "-c", BIG_BATCH, str(threads)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()  # after the kernels are compiled or loaded
        assert line.startswith("started "), line
        block_s = float(line.split()[1])
        time.sleep(1.0)
        t = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        exit_s = time.perf_counter() - t
    finally:
        proc.kill()
    assert proc.returncode == 130, out + err[-2000:]
    assert out.startswith("interrupted after"), out
    # the running call of each thread (one block, slower when the threads share a busy
    # machine) plus the interpreter's exit; the rest of the batch would take 32 blocks / threads
    assert exit_s < 3.0 * block_s + 2.0, (exit_s, block_s, out)
    assert exit_s < 0.3 * 32 * block_s / threads, (exit_s, block_s, out)
