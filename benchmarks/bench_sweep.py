"""Throughput of `dualarm sweep`: a 10,000-task pose sweep on a Dask LocalCluster of 1 and of 2
workers, and a robot sweep in one process.

    python benchmarks/bench_sweep.py [--tasks 10000] [--chunk-size 250] [--repeat 2]
                                     [--robot-tasks 25]

Each task is a random dual-arm pose task like examples/sweep_quick.toml (both tools displaced,
turned by up to 1 rad, a random target and relative gain) run with one law (barrier) for
``--duration`` s at RK4 ``dt = --dt`` (10 s at 1e-3: 1e4 steps a run, 1e8 scenario-steps for
the default 10,000 tasks). Each cluster is started and its workers' numba kernels are loaded
(a tiny chunk on every worker) before the clock starts; the timed part is ``run_sweep`` on
that cluster (``scheduler=`` its address) into a fresh directory: sampling, validation,
simulation, the tables' trip back, the atomic chunk files and results.parquet. Peak RSS is
each worker's high-water resident set after the sweep (``VmHWM`` of ``/proc/self/status``, so it
includes its start-up and the warm-up; not ``ru_maxrss``, which a spawned worker inherits from
the driver: after the driver compiled the lane kernel, 864 MB for every worker).
The clusters are the one ``dualarm sweep --workers N`` starts
(:func:`dualarm.sweep.engine.local_cluster`, with its quieter Dask housekeeping).
The 1- and 2-worker sweeps run alternately ``--repeat`` times; the fastest of each counts
(the machine this was written on is shared, and its speed drifts by tens of percent over
minutes), every attempt is printed. The same sweep then runs once without Dask, in this
process, to show what the cluster costs; the three tables must be identical.

The robot sweep uses examples/sweep_robot.toml (``tasks`` set to ``--robot-tasks``; its grid
has 4 variants, so the default 25 tasks are 100 runs, ~1 s each with mink among them: 200
tasks would be 800 runs, too long for the default) through ``run_sweep`` in this process,
after a one-task warm-up; it reports "not available yet" (null in the JSON) while that file
or ``dualarm.sweep.robot`` does not exist (or with ``--robot-tasks 0``).

The lane kernel alone on the same tasks, in the same run (after each attempt's clusters;
the fastest counts): the runs of every chunk are built first (``chunk_runs``, then
``parse_scenario(...).problem()``: the build's time is printed, it is not the kernel's),
then each chunk's problems go through ``simulate_batch_records(problems, "rk4", dt=dt)``
on one thread, the call the chunk runner (``dualarm.sweep.taskspace``) makes; the clock
covers those calls only. ``worker_over_kernel`` is the sweep's scenario-steps a second in
one Dask worker over the kernel's: issue 22's target is at least 0.85 (and 2 workers at
least 1.9x one).

The machine line (CPU model, vector width, cores) is printed first.

Prints its figures; the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import _machine  # benchmarks/ is on sys.path when this file is run as a script

from dualarm.config import parse_scenario
from dualarm.sim import simulate_batch_records
from dualarm.sweep import compute_chunk, parse_sweep, run_sweep
from dualarm.sweep.engine import local_cluster
from dualarm.sweep.sample import chunk_runs
from dualarm.validation import read_toml

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

#: The random pose tasks of examples/sweep_quick.toml.
RANDOM = {
    "initial.p1": {"uniform": [[0.7, -0.3, -0.5], [1.3, 0.3, 0.1]]},
    "initial.p2": {"uniform": [[-0.3, -0.1, -0.05], [0.3, 0.5, 0.55]]},
    "initial.q1": {"rotation": 1.0},
    "initial.q2": {"rotation": 1.0},
    "target.p": {"uniform": [[-0.3, -0.3, -0.3], [0.3, 0.3, 0.3]]},
    "relative.kr": {"choice": [0.5, 1.0, 2.0]},
}

TARGET_SCALING = 1.6
TARGET_STEPS = 1e7
TARGET_MEM_MB = 1024.0
#: Issue 22: a worker within 0.85 of the kernel's own rate, 2 workers at least 1.9x one.
TARGET_WORKER_OVER_KERNEL = 0.85
TARGET_SCALING_22 = 1.9


def pose_sweep(tasks: int, chunk_size: int, duration: float, dt: float) -> dict[str, Any]:
    base = read_toml(EXAMPLES / "pose_symmetric.toml")
    base["duration"] = duration
    return {"name": "bench", "kind": "taskspace", "tasks": tasks, "seed": 7,
            "chunk_size": chunk_size, "integrator": "rk4", "dt": dt,
            "grid": {"law": ["barrier"]}, "random": RANDOM, "base": base}


def _warm(spec_json: str, base: dict[str, Any]) -> int:
    """Run on every worker: load/compile the kernels with a tiny chunk."""
    return int(compute_chunk(spec_json, base, 0).num_rows)


def _peak_rss_mb() -> float:
    """This process's peak resident set (MB).

    Linux: ``VmHWM``, the high-water mark of this process's own memory. ``ru_maxrss`` is
    carried over ``fork`` and ``exec``, so a Dask worker (spawned: forked, then exec'd)
    reports at least the driver's peak at the time it started. Elsewhere: ``ru_maxrss``.
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def on_cluster(n_workers: int, data: dict[str, Any], tiny: dict[str, Any],
               out: Path) -> dict[str, Any]:
    """Start a LocalCluster of ``n_workers``, warm it up, time the sweep on it."""
    from distributed import Client

    t0 = time.perf_counter()
    cluster = local_cluster(n_workers)  # the cluster `dualarm sweep --workers N` starts
    client = Client(cluster)
    client.wait_for_workers(n_workers)
    t_start = time.perf_counter() - t0
    try:
        tspec, tbase = parse_sweep(tiny)
        t1 = time.perf_counter()
        warmed = client.run(_warm, tspec.model_dump_json(), tbase)
        t_warm = time.perf_counter() - t1
        assert len(warmed) == n_workers, warmed
        spec, base = parse_sweep(data)
        t2 = time.perf_counter()
        res = run_sweep(spec, base, out, scheduler=cluster.scheduler_address)
        seconds = time.perf_counter() - t2
        rss = client.run(_peak_rss_mb)
    finally:
        client.close()
        cluster.close()
    assert res.table.num_rows == spec.n_runs and len(res.computed) == spec.n_chunks
    return {"seconds": seconds, "start_s": t_start, "warm_s": t_warm, "table": res.table,
            "rss_mb": sorted(rss.values()), "runs": spec.n_runs,
            "chunks_per_worker": spec.n_chunks / n_workers}


def _identical(a: Any, b: Any) -> bool:
    """Two tables with the same columns, bit for bit (NaN equal to NaN)."""
    return bool(a.num_rows == b.num_rows and a.column_names == b.column_names and all(
        x.combine_chunks().view("int64").equals(y.combine_chunks().view("int64"))
        if x.type == "double" else x.equals(y)
        for x, y in zip(a.columns, b.columns, strict=True)))


def kernel_alone(data: dict[str, Any]) -> dict[str, float]:
    """The lane kernel alone on the sweep's tasks, chunk by chunk as the workers run them.

    ``{"seconds": the simulate_batch_records calls, "build_s": building the problems}``.
    """
    spec, base = parse_sweep(data)
    if spec.integrator != "rk4":
        raise RuntimeError(f"the kernel-alone timing expects rk4, got {spec.integrator!r}")
    t0 = time.perf_counter()
    chunks = [[parse_scenario(r.config).problem() for r in chunk_runs(spec, base, c)]
              for c in range(spec.n_chunks)]
    t_build = time.perf_counter() - t0
    t1 = time.perf_counter()
    for problems in chunks:
        simulate_batch_records(problems, "rk4", dt=spec.dt)
    return {"seconds": time.perf_counter() - t1, "build_s": t_build}


def robot_sweep(tasks: int, tmp: Path) -> dict[str, Any] | None:
    path = EXAMPLES / "sweep_robot.toml"
    if tasks < 1 or not path.exists():
        return None
    try:
        import dualarm.sweep.robot  # noqa: F401
    except ImportError:
        return None
    data = read_toml(path, "sweep")
    warm = dict(data, tasks=1, chunk_size=1)
    spec_w, base_w = parse_sweep(warm, EXAMPLES)
    t0 = time.perf_counter()
    run_sweep(spec_w, base_w, tmp / "robot-warm")
    t_warm = time.perf_counter() - t0
    spec, base = parse_sweep(dict(data, tasks=tasks), EXAMPLES)
    t1 = time.perf_counter()
    res = run_sweep(spec, base, tmp / "robot")
    seconds = time.perf_counter() - t1
    return {"runs": res.table.num_rows, "seconds": seconds, "warm_s": t_warm,
            "grid_points": spec.grid_size, "chunks": spec.n_chunks}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tasks", type=int, default=10_000, help="pose tasks (runs)")
    ap.add_argument("--chunk-size", type=int, default=250, help="tasks per chunk")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds a run")
    ap.add_argument("--dt", type=float, default=1e-3, help="RK4 step (s)")
    ap.add_argument("--repeat", type=int, default=2,
                    help="attempts of each cluster size (the fastest counts)")
    ap.add_argument("--robot-tasks", type=int, default=25,
                    help="robot sweep tasks (x the file's grid points; 0: skip)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat must be >= 1, got {args.repeat}")

    mach = _machine.machine()
    print(_machine.line(mach), flush=True)
    data = pose_sweep(args.tasks, args.chunk_size, args.duration, args.dt)
    tiny = pose_sweep(2, 2, 0.05, args.dt)
    steps_per_run = round(args.duration / args.dt)
    total_steps = args.tasks * steps_per_run
    print(f"pose sweep: {args.tasks} tasks x 1 law (barrier), {args.duration:g} s at "
          f"dt {args.dt:g} = {steps_per_run} steps a run, {total_steps:.3g} scenario-steps, "
          f"chunks of {args.chunk_size}")
    load = os.getloadavg()[0]
    print(f"  {os.cpu_count()} CPUs, load average {load:.2f} before the start"
          + ("  (WARNING: the machine is busy; the figures, above all the scaling, are "
             "understated)" if load > 0.5 else ""))
    out: dict[str, Any] = {"tasks": args.tasks, "chunk_size": args.chunk_size,
                           "steps_per_run": steps_per_run, "cpus": os.cpu_count(),
                           "load_before": round(load, 2)}
    # compile the kernels (or load them from numba's cache) here first: the workers then load
    # them from the cache, as on any machine after the first use, and their peak memory is
    # the sweep's, not LLVM's (compiling the lane kernel once needs about 1.3 GB)
    tspec, tbase = parse_sweep(tiny)
    t0 = time.perf_counter()
    _warm(tspec.model_dump_json(), tbase)
    t_compile = time.perf_counter() - t0
    print(f"  kernels compiled or loaded from the cache in the driver: {t_compile:.1f} s "
          f"(driver peak RSS so far {_peak_rss_mb():.0f} MB)")
    out["driver_warm_s"] = round(t_compile, 1)
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as d:
        tmp = Path(d)
        r: dict[int, dict[str, Any]] = {}
        peaks: list[float] = []  # every worker's peak RSS, every attempt
        kern: dict[str, float] | None = None  # the fastest kernel-alone timing
        # 1 and 2 workers alternately, --repeat times; the fastest attempt of each counts
        # (this shared machine's speed drifts by +-30 % over minutes: see the README)
        for attempt in range(args.repeat):
            for n in (1, 2):
                got = on_cluster(n, data, tiny, tmp / f"w{n}-{attempt}")
                rate = got["runs"] / got["seconds"]
                print(f"  {n} worker{'s' if n > 1 else ' '}: {got['seconds']:7.1f} s  "
                      f"{rate:7.1f} runs/s  {total_steps / got['seconds'] / n:.3g} "
                      f"scenario-steps/s per worker  (cluster start {got['start_s']:.1f} s, "
                      f"warm-up {got['warm_s']:.1f} s, not timed)  peak RSS per worker "
                      + ", ".join(f"{m:.0f}" for m in got["rss_mb"]) + " MB")
                peaks.extend(got["rss_mb"])
                if n not in r or got["seconds"] < r[n]["seconds"]:
                    r[n] = got
            # the lane kernel alone on the same tasks, after this attempt's clusters
            k = kernel_alone(data)
            print(f"  lane kernel alone, same tasks, chunk by chunk, 1 thread: "
                  f"{k['seconds']:7.1f} s  {total_steps / k['seconds']:.3g} scenario-steps/s "
                  f"(building the problems first: {k['build_s']:.1f} s, not timed)")
            if kern is None or k["seconds"] < kern["seconds"]:
                kern = k
        # the same sweep without Dask, in this process (where the time goes)
        spec, base = parse_sweep(data)
        t0 = time.perf_counter()
        local = run_sweep(spec, base, tmp / "local")
        t_local = time.perf_counter() - t0
        print(f"  no Dask, in this process: {t_local:7.1f} s  {spec.n_runs / t_local:7.1f} "
              f"runs/s  {total_steps / t_local:.3g} scenario-steps/s")
        out["scenario_steps_per_s_in_process"] = round(total_steps / t_local)
        same = all(_identical(r[1]["table"], t) for t in (r[2]["table"], local.table))
        print(f"  1- and 2-worker and in-process tables identical: {same}")
        robot = robot_sweep(args.robot_tasks, tmp)
    rps1 = r[1]["runs"] / r[1]["seconds"]
    rps2 = r[2]["runs"] / r[2]["seconds"]
    scaling = rps2 / rps1
    steps1 = total_steps / r[1]["seconds"]
    steps2 = total_steps / r[2]["seconds"] / 2
    peak = max(peaks)
    assert kern is not None
    steps_kernel = total_steps / kern["seconds"]
    w_over_k = steps1 / steps_kernel
    w2_over_k = steps2 / steps_kernel
    local_over_k = total_steps / t_local / steps_kernel
    print(f"  scaling 2 over 1 worker: {scaling:.2f}x")
    print(f"  one worker over the lane kernel alone: {steps1:.3g} / {steps_kernel:.3g} = "
          f"{w_over_k:.3f} (2 workers, per worker: {w2_over_k:.3f}; no Dask, in this process: "
          f"{local_over_k:.3f})")
    print(f"  driver peak RSS: {_peak_rss_mb():.0f} MB")
    if robot is None:
        print("robot sweep: not available yet")
        robot_rps = None
    else:
        robot_rps = robot["runs"] / robot["seconds"]
        print(f"robot sweep: {robot['runs']} runs ({args.robot_tasks} tasks x "
              f"{robot['grid_points']} grid points, {robot['chunks']} chunks) in one process: "
              f"{robot['seconds']:.1f} s, {robot_rps:.2f} runs/s (warm-up "
              f"{robot['warm_s']:.1f} s, not timed)")
    checks = [
        (f"2 workers >= {TARGET_SCALING}x 1 worker", scaling >= TARGET_SCALING,
         f"{scaling:.2f}x"),
        (f">= {TARGET_STEPS:.0e} scenario-steps/s per worker", steps1 >= TARGET_STEPS,
         f"{steps1:.3g} (1 worker), {steps2:.3g} (2 workers)"),
        (f"peak memory per worker < {TARGET_MEM_MB:.0f} MB", peak < TARGET_MEM_MB,
         f"{peak:.0f} MB"),
        (f"issue 22: one worker >= {TARGET_WORKER_OVER_KERNEL:g} of the kernel's rate",
         w_over_k >= TARGET_WORKER_OVER_KERNEL, f"{w_over_k:.3f}"),
        (f"issue 22: 2 workers >= {TARGET_SCALING_22:g}x 1 worker", scaling >= TARGET_SCALING_22,
         f"{scaling:.2f}x"),
    ]
    print("targets:")
    for what, ok, value in checks:
        print(f"  {'met    ' if ok else 'NOT met'}  {what}: {value}")
    out.update({
        "runs_per_s_1worker": round(rps1, 2),
        "runs_per_s_2workers": round(rps2, 2),
        "scaling_2_over_1": round(scaling, 3),
        "scenario_steps_per_s_per_worker": round(steps1),
        "scenario_steps_per_s_per_worker_2workers": round(steps2),
        "seconds_1worker": round(r[1]["seconds"], 2),
        "seconds_2workers": round(r[2]["seconds"], 2),
        "cluster_start_s": [round(r[1]["start_s"], 2), round(r[2]["start_s"], 2)],
        "peak_mem_mb_per_worker": round(peak, 1),
        "robot_runs_per_s": None if robot_rps is None else round(robot_rps, 3),
        "tables_identical": same,
        "targets_met": {"scaling": scaling >= TARGET_SCALING,
                        "steps_per_s": steps1 >= TARGET_STEPS,
                        "memory": peak < TARGET_MEM_MB},
        "kernel_scenario_steps_per_s": round(steps_kernel),
        "kernel_seconds": round(kern["seconds"], 2),
        "kernel_build_s": round(kern["build_s"], 2),
        "worker_over_kernel": round(w_over_k, 4),
        "worker_over_kernel_2workers": round(w2_over_k, 4),
        "in_process_over_kernel": round(local_over_k, 4),
        "target_worker_over_kernel_met": w_over_k >= TARGET_WORKER_OVER_KERNEL,
        "target_scaling_1_9_met": scaling >= TARGET_SCALING_22,
        "machine": mach,
    })
    sys.stdout.flush()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
