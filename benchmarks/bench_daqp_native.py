"""DAQP's C solver called directly (dualarm.control.daqp_native) against ``daqp.solve``.

Two ticks whose QP DAQP solves at (nearly) every tick, each run twice side by side in one
process: with the direct call (the default where the installed DAQP version is verified)
and with it removed (``Assembler._native_w`` / ``._native`` set to ``None``: the Python
path over ``daqp.solve``, what runs elsewhere). Both give the same commands to the bit
(``tests/test_cascade.py``); this script checks that too, on every tick it times.

* ``weighted_slow``: the default weighted tick of ``bench_tick.py``'s controller with the
  joint speed limited to 0.05 rad/s, so that the unconstrained minimiser leaves the box and
  DAQP solves the assembled QP;
* ``hierarchy_collision``: ``IKConfig(hierarchical=True, collision=True)`` in
  ``bench_tick.py``'s ``close`` scenario (10.8 active collision rows on average).

    python benchmarks/bench_daqp_native.py [--ticks 3000] [--repeats 3]

Medians of ``ControlTick.step`` (us), best of ``--repeats`` interleaved runs. The machine
line comes first; the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import _machine  # benchmarks/ is on sys.path when this file is run as a script
import numpy as np
from bench_tick import SCENARIOS, make_controller

from dualarm.control import ControlTick
from dualarm.control import daqp_native as dn
from dualarm.control.config import IKConfig
from dualarm.control.limits import JointPositionLimit, JointVelocityLimit
from dualarm.robot.model import load_default


def _tick(dm, variant: str, direct: bool) -> ControlTick:  # type: ignore[no-untyped-def]
    if variant == "weighted_slow":
        ctrl = make_controller(dm, IKConfig(), SCENARIOS["far"])
        ctrl = dataclasses.replace(ctrl, limits=(
            JointPositionLimit(), JointVelocityLimit(v_max=(0.05,) * dm.n_joints)))
    else:
        ctrl = make_controller(dm, IKConfig(hierarchical=True, collision=True),
                               SCENARIOS["close"])
    tick = ControlTick(dm, ctrl, 0.002)
    if not direct:
        tick.qp._native = None
        tick.qp._native_w = None
    return tick


def _timed(tick: ControlTick, ticks: int) -> tuple[np.ndarray, list]:
    s = tick.initial_state()
    for _ in range(200):
        s, _ = tick.step(s)
    s = tick.initial_state()
    ts = np.empty(ticks)
    qdots = []
    pc = time.perf_counter
    for k in range(ticks):
        t0 = pc()
        s, info = tick.step(s)
        ts[k] = pc() - t0
        qdots.append(info.qdot)
    return ts, qdots


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    mach = _machine.machine()
    print(_machine.line(mach), flush=True)
    if not dn.quadprog():
        print("DAQP's C solver is not called here (another DAQP version, or "
              "DUALARM_NATIVE_DAQP=0): nothing to compare")
        print(json.dumps({"available": False, "machine": mach}))
        return
    dm = load_default()
    variants = ("weighted_slow", "hierarchy_collision")
    ticks = {(v, d): _tick(dm, v, d) for v in variants for d in (True, False)}
    best: dict[tuple[str, bool], float] = {}
    same = True
    daqp_share = {}
    for _ in range(args.repeats):
        for v in variants:
            runs = {}
            for d in (True, False):
                ts, qdots = _timed(ticks[(v, d)], args.ticks)
                runs[d] = qdots
                med = float(np.median(ts) * 1e6)
                best[(v, d)] = min(best.get((v, d), np.inf), med)
            same &= all(np.array_equal(a, b) for a, b in zip(runs[True], runs[False],
                                                             strict=True))
    for v in variants:
        tick = ticks[(v, True)]
        s = tick.initial_state()
        n = 0
        for _ in range(args.ticks):
            s, info = tick.step(s)
            n += info.n_at_bound > 0 or info.n_rows > 0
        daqp_share[v] = n / args.ticks
    print(f"{args.ticks} ticks at 500 Hz, best median of {args.repeats} interleaved runs:")
    out: dict[str, object] = {}
    for v in variants:
        d, w = best[(v, True)], best[(v, False)]
        print(f"  {v:20s} direct call {d:7.1f} us   daqp.solve {w:7.1f} us   "
              f"ratio {d / w:.2f}   (ticks with a joint at a bound or collision rows in "
              f"the QP: {daqp_share[v]:.0%})")
        out[v] = {"direct_us": round(d, 2), "wrapper_us": round(w, 2),
                  "ratio": round(d / w, 4), "active_share": round(daqp_share[v], 3)}
    print(f"  the same commands to the bit on every timed tick: {same}")
    print(json.dumps({"available": True, **out, "identical": same, "ticks": args.ticks,
                      "machine": mach}))


if __name__ == "__main__":
    main()
