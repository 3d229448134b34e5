"""Largest control period at which each cooperation law stays safe under zero-order hold.

For each law the package ships (``symmetric``, ``constant`` (alpha = 1, master-slave),
``compensated`` (constant 0.8 with the command compensating the split), ``law1``..``law4``)
and each scenario it applies to, the digital controller (``simulate_batch(...,
"discrete", rate_hz=1/h)``: commands held over the tick, plant advanced exactly, law by its
discrete step) is run for ``T`` s at period ``h`` and called *safe* at ``h`` when

* it did not diverge and every sample is finite;
* ``V`` is non-increasing up to round-off: ``max_k V(k+1) - V(k) <= 1e-12 max(1, V(0))``;
* ``alpha`` is bounded: in ``(0, 1]`` for a barrier law (``alpha = sigmoid(z)``), within
  ``|alpha - 1/2| <= max(|alpha0 - 1/2|, 1) + 1e-12`` for law 1 (the exact step keeps
  ``alpha - 1/2`` a convex combination of its previous value and ``c / (k + |c|)``), and
  ``|alpha - 1/2| <= max(|alpha0 - 1/2|, max(Kr) / k)`` for law 3 (the same with
  ``c / k``, ``|c_w| = |eps_e . w_rd| <= max(Kr)``; finite only if ``k = 0``).

The period is scanned on a log grid from ``1e-4`` s to ``2`` s (factor ``2^(1/4)``); the
largest safe period is the bisection (20 halvings of the log interval) between the last safe
grid period below the first unsafe one and that first unsafe one. ``h_max`` is therefore "safe
at every grid period up to ``h_max``". ``non-monotone`` flags a scenario that is safe again at
some grid period above the first failure (so the threshold is not a clean one).

Scenarios: the paper's (1-D, planar, dual-arm pose; ``docs/math.md#experiments``; translation laws
on all three, rotation laws on the pose with a symmetric translation law) and ``--random``
random frames problems per law (seeded): random positions in ``[-1, 1]^3``, targets, unit
quaternions, ``alpha0`` in ``[0.1, 0.9]``, first with the paper's gains (``gamma = 100,
k = 0.25, Kp = Kw = Kr = 1``), then with random gains (``gamma`` log-uniform in ``[1, 1000]``,
``k`` in ``[0, 2]``, ``Kp, Kw, Kr`` in ``[0.2, 5]`` scalars); the table gives the minimum over
the random problems and the failing criterion of the worst one. The three ZOH
counterexamples of ``tests/test_paths.py`` (law 1 with ``alpha0 = 0.25`` and gains other than
the paper's) are a group of their own. Columns ``@100Hz`` and ``@1kHz``: how many problems
of the group are safe at every grid period up to 10 ms and 1 ms. Every figure is given for
both law steps, side by side: ``safe`` (the default ``discrete`` integrator, the V-safe step
of ``docs/math.md#v-safe``) and ``frozen`` (the former step, ``discrete-frozen``).

Run: PYTHONPATH=src .venv/bin/python benchmarks/bench_discrete.py [--random 20] [--seed 7]
[--duration 10]. The last line printed is a JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import _machine  # benchmarks/ is on sys.path when this file is run as a script
import numpy as np

from dualarm import laws as L
from dualarm.experiments import scenarios as S
from dualarm.relative import RelativeFeedback
from dualarm.sim import TaskSpaceProblem, simulate_batch

GRID = 1e-4 * 2.0 ** (np.arange(0, 60) / 4.0)
GRID = GRID[GRID <= 2.0]
V_TOL = 1e-12


@dataclass(frozen=True)
class Case:
    law: str
    scenario: str
    build: Callable[[float], TaskSpaceProblem]  # duration -> problem


def _law(name: str, gamma: float = 100.0, k: float = 0.25,
         alpha0: float = 0.5) -> L.CooperationLaw:
    return {"symmetric": lambda: L.symmetric(), "constant": lambda: L.constant(1.0),
            "compensated": lambda: L.constant(0.8), "law1": lambda: L.law1(gamma, k, alpha0),
            "law2": lambda: L.law2(gamma, k, alpha0), "law3": lambda: L.law3(gamma, k, alpha0),
            "law4": lambda: L.law4(gamma, k, alpha0)}[name]()


ROTATION = ("law3", "law4")
LAWS = ("symmetric", "constant", "compensated", "law1", "law2", "law3", "law4")


def paper_cases() -> list[Case]:
    """The paper's scenarios for every law."""
    out: list[Case] = []
    for name in LAWS:
        comp = name == "compensated"
        if name not in ROTATION:
            for sc, p1, p2, pd in (("1-D", [0.0], [1.0], [3.0]),
                                   ("planar", [0.0, 0.0], [1.0, 0.0], [-0.1, 0.1])):
                out.append(Case(name, sc, lambda T, p1=p1, p2=p2, pd=pd, name=name, comp=comp:
                                TaskSpaceProblem("points", p1, p2, pd, law_p=_law(name),
                                                 relative=RelativeFeedback(1.0), duration=T,
                                                 compensate_p=comp)))
        lp = _law("symmetric") if name in ROTATION else _law(name)
        lw = _law(name) if name in ROTATION or name in ("constant", "compensated",
                                                          "symmetric") else _law("symmetric")
        if name == "compensated":
            lw = L.constant(0.2)
        out.append(Case(name, "pose", lambda T, lp=lp, lw=lw, comp=comp: TaskSpaceProblem(
            "frames", [1.0, 0.0, -0.2], [0.0, 0.2, 0.25], [0.0, 0.0, 0.0], law_p=lp, law_w=lw,
            relative=RelativeFeedback(1.0), q1=S.POSE_Q1, q2=S.POSE_Q2, q_d=S.POSE_QD,
            duration=T, compensate_p=comp, compensate_w=comp)))
    return out


def _unit(rng: np.random.Generator) -> list[float]:
    q = rng.normal(size=4)
    return list(q / np.linalg.norm(q))


def random_cases(n: int, seed: int, random_gains: bool) -> list[Case]:
    """``n`` random frames problems per law (see the module docstring)."""
    rng = np.random.default_rng(seed + (1000 if random_gains else 0))
    out: list[Case] = []
    tag = "random gains" if random_gains else "random, paper gains"
    for name in LAWS:
        for _ in range(n):
            p1, p2, pd = (list(rng.uniform(-1, 1, 3)) for _ in range(3))
            q1, q2, qd = _unit(rng), _unit(rng), _unit(rng)
            a0 = float(rng.uniform(0.1, 0.9))
            if random_gains:
                gamma = float(10 ** rng.uniform(0, 3))
                k = float(rng.uniform(0, 2))
                kp, kw, kr = (float(rng.uniform(0.2, 5)) for _ in range(3))
            else:
                gamma, k, kp, kw, kr = 100.0, 0.25, 1.0, 1.0, 1.0
            law = _law(name, gamma, k, a0)
            if name in ("constant", "compensated"):
                law = L.constant(a0)
            sym = L.symmetric()
            lp, lw = (sym, law) if name in ROTATION else (law, law if name in (
                "symmetric", "constant", "compensated") else sym)
            comp = name == "compensated"
            out.append(Case(name, tag, lambda T, p1=p1, p2=p2, pd=pd, q1=q1, q2=q2, qd=qd,
                            lp=lp, lw=lw, kp=kp, kw=kw, kr=kr, comp=comp: TaskSpaceProblem(
                                "frames", p1, p2, pd, law_p=lp, law_w=lw,
                                relative=RelativeFeedback(kr), kp=kp, kw=kw, q1=q1, q2=q2,
                                q_d=qd, duration=T, compensate_p=comp, compensate_w=comp)))
    return out


def counterexample_cases() -> list[Case]:
    """The ZOH counterexamples of ``tests/test_paths.py`` (law 1 with gains not the paper's)."""
    def one(p1: list[float], p2: list[float], pd: list[float], law: L.CooperationLaw,
            kr: float | tuple[float, ...], offset: tuple[float, ...] | None = None,
            ) -> Callable[[float], TaskSpaceProblem]:
        return lambda T: TaskSpaceProblem("points", p1, p2, pd, law_p=law, duration=T,
                                          relative=RelativeFeedback(kr, offset))
    tag = "test_paths counterex."
    return [Case("law1", tag, one([0.0], [1.0], [0.0], L.law1(100.0, 0.25, 0.25), 2.0)),
            Case("law1", tag, one([0.0, 1.0], [0.0, -1.0], [0.0, 0.0], L.law1(34.0, 1.0, 0.25),
                                  (1.0, 3.0))),
            Case("law1", tag, one([0.0], [0.0], [0.0], L.law1(1.0, 0.0, 0.25), 1.0, (0.5,)))]


STEPS = {"safe": "discrete", "frozen": "discrete-frozen"}


def verdict(pb: TaskSpaceProblem, h: float, integrator: str = "discrete") -> str:
    """``""`` if the digital controller at period ``h`` is safe on ``pb``, else the reason."""
    r = simulate_batch([pb], integrator, rate_hz=1.0 / h, trajectories=True, errors="flag")[0]
    tr = r.trajectory
    if r.diverged or tr is None or not np.all(np.isfinite(tr.V)):
        return "diverged"
    v0 = float(tr.V[0])
    if r.V_max_increase > V_TOL * max(1.0, v0):
        return "V increases"
    for law, a in ((pb.law_p, tr.alpha_p), (pb.law_w, tr.alpha_w)):
        if a is None or not law.adaptive:
            continue
        if law.kind == "barrier":
            ok = bool(np.all((a > 0.0) & (a <= 1.0)))
        elif law.use_abs:
            ok = bool(np.all(np.abs(a - 0.5) <= max(abs(law.alpha0 - 0.5), 1.0) + 1e-12))
        elif law.k > 0.0:  # law 3: |c_w| <= |eps_e| |w_rd| <= max(Kr) (|eps_r| <= 1)
            kr = float(np.max(np.atleast_1d(np.asarray(pb.relative.kr, dtype=float))))
            bound = max(abs(law.alpha0 - 0.5), kr / law.k) + 1e-12
            ok = bool(np.all(np.abs(a - 0.5) <= bound))
        else:  # law 3 with k = 0: alpha moves by gamma c dt, no a-priori bound
            ok = bool(np.all(np.isfinite(a)))
        if not ok:
            return "alpha unbounded"
    return ""


def largest_period(case: Case, duration: float, integrator: str = "discrete"
                   ) -> dict[str, object]:
    """Scan :data:`GRID`, then bisect between the last safe and the first unsafe period."""
    results = []
    for h in GRID:
        results.append(verdict(case.build(max(duration, 20.0 * h)), float(h), integrator))
    bad = [i for i, r in enumerate(results) if r]
    if not bad:
        return {"h_max": float(GRID[-1]), "reason": f"safe up to {GRID[-1]:.3g} s (grid end)",
                "non_monotone": False}
    i = bad[0]
    if i == 0:
        return {"h_max": 0.0, "reason": results[0] + f" already at {GRID[0]:.0e} s",
                "non_monotone": False}
    lo, hi = math.log(GRID[i - 1]), math.log(GRID[i])
    reason = results[i]
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        r = verdict(case.build(max(duration, 20.0 * math.exp(mid))), math.exp(mid), integrator)
        if r:
            hi, reason = mid, r
        else:
            lo = mid
    return {"h_max": math.exp(lo), "reason": reason,
            "non_monotone": any(not r for r in results[i:])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--random", type=int, default=20, help="random problems per law and set")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--duration", type=float, default=10.0, help="horizon T (s)")
    a = ap.parse_args()
    mach = _machine.machine()
    print(_machine.line(mach), flush=True)
    t0 = time.perf_counter()
    rows: list[dict[str, object]] = []
    groups: dict[tuple[str, str], dict[str, list[dict[str, object]]]] = {}
    cases = paper_cases() + counterexample_cases() + random_cases(a.random, a.seed, False) \
        + random_cases(a.random, a.seed, True)
    for c in cases:
        g = groups.setdefault((c.law, c.scenario), {k: [] for k in STEPS})
        for step, integrator in STEPS.items():
            g[step].append(largest_period(c, a.duration, integrator))
    head = "".join(f"{'h_max ' + k:>13}{'@100Hz':>7}{'@1kHz':>6}" for k in STEPS)
    print(f"{'law':<12}{'scenario':<22}{'n':>3}{head}  first failure above h_max (worst "
          "problem, safe step)")
    for (law, sc), by_step in groups.items():
        row: dict[str, object] = {"law": law, "scenario": sc, "n": len(by_step["safe"])}
        cells = ""
        for step, rs in by_step.items():
            worst = min(rs, key=lambda r: float(r["h_max"]))  # type: ignore[arg-type]
            h = float(worst["h_max"])  # type: ignore[arg-type]
            nm = sum(bool(r["non_monotone"]) for r in rs)
            hs = [float(r["h_max"]) for r in rs]  # type: ignore[arg-type]
            ok100 = sum(x >= 1e-2 for x in hs)
            ok1k = sum(x >= 1e-3 for x in hs)
            cells += f"{h:>13.4g}{ok100:>7}{ok1k:>6}"
            row[step] = {"h_max": h, "reason": worst["reason"], "non_monotone": nm,
                         "safe_100Hz": ok100, "safe_1kHz": ok1k, "h_all": hs}
        safe = row["safe"]
        assert isinstance(safe, dict)
        note = str(safe["reason"]) + (f" [non-monotone in {safe['non_monotone']}]"
                                      if safe["non_monotone"] else "")
        print(f"{law:<12}{sc:<22}{row['n']:>3}{cells}  {note}")
        rows.append(row)
    print(f"({time.perf_counter() - t0:.1f} s; V tolerance {V_TOL:g} max(1, V0); grid "
          f"{GRID[0]:.0e}..{GRID[-1]:.3g} s)")
    print(json.dumps({"v_tol": V_TOL, "duration": a.duration, "seed": a.seed,
                      "random": a.random, "rows": rows, "machine": mach}))


if __name__ == "__main__":
    main()
