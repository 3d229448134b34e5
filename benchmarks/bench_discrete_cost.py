"""What the V-safe law step costs: IAE of the new step against the former one.

The digital controller (``discrete``: the V-safe step of ``docs/math.md#v-safe``; against
``discrete-frozen``, the former step) is run on

* the paper's scenarios (1-D, planar, dual-arm pose; the adaptive laws: asymmetric and
  barrier), and
* the study's 10,000 random dual-arm pose tasks (``examples/study_taskspace.toml``, the same
  tasks as the sweep: laws 1 + 3 and 2 + 4; the symmetric and master-slave runs are the same
  under both steps, a fixed law has nothing to bend),

at 100 Hz and 1 kHz, 10 s each. Per set and rate it prints, for the absolute position and
orientation IAE, the ratio of the sums (new / former), the median and the worst per-task
ratio, and how many runs let V rise beyond round-off (``1e-12 max(1, V0)``) under each step.

Run: PYTHONPATH=src .venv/bin/python benchmarks/bench_discrete_cost.py [--tasks 10000]
[--threads 2]. The last line printed is a JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import _machine  # benchmarks/ is on sys.path when this file is run as a script
import numpy as np

from dualarm.config import parse_scenario
from dualarm.experiments import scenarios as S
from dualarm.sim import TaskSpaceProblem, simulate_batch_records
from dualarm.sweep.sample import chunk_runs
from dualarm.sweep.spec import load_sweep

V_TOL = 1e-12
STUDY = Path(__file__).resolve().parents[1] / "examples" / "study_taskspace.toml"


def paper_problems() -> list[TaskSpaceProblem]:
    """The paper's scenarios with an adaptive law (the others do not change)."""
    out = []
    for name in ("asymmetric", "barrier"):
        out += [S.one_d(name), S.planar(name), S.pose(name)]
    return out


def study_problems(tasks: int) -> list[TaskSpaceProblem]:
    """The study's first ``tasks`` tasks with the asymmetric and barrier laws."""
    spec, base = load_sweep(STUDY)
    spec = spec.model_copy(update={"tasks": tasks})
    out = []
    for chunk in range(spec.n_chunks):
        for run in chunk_runs(spec, base, chunk):
            if run.grid.get("law") in ("asymmetric", "barrier"):
                out.append(parse_scenario(run.config).problem())
    return out


def compare(problems: list[TaskSpaceProblem], rate: float, threads: int) -> dict[str, object]:
    """IAE and V figures of both steps on ``problems`` at ``rate`` Hz."""
    got = {}
    t0 = time.perf_counter()
    for step, integrator in (("safe", "discrete"), ("frozen", "discrete-frozen")):
        got[step] = simulate_batch_records(problems, integrator, rate_hz=rate,
                                           threads=threads).metrics
    wall = time.perf_counter() - t0
    out: dict[str, object] = {"runs": len(problems), "rate_hz": rate, "wall_s": wall}
    for ch in ("position", "orientation"):
        new = got["safe"][ch]["iae"]
        old = got["frozen"][ch]["iae"]
        ok = old > 1e-12
        r = new[ok] / old[ok]
        out[ch] = {"sum_ratio": float(new.sum() / old.sum()), "median_ratio": float(np.median(r)),
                   "worst_ratio": float(r.max()), "best_ratio": float(r.min())}
    for step, m in got.items():
        rise = m["V_max_increase"] > V_TOL * np.maximum(1.0, m["V_initial"])
        out[f"V_rises_{step}"] = int(np.count_nonzero(rise))
        out[f"diverged_{step}"] = int(np.count_nonzero(m["diverged"]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tasks", type=int, default=10_000, help="study tasks (of 10,000)")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    a = ap.parse_args()
    mach = _machine.machine()
    print(f"{_machine.line(mach)}; threads {a.threads}", flush=True)
    sets = {"paper": paper_problems(), "study": study_problems(a.tasks)}
    rows = []
    print(f"{'set':<7}{'rate':>7}{'runs':>7}{'IAE p new/old':>15}{'median':>8}{'worst':>8}"
          f"{'IAE w new/old':>15}{'median':>8}{'worst':>8}{'V rises new':>13}{'old':>6}"
          f"{'wall s':>8}")
    for name, pbs in sets.items():
        for rate in (100.0, 1000.0):
            r = compare(pbs, rate, a.threads)
            p, w = r["position"], r["orientation"]
            assert isinstance(p, dict) and isinstance(w, dict)
            print(f"{name:<7}{rate:>7.0f}{r['runs']:>7}{p['sum_ratio']:>15.4f}"
                  f"{p['median_ratio']:>8.4f}{p['worst_ratio']:>8.4f}{w['sum_ratio']:>15.4f}"
                  f"{w['median_ratio']:>8.4f}{w['worst_ratio']:>8.4f}{r['V_rises_safe']:>13}"
                  f"{r['V_rises_frozen']:>6}{r['wall_s']:>8.1f}")
            rows.append({"set": name, **r})
    print(json.dumps({"v_tol": V_TOL, "rows": rows, "threads": a.threads, "machine": mach}))


if __name__ == "__main__":
    main()
