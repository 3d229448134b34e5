"""The lockstep lane kernel (core/lanes.py) against the one-scenario kernel (core/loop.py).

Both compose the same primitives in the same order; only the barrier laws' exp/log1p differ
(call-free in the lanes, within 2 ulp). So the metrics agree to 1e-12 relative (bit for bit
without a barrier law), with the same step counts and divergence flags, for any mix of laws,
gains, relative tasks, durations and step sizes, including runs that diverge or end early, in
blocks that are not full, on one thread or two.
"""

import math

import numpy as np
import pytest

from dualarm import PeriodicRelative, RelativeFeedback, TaskSpaceProblem, simulate_batch
from dualarm import laws as L
from dualarm.core import lanes
from dualarm.core import loop as _loop
from dualarm.core.types import METRICS, RK4, SAMPLE, SCENARIO
from dualarm.references import table
from dualarm.sim import run_records

FIXED_TABLE = table([])


def _rotation(rng, max_angle):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    a = rng.uniform(0.0, max_angle)
    return (math.cos(a / 2), *(math.sin(a / 2) * axis))


def _law(rng):
    pick = rng.integers(7)
    gamma = float(rng.uniform(1.0, 200.0))
    k = float(rng.uniform(0.0, 2.0))
    a0 = float(rng.uniform(0.05, 0.95))
    return [L.symmetric(), L.constant(float(rng.uniform(0, 1))), L.law1(gamma, k, a0),
            L.law2(gamma, k, a0), L.law3(gamma, k, a0), L.law4(gamma, k, a0),
            L.constant(1.0)][pick]


def _problems(n, seed):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        p1 = rng.uniform(-0.3, 0.3, 3)
        p2 = p1 + rng.uniform(-0.5, 0.5, 3)
        kind = i % 5
        plant = "points" if i % 11 == 3 else "frames"
        m = 6 if plant == "frames" else 3
        if kind == 0:
            rel = None
        elif kind == 1:
            rel = RelativeFeedback(
                kr=tuple(rng.uniform(0.5, 3.0, m)), offset=tuple(rng.uniform(-0.3, 0.3, 3)),
                q_rd=_rotation(rng, 2.0) if plant == "frames" else (1.0, 0.0, 0.0, 0.0))
        else:
            rel = PeriodicRelative(tuple(rng.uniform(-0.2, 0.2, m)),
                                   float(rng.uniform(0.1, 2.0)),
                                   float(rng.uniform(0, 2 * math.pi)))
        kw = {} if plant == "points" else {
            "q1": _rotation(rng, 2.5), "q2": _rotation(rng, 2.5), "q_d": _rotation(rng, 2.5),
            "kw": rng.uniform(0.2, 5.0, 3), "law_w": _law(rng),
            "compensate_w": bool(rng.integers(2))}
        out.append(TaskSpaceProblem(
            plant, p1, p2, rng.uniform(-0.5, 0.5, 3), law_p=_law(rng), relative=rel,
            kp=rng.uniform(0.2, 5.0, 3), compensate_p=bool(rng.integers(2)),
            duration=float(rng.uniform(0.05, 0.6)), **kw))
    # runs that stop early: alpha out of bounds at once, and an RK4-unstable gain
    out.append(TaskSpaceProblem("frames", [0, 0, 0], [0.2, 0, 0], [0.3, 0.1, 0],
                                law_p=L.constant(1e9), duration=0.2))
    out.append(TaskSpaceProblem("frames", [0, 0, 0], [0.2, 0, 0], [0.3, 0.1, 0],
                                kp=[1e5, 1e5, 1e5], duration=0.5))
    return out


def _same(a, b, rtol=1e-12):
    """Every field within ``rtol`` (exact for counts and flags; NaN equal to NaN).

    Records without a barrier law must agree bit for bit. The padding bytes do not count.
    """
    v_scale = max(1.0, float(np.max(np.abs(np.asarray(a["V_initial"])))))
    for f in METRICS.names:
        x, y = np.asarray(a[f]), np.asarray(b[f])
        if f == "V_max_increase":  # a difference of nearly equal V values: absolute
            if not np.allclose(x, y, rtol=rtol, atol=1e-14 * v_scale if rtol else 0.0,
                               equal_nan=True):
                return False
        elif x.dtype.names:
            if not _same_fields(x, y, rtol):
                return False
        elif x.dtype.kind in "biu":
            if not np.array_equal(x, y):
                return False
        elif not np.allclose(x, y, rtol=rtol, atol=0.0, equal_nan=True):
            return False
    return True


def _same_fields(x, y, rtol):
    return all(np.allclose(x[g], y[g], rtol=rtol, atol=0.0, equal_nan=True)
               for g in x.dtype.names)


def _records(pbs):
    recs = np.array([p.record() for p in pbs], dtype=SCENARIO)
    x0 = np.array([p.initial_vector() for p in pbs])
    return recs, x0


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_lanes_agree_with_the_one_scenario_kernel(seed):
    pbs = _problems(150, seed)  # about 110 lane records: a full block of 64 and a partial one
    recs, x0 = _records(pbs)
    n = len(pbs)
    dt = np.random.default_rng(seed).choice([2e-4, 5e-4, 1e-3], n)
    steps = np.array([int(round(p.duration / d)) for p, d in zip(pbs, dt, strict=True)])
    steps[0] = 0  # a run of no step: only the initial metrics
    eligible = lanes.lane_eligible(recs)
    assert 100 < eligible.sum() < n  # both kernels are exercised
    feedback = eligible & (recs["relative"] == 0)
    assert feedback.sum() > 20  # and feedback tasks in the lanes
    ref = np.zeros(n, METRICS)
    _loop.run_batch(recs, FIXED_TABLE, x0, dt, steps, np.ones(n, np.int64), RK4,
                    np.zeros((n, 0), SAMPLE),
                    ref)
    got, _ = run_records(recs, x0, dt, steps, RK4)
    assert ref["diverged"].sum() >= 2
    assert _same(ref, got)
    barrier = (recs["law_p"]["kind"] == 2) | (recs["law_w"]["kind"] == 2)
    assert (~barrier).sum() > 20
    assert ref[~barrier].tobytes() == got[~barrier].tobytes() or _same(
        ref[~barrier], got[~barrier], rtol=0.0)
    two, _ = run_records(recs, x0, dt, steps, RK4, threads=2)
    assert two.tobytes() == got.tobytes() or _same(two, got, rtol=0.0)
    # lanes only: the eligible records in one call give the same as the reference
    idx = np.flatnonzero(eligible)
    m = np.zeros(n, METRICS)
    lanes.compiled()(recs, idx, x0, dt, steps, m, lanes.fixed_table())
    assert _same(m[idx], got[idx], rtol=0.0)


def test_simulate_batch_uses_lanes_and_equals_trajectory_runs(monkeypatch):
    pbs = [p for p in _problems(40, 7)[:40] if p.plant == "frames"]
    kernel = lanes.compiled()
    calls = []

    def counted(*args):  # type: ignore[no-untyped-def]
        calls.append(args[1].size)
        return kernel(*args)

    monkeypatch.setattr(lanes, "compiled", lambda k=None: counted)  # run_sliced's kernel
    fast = simulate_batch(pbs, "rk4", dt=1e-3, errors="flag")
    assert calls and calls[0] > 10  # the lane kernel ran the frame records
    slow = simulate_batch(pbs, "rk4", dt=1e-3, errors="flag", trajectories=True)  # loop.run
    for a, b in zip(fast, slow, strict=True):
        assert a.diverged == b.diverged
        fa = {f"{k}.{kk}": vv for k, v in a.metrics.items()
              for kk, vv in (v.items() if isinstance(v, dict) else [("", v)])}
        fb = {f"{k}.{kk}": vv for k, v in b.metrics.items()
              for kk, vv in (v.items() if isinstance(v, dict) else [("", v)])}
        assert fa.keys() == fb.keys()
        for k, v in fa.items():
            if v is None or fb[k] is None or isinstance(v, bool):
                assert v == fb[k], k
            elif k.startswith("V_max_increase"):
                assert v == pytest.approx(fb[k], rel=1e-12, abs=1e-14), k
            else:
                assert v == pytest.approx(fb[k], rel=1e-12, nan_ok=True), k


def test_lanes_agree_at_both_work_array_alignments():
    """Lane ``j`` lives in column ``o + j`` of the work array, ``o`` (0-7) chosen from where
    the array landed; numba aligns it to 32 bytes, so ``o`` is 0 or 4 by the heap's state,
    and at 0 a column used for a lane (or the reverse) would go unnoticed. Fillers held
    between the calls move the next allocation; a probe of the same size shows that both
    alignments come up, and the kernel must give the same metrics at every one."""
    import numba

    @numba.njit
    def probe():  # type: ignore[no-untyped-def]
        return np.zeros((lanes.NROWS, lanes.COLUMNS)).ctypes.data % 64

    pbs = _problems(90, 5)
    recs, x0 = _records(pbs)
    n = len(pbs)
    dt = np.full(n, 1e-3)
    steps = np.array([int(round(p.duration / 1e-3)) for p in pbs])
    idx = np.flatnonzero(lanes.lane_eligible(recs))[:lanes.LANES]  # one full block
    assert idx.size == lanes.LANES
    ref = np.zeros(n, METRICS)
    _loop.run_batch(recs, FIXED_TABLE, x0, dt, steps, np.ones(n, np.int64), RK4,
                    np.zeros((n, 0), SAMPLE),
                    ref)
    kernel = lanes.compiled()
    seen, first, fillers = set(), None, []
    for k in range(8):
        m = np.zeros(n, METRICS)
        seen.add(int(probe()))  # the kernel's work array takes the block the probe freed
        kernel(recs, idx, x0, dt, steps, m, FIXED_TABLE)
        assert _same(ref[idx], m[idx])
        # field by field: the record's padding bytes (after "diverged") are not results
        got = {f: m[idx][f].tobytes() for f in METRICS.names}
        first = got if first is None else first
        assert got == first, k
        fillers.append(np.empty(lanes.NROWS * lanes.COLUMNS + 2 * k))
    assert seen == {0, 32}


def test_slices_cut_whole_blocks_by_work():
    """The compiled calls of a batch hold whole blocks of 64 (those of one call on all of
    idx), about ``work`` scenario-steps each, a block counted at its longest run."""
    idx = np.arange(300) * 2 + 1
    steps = np.zeros(601, np.int64)
    steps[idx] = 100
    steps[idx[70]] = 1000  # the second block runs 1000 steps
    parts = lanes.slices(idx, steps, 64 * 100 * 2)
    assert [p.size for p in parts] == [128, 128, 44]
    assert np.array_equal(np.concatenate(parts), idx)
    parts = lanes.slices(idx, steps, 64 * 1000)  # block 1 alone reaches the work
    assert [p.size for p in parts] == [128, 172]
    assert [p.size for p in lanes.slices(idx, steps, 1)] == [64, 64, 64, 64, 44]
    assert [p.size for p in lanes.slices(idx, steps, 10**12)] == [300]
    assert lanes.slices(idx[:0], steps, 1) == []


def test_sliced_calls_give_the_one_call_results(monkeypatch):
    """Cut into one call per block, on one thread or two, the lanes give bit for bit what
    one call on all records gives; so does the one-scenario kernel cut into one call per
    record (consecutive records as views, the others gathered). Padding bytes aside: the
    records' fields are compared."""
    from dualarm import sim

    pbs = _problems(200, 4)
    recs, x0 = _records(pbs)
    n = len(pbs)
    dt = np.full(n, 1e-3)
    steps = np.array([int(round(p.duration / 1e-3)) for p in pbs])
    idx = np.flatnonzero(lanes.lane_eligible(recs))
    assert idx.size > 2 * lanes.LANES
    one = np.zeros(n, METRICS)
    lanes.compiled()(recs, idx, x0, dt, steps, one, lanes.fixed_table())
    monkeypatch.setattr(lanes, "SLICE_WORK", 1)
    for threads in (1, 2):
        m = np.zeros(n, METRICS)
        lanes.run_sliced(recs, idx, x0, dt, steps, m, threads)
        assert _same(m[idx], one[idx], rtol=0.0), threads  # bit for bit, padding aside
    # the one-scenario kernel: all records (trajectories), and the points records only
    # (not consecutive) in a lane batch
    samples = int(steps.max()) + 1
    ref_m, ref_t = run_records(recs, x0, dt, steps, RK4, 1, samples)
    ref_l, _ = run_records(recs, x0, dt, steps, RK4)
    monkeypatch.setattr(sim, "SCALAR_SLICE_WORK", 1)
    got_m, got_t = run_records(recs, x0, dt, steps, RK4, 1, samples)
    assert _same(got_m, ref_m, rtol=0.0)
    assert all(np.array_equal(got_t[f], ref_t[f], equal_nan=True) for f in SAMPLE.names)
    got_l, _ = run_records(recs, x0, dt, steps, RK4)
    assert _same(got_l, ref_l, rtol=0.0)


@pytest.mark.parametrize("seed", [0, 1])
def test_moving_goals_run_in_the_lanes_as_in_the_one_scenario_kernel(seed):
    """Waypoint and periodic goals (a few paths shared by many records, with and without the
    feed-forward) in the lane kernel: the one-scenario kernel's metrics, bit for bit without
    a barrier law."""
    from dualarm.references import PeriodicPath, Waypoints
    from dualarm.sim import _records_of

    paths = [Waypoints([0.0, 0.2, 0.4], [[0, 0, 0], [0.05, -0.02, 0.01], [0.0, 0.03, 0.0]],
                       [[0, 0, 0], [0.0, 0.0, 0.3], [0.1, 0.0, 0.0]]),
             Waypoints([0.0, 0.3, 0.5], [[0, 0, 0], [0.02, 0.02, 0.0], [0.0, 0.0, 0.02]],
                       interpolation="spline"),
             PeriodicPath([0.02, 0.01, 0.0, 0.0, 0.0, 0.1], 2.0, 0.3)]
    base = [p for p in _problems(150, seed) if p.plant == "frames"]
    pbs = [p.replace(reference=paths[i % 3], feedforward=bool(i % 2)) if i % 4 else p
           for i, p in enumerate(base)]
    recs, x0, refs = _records_of(pbs)
    n = len(pbs)
    dt = np.random.default_rng(seed).choice([5e-4, 1e-3], n)
    steps = np.array([int(round(p.duration / d)) for p, d in zip(pbs, dt, strict=True)])
    eligible = lanes.lane_eligible(recs)
    moving = recs["reference"] > 0
    assert (eligible & moving).sum() > 50  # the moving goals run in the lanes now
    ref = np.zeros(n, METRICS)
    _loop.run_batch(recs, refs, x0, dt, steps, np.ones(n, np.int64), RK4,
                    np.zeros((n, 0), SAMPLE), ref)
    idx = np.flatnonzero(eligible)
    got = np.zeros(n, METRICS)
    lanes.compiled()(recs, idx, x0, dt, steps, got, refs)
    barrier = (recs["law_p"]["kind"] == 2) | (recs["law_w"]["kind"] == 2)
    plain = idx[~barrier[idx]]
    assert plain.size > 20
    assert _same(ref[plain], got[plain], rtol=0.0)  # bit for bit
    assert _same(ref[idx], got[idx])
    # and simulate_batch takes that path: the same numbers as trajectory runs
    fast = simulate_batch(pbs[:20], "rk4", dt=1e-3, errors="flag")
    slow = simulate_batch(pbs[:20], "rk4", dt=1e-3, errors="flag", trajectories=True)
    for a, b in zip(fast, slow, strict=True):
        assert a.metrics["position"]["iae"] == pytest.approx(b.metrics["position"]["iae"],
                                                              rel=1e-9)


@pytest.mark.parametrize("n_blocks", [3, 20, 33, 65, 100])
def test_a_threaded_batch_is_cut_into_enough_even_calls(n_blocks, monkeypatch):
    """At least CALLS_PER_THREAD calls a thread (one block a call below that), block counts
    within one of each other, whole blocks from the start: the blocks of run_lanes."""
    from dualarm.core import lanes as LN

    calls: list[np.ndarray] = []
    monkeypatch.setattr(LN, "compiled", lambda k=None: lambda scs, part, *a: calls.append(part))
    n = n_blocks * LN.LANES - 5  # a short last block
    idx = np.arange(n)
    steps = np.full(n, 10_000)
    scs = np.zeros(n, [("reference", np.int64)])
    LN.run_sliced(scs, idx, None, None, steps, None, threads=2)
    parts = sorted(calls, key=lambda p: int(p[0]))
    assert np.array_equal(np.concatenate(parts), idx)
    assert all(int(p[0]) % LN.LANES == 0 for p in parts)
    sizes = [-(-len(p) // LN.LANES) for p in parts]
    assert len(parts) >= min(n_blocks, 2 * LN.CALLS_PER_THREAD)
    assert max(sizes) - min(sizes) <= 1


_INLINED = r"""
import re
import llvmlite.binding as llvm
from dualarm.core import lanes

lanes._warm_up(lanes.run_lanes)  # a user's first direct call of the public entry
kernel = lanes.compiled()
ir = kernel.inspect_llvm(kernel.signatures[0])
stages = ["_eval_lane", "_stage1", "_axpy", "_rk4_combine"]
called = [s for s in stages
          if re.search(r"call [^\n]*@_ZN7dualarm4core5lanes\d+" + s + "B", ir)]
print("called", ",".join(called) or "-")
print("vectors", len(re.findall(r"<(?:4|8) x double>", ir)))
"""


def test_the_lane_kernel_compiles_with_its_stage_functions_inlined_and_vectorised(tmp_path):
    """compiled() raises LLVM's inlining threshold while the lane kernel compiles: the four
    stage functions, typed by numba once each, are inlined into the lane loops (no call to
    them is left) and those loops are vectorised (packed double vectors). Compiled from an
    empty cache in a fresh process, as on a first install (about 20 s on 2 cores), by a
    first direct call of run_lanes (which, when it was the dispatcher itself, compiled and
    cached the kernel without the option)."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    out = subprocess.run([sys.executable, "-c", _INLINED], env=env, capture_output=True,
                         text=True, check=True).stdout.split("\n")
    got = dict(row.split(" ", 1) for row in out if row)
    assert got["called"] == "-"
    assert int(got["vectors"]) > 1000


def test_run_lanes_refuses_a_reference_row_past_the_table():
    """The public entry checks the rows the kernel would read, as run_sliced does."""
    from dualarm.errors import InvalidInputError

    pbs = [p for p in _problems(8, 3) if p.plant == "frames"][:2]
    recs, x0 = _records(pbs)
    recs["reference"][1] = 3  # the default table holds the fixed goal only (row 0)
    n = len(pbs)
    with pytest.raises(InvalidInputError, match=r"reference row 3 is past the reference "
                                                r"table \(rows 0 to 0\)"):
        lanes.run_lanes(recs, np.arange(n), x0, np.full(n, 1e-3), np.full(n, 10),
                        np.zeros(n, METRICS))


def test_run_lanes_refuses_a_goal_given_per_call():
    """A record whose goal is given per call (reference -1) is refused, not run on the
    fixed goal (the kernel reads no row for it)."""
    from dualarm.errors import InvalidInputError

    pbs = [p for p in _problems(8, 3) if p.plant == "frames"][:2]
    recs, x0 = _records(pbs)
    recs["reference"][0] = -1
    n = len(pbs)
    with pytest.raises(InvalidInputError, match=r"reference row -1 is negative .*rows 0 "
                                                r"\(the fixed goal\) to 0.*run_records"):
        lanes.run_sliced(recs, np.arange(n), x0, np.full(n, 1e-3), np.full(n, 10),
                         np.zeros(n, METRICS))
