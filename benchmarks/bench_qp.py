"""QP solvers on the robot demo's own QPs: DAQP called directly vs through qpsolvers.

The QPs are those of the default demo's ticks (14 joint velocities, box bounds): the
nominal run (no bound active) and the far-goal run (bounds active). Each solver solves the
same problems; the solution must agree with DAQP's to 1e-6. Solvers that are not installed
are skipped (quadprog comes with the test extra; ``pip install proxsuite osqp`` for more).
The last line is one JSON object with the medians (us per QP).

Run: ``python benchmarks/bench_qp.py``.
"""

from __future__ import annotations

import json
import time
from ctypes import c_int

import _machine  # benchmarks/ is on sys.path when this file is run as a script
import daqp
import numpy as np
import qpsolvers

from dualarm.control import ControlTick, LoopState
from dualarm.experiments import robot as rx


def daqp_direct(p):
    """The weighted QP (box bounds and rows ``G x <= h``) by ``daqp.solve`` directly.

    The same call the package's weighted path makes (``Assembler`` in
    :mod:`dualarm.control.qp`), here on the stored problems so that every solver below gets
    exactly the same QP, without the assembly.
    """
    m = p.G.shape[0]
    upper = np.concatenate([p.upper, p.h])
    lower = np.concatenate([p.lower, np.full(m, -1e30)])
    sense = np.zeros(p.c.shape[0] + m, dtype=c_int)
    x, _, flag, _ = daqp.solve(p.H, p.c, p.G, upper, lower, sense)
    assert flag >= 1, flag
    return x


def problems(cfg: rx.RobotExperiment, every: int = 25) -> list:
    """The QPs of every ``every``-th tick of the asymmetric variant."""
    setup = rx.build(cfg)
    rec = rx.run_variant(setup, "asymmetric")
    tick = ControlTick(setup.dm, setup.controller("asymmetric"), 1.0 / cfg.rate_hz)
    law_p, law_w = setup.law_pair("asymmetric")
    out = []
    for k in range(0, len(rec.t), every):
        zp = float(np.log(rec.alpha_p[k] / (1 - rec.alpha_p[k]))) if law_p.kind == "barrier" \
            else float(rec.alpha_p[k])
        zw = float(rec.alpha_w[k])
        out.append(tick.problem(LoopState(float(rec.t[k]), rec.q[k], zp, zw)))
    return out


def median_us(fn, items, repeat: int = 5) -> float:
    best = np.inf
    for _ in range(repeat):
        times = []
        for p in items:
            t0 = time.perf_counter()
            fn(p)
            times.append(time.perf_counter() - t0)
        best = min(best, float(np.median(times)))
    return best * 1e6


def main() -> None:
    mach = _machine.machine()
    print(_machine.line(mach), flush=True)
    sets = {"nominal": problems(rx.builtin_experiment()),
            "far_goal": problems(rx.far_goal_experiment())}
    solvers = [s for s in ("daqp", "quadprog", "proxqp", "osqp")
               if s in qpsolvers.available_solvers]
    result: dict[str, dict[str, float]] = {}
    for name, probs in sets.items():
        ref = [daqp_direct(p) for p in probs]
        active = np.mean([np.any((np.abs(x - p.lower) < 1e-9) | (np.abs(x - p.upper) < 1e-9))
                          for x, p in zip(ref, probs, strict=True)])
        row = {"daqp_direct": median_us(daqp_direct, probs)}
        qps = [p.to_qpsolvers() for p in probs]
        for s in solvers:
            opts = {"eps_abs": 1e-9, "eps_rel": 1e-9} if s == "osqp" else {}
            err = max(float(np.max(np.abs(qpsolvers.solve_problem(q, solver=s, **opts).x - x)))
                      for q, x in zip(qps, ref, strict=True))
            row[f"qpsolvers_{s}"] = median_us(
                lambda q, s=s, opts=opts: qpsolvers.solve_problem(q, solver=s, **opts), qps)
            row[f"qpsolvers_{s}_max_diff"] = err
        result[name] = row
        print(f"{name}: {len(probs)} QPs, a bound active in {100 * active:.0f} % of them")
        for k, v in row.items():
            if not k.endswith("max_diff"):
                diff = row.get(f"{k}_max_diff")
                tail = f"  (max |x - x_daqp| {diff:.1e})" if diff is not None else ""
                print(f"  {k:22s} {v:8.1f} us{tail}")
    result["machine"] = mach  # type: ignore[assignment]
    print(json.dumps(result))


if __name__ == "__main__":
    main()
