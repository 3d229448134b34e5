"""One simulated hour at 1 kHz (3.6 million ticks) of the task-space pose loop, periodic task.

The paper's dual-arm pose scenario (``docs/math.md#experiments``: ``p1, p2, Q1, Q2, Q_d``, ``Kp = Kw
= I``, ``gamma = 100``, ``k = 0.25``) with a periodic relative task instead of the feedback
one: ``v_rd(t) = A 2 pi f cos(2 pi f t)``, ``A = (0.05, 0, 0.02, 0, 0.1, 0)`` (m, rad),
``f = 0.5 Hz`` (shears opening and closing), for each pair of laws (law 1 + law 3, law 2 +
law 4) and each integrator (``"discrete"``: the digital controller at 1 kHz; ``"rk4"`` at
1 ms). The compiled kernel runs all 3.6e6 steps with metrics at every step and keeps one
sample per second (3601).

Figures per run: the largest ``| |Q| - 1 |`` of both tools over the hour (unit quaternions;
the kernels renormalise after every step), the range of ``alpha_p``, ``alpha_w`` and ``V``
over the hour and over its last 10 minutes, the periodic orbit's drift (``V`` and the
absolute errors at the same phase, ``t = 600 s`` against ``t = 3600 s``) and the wall time.
Criteria: drift below 1e-12, alpha and V finite and bounded (``V <= V(0)``, barrier alphas in
``(0, 1)``), the orbit settled (``|V(3600) - V(600)| <= 1e-9``).

Run: PYTHONPATH=src .venv/bin/python benchmarks/bench_long.py [--hours 1] [--rate 1000]. The
last line printed is a JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import _machine  # benchmarks/ is on sys.path when this file is run as a script
import numpy as np

from dualarm import laws as L
from dualarm.core.types import RK4, ZOH
from dualarm.experiments import scenarios as S
from dualarm.relative import PeriodicRelative
from dualarm.sim import TaskSpaceProblem, run_records

AMPLITUDE = (0.05, 0.0, 0.02, 0.0, 0.1, 0.0)
FREQUENCY = 0.5


def problem(pair: str, duration: float) -> TaskSpaceProblem:
    """The pose scenario with the periodic relative task and the named law pair."""
    lp, lw = {"law1+law3": (L.law1(), L.law3()), "law2+law4": (L.law2(), L.law4())}[pair]
    return TaskSpaceProblem("frames", [1.0, 0.0, -0.2], [0.0, 0.2, 0.25], [0.0, 0.0, 0.0],
                            law_p=lp, law_w=lw,
                            relative=PeriodicRelative(AMPLITUDE, FREQUENCY), q1=S.POSE_Q1,
                            q2=S.POSE_Q2, q_d=S.POSE_QD, duration=duration)


def long_run(pair: str, method: int, hours: float = 1.0, rate: float = 1000.0
             ) -> dict[str, object]:
    """Run one (law pair, integrator) for ``hours`` h at ``rate`` Hz; the figures."""
    duration = 3600.0 * hours
    pb = problem(pair, duration)
    dt = 1.0 / rate
    steps = int(round(duration * rate))
    every = int(round(rate))  # one sample per second
    t0 = time.perf_counter()
    met, tr = run_records(np.array([pb.record()]), pb.initial_vector()[None, :], dt, steps,
                          method, every, steps // every + 1)
    wall = time.perf_counter() - t0
    m, s = met[0], tr[0][: int(met[0]["samples"])]
    drift = max(float(np.max(np.abs(np.linalg.norm(s[q], axis=1) - 1.0))) for q in ("q1", "q2"))
    last = s["t"] >= s["t"][-1] - 600.0

    def rng(x: np.ndarray) -> list[float]:
        return [float(x.min()), float(x.max())]

    # the same phase of the 2 s period every 600 s (samples are 1 s apart)
    phase = [int(i) for i in np.flatnonzero(np.isclose(np.mod(s["t"], 600.0), 0.0))]
    v_phase = s["V"][phase]
    out = {
        "pair": pair, "integrator": "rk4" if method == RK4 else "discrete",
        "ticks": int(m["steps"]), "diverged": bool(m["diverged"]), "wall_s": wall,
        "quat_norm_drift": drift,
        "alpha_p": rng(s["alpha_p"]), "alpha_w": rng(s["alpha_w"]), "V": rng(s["V"]),
        "V0": float(s["V"][0]),
        "alpha_p_last10min": rng(s["alpha_p"][last]), "alpha_w_last10min": rng(s["alpha_w"][last]),
        "V_last10min": rng(s["V"][last]),
        "V_phase": [float(v) for v in v_phase],
        "error_w_phase": [float(s["error_w"][i]) for i in phase],
        "V_phase_max_increase": float(np.max(np.diff(v_phase))) if len(phase) > 1 else 0.0,
        "all_finite": bool(np.all(np.isfinite(s["V"])) and np.all(np.isfinite(s["p1"]))),
    }
    barrier = pair == "law2+law4"
    out["ok"] = bool(
        not out["diverged"] and out["all_finite"] and drift < 1e-12
        and s["V"].max() <= s["V"][0] + 1e-12
        and (not barrier or bool(np.all((s["alpha_p"] > 0) & (s["alpha_p"] < 1)
                                        & (s["alpha_w"] > 0) & (s["alpha_w"] < 1))))
        and out["V_phase_max_increase"] <= 1e-12)
    return out


def _at(values: list[float], i: int) -> str:
    """``values[i]`` formatted, or ``-`` when the run is too short to have it.

    ``V`` is compared at the same phase every 600 s: a run under 600 s has only ``t = 0``.
    """
    return f"{values[i]:.2e}" if len(values) > 1 else "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--rate", type=float, default=1000.0, help="control rate (Hz)")
    a = ap.parse_args()
    if not (math.isfinite(a.hours) and a.hours > 0.0):
        ap.error(f"--hours must be a positive number, got {a.hours}")
    if not (math.isfinite(a.rate) and a.rate >= 1.0 and a.rate == int(a.rate)):
        ap.error(f"--rate must be a whole number of Hz, at least 1 (one sample a second), "
                 f"got {a.rate}")
    mach = _machine.machine()
    print(_machine.line(mach), flush=True)
    rows = [long_run(p, m, a.hours, a.rate) for p in ("law1+law3", "law2+law4")
            for m in (ZOH, RK4)]
    print(f"{'laws':<11}{'integrator':<10}{'ticks':>9}{'|Q|-1':>10}{'alpha_p':>18}"
          f"{'alpha_w':>18}{'V':>21}{'V(600 s)':>10}{'V(T)':>10}{'wall':>7}  ok")
    for r in rows:
        ap_, aw, v = r["alpha_p"], r["alpha_w"], r["V"]
        print(f"{r['pair']:<11}{r['integrator']:<10}{r['ticks']:>9}"
              f"{r['quat_norm_drift']:>10.1e}"
              f"{f'[{ap_[0]:.4f}, {ap_[1]:.4f}]':>18}"  # type: ignore[index]
              f"{f'[{aw[0]:.4f}, {aw[1]:.4f}]':>18}"  # type: ignore[index]
              f"{f'[{v[0]:.2e}, {v[1]:.2e}]':>21}"  # type: ignore[index]
              f"{_at(r['V_phase'], 1):>10}{_at(r['V_phase'], -1):>10}"  # type: ignore[arg-type]
              f"{r['wall_s']:>6.1f}s  {r['ok']}")
    print(json.dumps({"hours": a.hours, "rate_hz": a.rate, "amplitude": AMPLITUDE,
                      "frequency": FREQUENCY, "rows": rows, "machine": mach}))


if __name__ == "__main__":
    main()
