"""First-use cost: the seconds numba takes to compile dualarm's kernels, and to load them after.

    python benchmarks/bench_compile.py [--repeat 1]

numba compiles a kernel the first time it is called after an install and caches the machine
code beside the package; every later process loads it. Each job below runs in a fresh Python
process with its own empty cache folder (``NUMBA_CACHE_DIR``), so that it compiles everything
it calls, and then once more in a fresh process on that folder (it loads):

* ``simulate``: one task-space run (``simulate`` of the paper's pose scenario, RK4; the
  one-scenario kernel, whose ZOH branch holds the V-safe law step);
* ``lanes``: the 64-lane batch kernel of ``simulate_batch`` and the task-space sweeps
  (``lanes.compiled()``);
* ``robot``: 0.02 s of ``run_kinematic`` on the default two-Panda model with the weighted QP
  (the robot tick), then the same with strict priorities and collision avoidance (the
  cascade and the collision rows).

Each row is the job's wall time (process start, imports, compilation or loading, the
run) and the compiling process's peak resident memory; ``--repeat`` runs of each, the
fastest counts. A job that uses a kernel another job
compiled compiles it again (separate folders), so the rows do not add up to an install's
first use. The machine line (CPU model, vector width, cores) is printed first; the last line
is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import _machine  # benchmarks/ is on sys.path when this file is run as a script

JOBS = {
    "simulate": (
        "from dualarm import simulate\n"
        "from dualarm.experiments import scenarios\n"
        "simulate(scenarios.pose('asymmetric'))\n"),
    "lanes": (
        "from dualarm.core import lanes\n"
        "lanes.compiled()\n"),
    "robot": (
        "import dataclasses\n"
        "from dualarm import RelativeFeedback, absolute_frame, law2, law4\n"
        "from dualarm.control import Controller, IKConfig, run_kinematic\n"
        "from dualarm.robot import Kinematics, load_model\n"
        "dm = load_model('default')\n"
        "home = Kinematics(dm).update(dm.q_home)\n"
        "p_a, q_a = absolute_frame(home.p1, home.q1, home.p2, home.q2)\n"
        "ctrl = Controller(p_d=tuple(p_a + [0.0, -0.1, 0.05]), q_d=tuple(q_a), law_p=law2(),\n"
        "                  law_w=law4(), relative=RelativeFeedback(kr=3.0))\n"
        "run_kinematic(dm, ctrl, rate_hz=500, duration=0.02)\n"
        "strict = dataclasses.replace(ctrl, ik=IKConfig(hierarchical=True, collision=True))\n"
        "run_kinematic(dm, strict, rate_hz=500, duration=0.02)\n"),
}


PEAK = ("\nimport resource\n"
        "print('peak_mb', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)\n")


def timed(code: str, cache: str) -> tuple[float, float]:
    """Wall seconds and peak resident memory (MB) of a fresh interpreter running ``code``.

    numba's cache in ``cache``; the memory is the process's own high-water mark.
    """
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code + PEAK], env=env, capture_output=True,
                          text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        sys.exit(f"error: the job failed (exit {done.returncode}):\n{done.stderr}")
    peak = [float(r.split()[1]) for r in done.stdout.splitlines() if r.startswith("peak_mb ")]
    return wall, peak[-1] if peak else math.nan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=1, help="runs of each job; the fastest counts")
    ap.add_argument("--jobs", default=",".join(JOBS), help="comma-separated: " + ", ".join(JOBS))
    args = ap.parse_args()
    names = [n for n in args.jobs.split(",") if n]
    unknown = [n for n in names if n not in JOBS]
    if unknown or args.repeat < 1:
        sys.exit(f"error: --jobs takes {', '.join(JOBS)} (got {unknown}); --repeat >= 1")
    mach = _machine.machine()
    print(_machine.line(mach), flush=True)
    out: dict[str, dict[str, float]] = {}
    for name in names:
        first = cached = math.inf
        peak = math.nan
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory(prefix="dualarm-numba-") as cache:
                (t, mb), (tc, _) = timed(JOBS[name], cache), timed(JOBS[name], cache)
                if t < first:
                    first, peak = t, mb
                cached = min(cached, tc)
        out[name] = {"first_s": round(first, 2), "cached_s": round(cached, 2),
                     "first_peak_mb": round(peak)}
        print(f"{name:9s} first use (compiles) {first:6.1f} s, peak {peak:5.0f} MB   "
              f"later (loads) {cached:5.1f} s", flush=True)
    print(json.dumps({"jobs": out, "machine": mach}))


if __name__ == "__main__":
    main()
