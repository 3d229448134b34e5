"""Batch throughput: N random two-frame pose loops, barrier laws, periodic relative task.

N = 10,000 scenarios (``--n``), fixed step 1 ms, 10 s each (1e8 scenario-steps), RK4.
Side by side in the same run:

* ``simulate_batch`` on one thread and on two (best of ``--repeat`` runs each);
* the per-scenario scipy approach, one scenario at a time with ``scipy.integrate.solve_ivp``
  (DOP853) on a sample of ``--sample`` scenarios, extrapolated to N, in two forms:
  the closed loop written in plain numpy (``tests/oracle.py``, the suite's independent
  reference: what a user without dualarm's kernels would integrate), rtol 1e-8 (this is the
  ``speedup_vs_scipy`` of the JSON line), and dualarm's own compiled right-hand side through
  ``simulate(pb, "adaptive")``, rtol 1e-10 (a stronger peer, ``..._compiled_rhs``);
* the largest relative difference of the sample's metrics between the batch and each peer;
* peak memory (resident set size of the whole process, MB);
* a quarter of the scenarios with a moving goal (one shared minimum-jerk ``Waypoints``)
  against the same scenarios' fixed goals, alternately, best of ``--repeat`` each, on one
  thread (``waypoints_over_fixed``; the moving-goals issue's target is 0.8).

The machine line (CPU model, vector width, cores) is printed first; ``vector_width`` in the
JSON is the widest SIMD extension LLVM (numba's compiler, which vectorises the lane kernel)
finds on the host: ``{"bits", "isa", "llvm_cpu"}``. Issue 22's targets are printed too: the
lane kernel at least 1000x the plain-numpy peer on one core, 2 threads at least 1.9x one.

The last line is one JSON object. Run: ``python benchmarks/bench_batch.py [--n N]``.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time
from pathlib import Path

import _machine  # benchmarks/ is on sys.path when this file is run as a script
import numpy as np

from dualarm import (
    PeriodicRelative,
    TaskSpaceProblem,
    Waypoints,
    law2,
    law4,
    simulate,
    simulate_batch,
)
from dualarm.metrics import relative_difference

#: Issue 22's targets: the lane kernel over the plain-numpy peer on one core; 2 threads / 1.
TARGET_SPEEDUP = 1000.0
TARGET_THREADS = 1.9


def random_rotation(rng: np.random.Generator, max_angle: float) -> tuple[float, ...]:
    """A unit quaternion uniformly random in axis, angle uniform in [0, max_angle] (rad)."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    a = rng.uniform(0.0, max_angle)
    return (math.cos(a / 2), *(math.sin(a / 2) * axis))


def parameters(n: int, seed: int = 2026) -> list[dict]:
    """``n`` random pose scenarios: hands 0.2-0.6 m apart, goal within 0.3 m and 60 deg."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        p1 = rng.uniform(-0.3, 0.3, 3)
        p2 = p1 + rng.uniform(0.2, 0.6) * rng.choice([-1, 1]) * np.eye(3)[rng.integers(3)]
        pd = 0.5 * (p1 + p2) + rng.uniform(-0.3, 0.3, 3)
        amp = np.concatenate([rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.3, 0.3, 3)])
        out.append({
            "p1": p1, "p2": p2, "p_d": pd, "amplitude": tuple(amp),
            "frequency": float(rng.uniform(0.2, 1.0)), "phase": float(rng.uniform(0, 2 * math.pi)),
            "kp": rng.uniform(0.5, 2.0, 3), "kw": rng.uniform(0.5, 2.0, 3),
            "q1": random_rotation(rng, math.pi / 3), "q2": random_rotation(rng, math.pi / 3),
            "q_d": random_rotation(rng, math.pi / 3)})
    return out


def problems(n: int, seed: int = 2026, duration: float = 10.0) -> list[TaskSpaceProblem]:
    """The scenarios of :func:`parameters` with barrier laws 2 and 4 (default gains)."""
    return [TaskSpaceProblem(
        "frames", d["p1"], d["p2"], d["p_d"], law_p=law2(), law_w=law4(),
        relative=PeriodicRelative(d["amplitude"], d["frequency"], d["phase"]),
        kp=d["kp"], kw=d["kw"], q1=d["q1"], q2=d["q2"], q_d=d["q_d"], duration=duration)
        for d in parameters(n, seed)]


def plain_numpy_scenarios(n: int, seed: int = 2026, duration: float = 10.0) -> list:
    """The same scenarios for ``tests/oracle.py``: the closed loop written in plain numpy.

    It is what a user without dualarm's kernels would integrate with ``solve_ivp``: an
    independent implementation of the same equations (the test suite's reference).
    """
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests import oracle as O

    l2, l4 = law2(), law4()
    lp = O.Law("barrier", l2.alpha0, l2.gamma, l2.k, True)
    lw = O.Law("barrier", l4.alpha0, l4.gamma, l4.k, False)
    return [O.Scenario("frames", tuple(d["p_d"]), tuple(d["kp"]), lp,
                       O.Periodic(d["amplitude"], d["frequency"], d["phase"]),
                       tuple(d["p1"]), tuple(d["p2"]), duration, q_d=d["q_d"],
                       kw=tuple(d["kw"]), law_w=lw, q1=d["q1"], q2=d["q2"])
            for d in parameters(n, seed)]


def flat(m: dict) -> dict[str, float | None]:
    """Metric dict of a frames run flattened to ``name -> value``."""
    out: dict[str, float | None] = {}
    for k, v in m.items():
        if isinstance(v, dict):
            out.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--sample", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3, help="runs of each batch; the best counts")
    args = ap.parse_args()
    mach = _machine.machine()
    vec = _machine.vector_width()
    print(_machine.line(mach), flush=True)
    dt = 1e-3
    pbs = problems(args.n)
    steps = args.n * int(round(10.0 / dt))
    simulate_batch(pbs[:4], dt=dt, threads=1)  # compile / load the kernels
    simulate_batch(pbs[:4], dt=dt, threads=2)

    def best_of(threads: int) -> tuple[float, list]:
        """Best wall time of ``args.repeat`` runs (the machine is shared), and the results."""
        best = math.inf
        res: list = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            res = simulate_batch(pbs, dt=dt, threads=threads)
            best = min(best, time.perf_counter() - t0)
        return best, res

    t1, one = best_of(1)
    t2, two = best_of(2)
    same = all(a.metrics == b.metrics for a, b in zip(one, two, strict=True))
    # the same scenarios with a moving goal: a minimum-jerk waypoint path about each goal
    # (one Waypoints object shared by all; its displacement is relative to each p_d, Q_d)
    path = Waypoints([0.0, 2.5, 5.0, 7.5], [[0, 0, 0], [0.1, -0.05, 0.0], [0.0, 0.1, 0.05],
                                            [0, 0, 0]],
                     [[0, 0, 0], [0, 0, 0.3], [0.2, 0, 0], [0, 0, 0]])
    nw = max(64, args.n // 4)
    moving = [pb.replace(reference=path) for pb in pbs[:nw]]
    simulate_batch(moving[:4], dt=dt, threads=1)
    # side by side with the same scenarios' fixed goals, alternately, best of --repeat each
    # (one run of each moved the ratio from 0.54 to 0.84-0.90 between two runs an hour apart)
    t_way = t_fix = math.inf
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        simulate_batch(pbs[:nw], dt=dt, threads=1)
        t_fix = min(t_fix, time.perf_counter() - t0)
        t0 = time.perf_counter()
        simulate_batch(moving, dt=dt, threads=1)
        t_way = min(t_way, time.perf_counter() - t0)
    s_way = nw * int(round(10.0 / dt)) / t_way
    s_fix = nw * int(round(10.0 / dt)) / t_fix

    idx = np.linspace(0, args.n - 1, args.sample).astype(int)
    t0 = time.perf_counter()
    ref = [simulate(pbs[i], "adaptive", rtol=1e-10, atol=1e-12, output_dt=dt).metrics
           for i in idx]
    t_ref = (time.perf_counter() - t0) / len(idx)
    worst = 0.0
    worst_key = ""
    for i, r in zip(idx, ref, strict=True):
        a, b = flat(one[i].metrics), flat(r)
        for k in a:
            d = relative_difference(a[k], b[k])
            if d > worst:
                worst, worst_key = d, k
    # the per-scenario scipy approach as a user would write it: a plain numpy right-hand
    # side (tests/oracle.py) through solve_ivp, at the tolerance that the 1e-4 agreement needs
    scs = plain_numpy_scenarios(args.n)
    from tests import oracle as O

    t0 = time.perf_counter()
    plain = [O.simulate(scs[i], dt=dt, rtol=1e-8, atol=1e-10).metrics for i in idx]
    t_plain = (time.perf_counter() - t0) / len(idx)
    worst_plain = 0.0
    for i, r in zip(idx, plain, strict=True):
        a = flat(one[i].metrics)
        b = {f"{ch}.{k}": v for ch, m in r.items() for k, v in m.items()}
        for k, v in b.items():
            worst_plain = max(worst_plain, relative_difference(a[k], v))
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    s1, s2 = steps / t1, steps / t2
    print(f"N = {args.n} scenarios x {int(round(10 / dt))} RK4 steps of {dt * 1e3:g} ms "
          f"= {steps:.2e} scenario-steps")
    print(f"simulate_batch, 1 thread : {t1:8.2f} s  {s1:.3g} scenario-steps/s")
    print(f"simulate_batch, 2 threads: {t2:8.2f} s  {s2:.3g} scenario-steps/s  "
          f"(identical metrics: {same})")
    print(f"solve_ivp DOP853 one at a time: {t_ref:.3f} s per scenario on {len(idx)}, "
          f"extrapolated to N: {t_ref * args.n:.0f} s -> {t_ref * args.n / t1:.0f}x slower "
          f"than 1 thread, {t_ref * args.n / t2:.0f}x than 2")
    print(f"largest relative metric difference batch vs solve_ivp: {worst:.2e} ({worst_key})")
    print(f"solve_ivp DOP853 (rtol 1e-8) on a plain numpy closed loop (tests/oracle.py), one at "
          f"a time: {t_plain:.3f} s per scenario on {len(idx)}, extrapolated to N: "
          f"{t_plain * args.n:.0f} s -> {t_plain * args.n / t1:.0f}x slower than 1 thread; "
          f"metrics agree to {worst_plain:.1e}")
    print(f"simulate_batch on waypoint references, 1 thread: {s_way:.3g} scenario-steps/s "
          f"({nw} scenarios) = {s_way / s_fix:.2f} of the same scenarios' fixed goals "
          f"({s_fix:.3g}, alternately, best of {args.repeat} each; target 0.8)")
    print(f"peak resident memory of the process: {peak_mb:.0f} MB")
    speedup = t_plain * args.n / t1
    print(f"issue 22's targets on {_machine.vector_label(vec)}: 1 thread / plain-numpy peer "
          f"= {speedup:.0f}x, target >= {TARGET_SPEEDUP:.0f}x: "
          f"{'met' if speedup >= TARGET_SPEEDUP else 'NOT met'}; 2 threads / 1 = {s2 / s1:.2f}x,"
          f" target >= {TARGET_THREADS:g}x: {'met' if s2 / s1 >= TARGET_THREADS else 'NOT met'}")
    print(json.dumps({
        "n": args.n, "scenario_steps": steps,
        "scenario_steps_per_s_1core": s1, "scenario_steps_per_s_2cores": s2,
        "speedup_vs_scipy": t_plain * args.n / t1,
        "speedup_vs_scipy_2cores": t_plain * args.n / t2,
        "scipy_s_per_scenario": t_plain, "max_metric_rel_diff": max(worst, worst_plain),
        "speedup_vs_scipy_compiled_rhs": t_ref * args.n / t1,
        "scipy_compiled_rhs_s_per_scenario": t_ref, "peak_mem_mb": peak_mb,
        "threads_identical": same,
        "waypoints_scenario_steps_per_s_1core": s_way, "waypoints_over_fixed": s_way / s_fix,
        "waypoints_fixed_scenario_steps_per_s_1core": s_fix,
        "vector_width": vec, "threads_scaling": s2 / s1,
        "target_speedup_1000_met": speedup >= TARGET_SPEEDUP,
        "target_threads_1_9_met": s2 / s1 >= TARGET_THREADS, "machine": mach,
    }))


if __name__ == "__main__":
    main()
