"""Faults in the kinematic robot loop: behaviour and measured outcome, one row per fault.

The default two-Panda model, law 1 + law 3, the relative task holding 0.9 of the home tool
offset and the absolute frame displaced by (0.08, 0.05, -0.06) m (the controller of
``benchmarks/bench_tick.py``), 500 Hz, ``T`` s (default 10). Each fault of
:mod:`dualarm.control.faults` is active in ``[1, 3)`` s; the loop runs through
:func:`dualarm.control.faults.run_guarded` with the default :class:`Guard` (margin 1 mm rad,
jitter allowance 50 %). Columns:

* ``ticks``: ticks with the fault active; ``guard``: the guard's actions over the run;
  ``qp<0``: ticks whose QP failed (zero-velocity fallback); ``plant``: ticks on which the
  drives applied something else than the guarded command (saturation, stuck joint);
* ``viol``: the largest violation of the joint limits by the TRUE joints (rad; 0 = never);
* ``|qd|/vmax``: the largest applied joint speed over its limit;
* ``e_p@3s``: the absolute position error at the last controller tick before the fault
  clears (m);
* ``recover``: seconds after the fault clears until ``|e_p| <= 2 max(base |e_p|, 1 mm)`` and
  ``|eps_e| <= 2 max(base |eps_e|, 1e-3)`` hold for the rest of the run ("no" if never);
* ``e_p@T``: the final error (m) against the fault-free run's.

Extra rows: the huge relative velocity without the guard's alpha bound, the 2 s excursion
towards the unreachable target without the null-space posture task
(``IKConfig(null_posture_weight=0)``: it ends in a local minimum at a joint limit), every
fault in one run (each in its own window), and what the guard's margin is for: joint
limits shrunk to a box of +-0.02 rad around home (the arms press against them at once)
with encoder noise and jitter over the whole run, with the default guard and with
``Guard(margin=0, jitter=0)``
(recovery there is against the fault-free run in the same box).

Run: PYTHONPATH=src .venv/bin/python benchmarks/bench_faults.py [--duration 10]. The last line
printed is a JSON object with every figure.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import _machine  # benchmarks/ is on sys.path when this file is run as a script
import bench_tick  # benchmarks/ is on sys.path when this file is run as a script
import numpy as np

from dualarm.control import faults as F
from dualarm.control.config import IKConfig, make_limits
from dualarm.robot.model import load_default

RATE = 500.0
START, STOP = 1.0, 3.0


def make_controller(dm):  # type: ignore[no-untyped-def]
    """The controller of bench_tick.py (relative target 0.9 x the home offset), kr = 2/s."""
    return bench_tick.make_controller(dm, scale=0.9, kr=2.0)


def faults_table() -> dict[str, list[F.Fault]]:
    """The faults, each active in [START, STOP)."""
    w = {"start": START, "stop": STOP}
    return {
        "velocity saturation (2 % of v_max)": [F.VelocitySaturation(**w, fraction=0.02)],
        "stuck joint (arm 1, joint 2)": [F.StuckJoint(**w, joint=1)],
        "encoder noise (+-0.5 mrad)": [F.EncoderNoise(**w, amplitude=5e-4)],
        "dropped ticks (every 2nd)": [F.DroppedTicks(**w, every=2)],
        "time-step jitter (+-30 %)": [F.TimeJitter(**w, fraction=0.3)],
        "QP infeasible (hard rel., v_max 1e-4)": [F.InfeasibleQP(**w)],
        "target out of reach (+2 m x, 0.5 s)": [F.UnreachableTarget(START, START + 0.5)],
        "target out of reach (+2 m x, 2 s)": [F.UnreachableTarget(**w)],
        "NaN from the model (joint 0)": [F.ModelNaN(**w, joint=0)],
        "relative model returns 1e300": [F.HugeRelative(**w)],
        "all of them, staggered": [
            F.VelocitySaturation(1.0, 1.5, fraction=0.02), F.StuckJoint(1.5, 2.0, joint=1),
            F.EncoderNoise(1.0, 3.0, amplitude=5e-4), F.DroppedTicks(2.0, 2.5, every=2),
            F.TimeJitter(1.0, 3.0, fraction=0.3), F.InfeasibleQP(2.5, 2.7),
            F.UnreachableTarget(2.7, 2.85), F.HugeRelative(2.85, 2.9), F.ModelNaN(2.9, 3.0)],
    }


def recovery(rec: F.GuardedRecord, base: F.GuardedRecord) -> float:
    """Seconds after STOP until both errors stay within 2x the fault-free run's (inf if never)."""
    ok = (rec.error_p <= 2.0 * np.maximum(base.error_p, 1e-3)) \
        & (rec.error_w <= 2.0 * np.maximum(base.error_w, 1e-3))
    after = rec.t >= STOP
    idx = np.flatnonzero(after)
    bad = idx[~ok[idx]]
    if bad.size == 0:
        return 0.0
    last = int(bad[-1])
    return float(rec.t[last + 1] - STOP) if last + 1 < rec.t.size else float("inf")


def row(name: str, rec: F.GuardedRecord, base: F.GuardedRecord, v_max: np.ndarray,
        seconds: float) -> dict[str, object]:
    """The measured outcome of one run."""
    before = np.flatnonzero((rec.t < STOP) & np.isfinite(rec.error_p))
    k3 = int(before[-1])  # the last tick before the fault clears that ran the controller
    guard = {g: rec.count(b) for g, b in F.GUARD_BITS.items() if rec.count(b)}
    return {
        "fault": name, "ticks": int(np.count_nonzero(rec.fault)), "guard": guard,
        "qp_failed": int(np.count_nonzero(rec.status < 0)),
        "plant_changed": int(np.count_nonzero(np.any(rec.applied != rec.qdot, axis=1))),
        "violation": float(rec.limit_violation.max()),
        "speed_ratio": float(np.max(np.abs(rec.applied) / v_max)),
        "e_p_at_stop": float(rec.error_p[k3]), "base_e_p_at_stop": float(base.error_p[k3]),
        "recovery_s": recovery(rec, base),
        "e_p_final": float(rec.error_p[-1]), "base_e_p_final": float(base.error_p[-1]),
        "e_w_final": float(rec.error_w[-1]), "base_e_w_final": float(base.error_w[-1]),
        "finite": bool(np.all(np.isfinite(rec.q)) and np.all(np.isfinite(rec.applied))),
        "seconds": seconds,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated time T (s)")
    a = ap.parse_args()
    mach = _machine.machine()
    print(_machine.line(mach), flush=True)
    dm = load_default()
    ctrl = make_controller(dm)
    v_max = np.asarray(dm.v_max, dtype=float)
    t0 = time.perf_counter()
    base = F.run_guarded(dm, ctrl, [], rate_hz=RATE, duration=a.duration)
    rows = [row("none (fault-free)", base, base, v_max, time.perf_counter() - t0)]
    for name, fl in faults_table().items():
        t = time.perf_counter()
        rec = F.run_guarded(dm, ctrl, fl, rate_hz=RATE, duration=a.duration)
        rows.append(row(name, rec, base, v_max, time.perf_counter() - t))
    # what the guard's margin is for: joint box of +-0.02 rad around home (the arms press
    # against it at once), encoder noise and jitter over the whole run
    qh = np.asarray(dm.q_home, dtype=float)
    tight = make_limits(qh - 0.02, qh + 0.02, v_max)
    noisy = [F.EncoderNoise(0.0, a.duration, amplitude=5e-4),
             F.TimeJitter(0.0, a.duration, fraction=0.3)]
    t = time.perf_counter()
    rec = F.run_guarded(dm, ctrl, [F.HugeRelative(START, STOP)], rate_hz=RATE,
                        duration=a.duration, guard=F.Guard(alpha_bound=1e308))
    rows.append(row("  same, Guard(alpha_bound=1e308)", rec, base, v_max,
                    time.perf_counter() - t))
    t = time.perf_counter()
    bare = dataclasses.replace(ctrl, ik=IKConfig(null_posture_weight=0.0))
    rec = F.run_guarded(dm, bare, [F.UnreachableTarget(**{"start": START, "stop": STOP})],
                        rate_hz=RATE, duration=a.duration)
    rows.append(row("out of reach 2 s, null_posture_weight=0", rec, base, v_max,
                    time.perf_counter() - t))
    for name, g in (("+-0.02 rad box, noise + jitter, Guard()", F.Guard()),
                    ("  same, Guard(margin=0, jitter=0)", F.Guard(margin=0.0, jitter=0.0))):
        t = time.perf_counter()
        b = F.run_guarded(dm, ctrl, [], rate_hz=RATE, duration=a.duration, limits=tight)
        rec = F.run_guarded(dm, ctrl, noisy, rate_hz=RATE, duration=a.duration,
                            limits=tight, guard=g)
        rows.append(row(name, rec, b, v_max, time.perf_counter() - t))
    print(f"{'fault':<42}{'ticks':>6}{'qp<0':>6}{'plant':>6}{'viol':>10}{'|qd|/vmax':>10}"
          f"{'e_p@3s':>9}{'recover':>9}{'e_p@T':>10}  guard actions")
    for r in rows:
        rs = r["recovery_s"]
        rec_s = "no" if rs == float("inf") else f"{rs:.2f}s"  # type: ignore[operator]
        print(f"{r['fault']:<42}{r['ticks']:>6}{r['qp_failed']:>6}{r['plant_changed']:>6}"
              f"{r['violation']:>10.2e}{r['speed_ratio']:>10.3f}{r['e_p_at_stop']:>9.4f}"
              f"{rec_s:>9}{r['e_p_final']:>10.2e}  {r['guard']}")
    print(f"(fault-free e_p at 3 s {rows[0]['e_p_at_stop']:.4f} m, at T "
          f"{rows[0]['e_p_final']:.2e} m; {RATE:g} Hz, T = {a.duration:g} s, "
          f"{time.perf_counter() - t0:.1f} s)")
    print(json.dumps({"rate_hz": RATE, "duration": a.duration, "window": [START, STOP],
                      "rows": rows, "machine": mach}))


if __name__ == "__main__":
    main()
