"""All of the paper's experiments: dualarm's compiled RK4 against a plain solve_ivp.

The reference below is what a user would write with SciPy: the paper's closed-loop
equations as a numpy right-hand side, integrated with ``solve_ivp(method="DOP853",
rtol=1e-10, atol=1e-12)``, sampled every millisecond, metrics from the samples. It shares
no code with dualarm's integrators (only the scenario numbers and the metric definitions).

Both are timed side by side in this run (best of ``--repeat``), the metrics are compared
(relative 1e-4, with an absolute floor of 1e-8 for quantities that are themselves ~0, such
as final errors of 1e-9 or alpha minima of 1e-25), and the speed-up is printed. The one-scenario
kernel alone (``dualarm.core.loop.run``, as ``simulate_rk4`` calls it: samples every
``OUTPUT_DT``) is timed per step on the 17 point runs and the 4 pose runs (best of
``--repeat`` for each run; issue 6: the paper run must not get slower). The last line is
one JSON object with the figures.

End to end (issue 22): the wall time of the command ``dualarm paper --out <tmpdir>``, figures
included, run as a subprocess (``python -m dualarm.cli paper --out <tmpdir>``: interpreter
start, imports, the 21 runs, the five figures as PNG and SVG, metrics.json and table.md;
best of ``--e2e-repeat``, default 3, each into a fresh directory, after one untimed run that
loads the kernels and fonts), over the wall time of the plain SciPy computation of the same
metrics without figures (``reference_all()`` above, best of its runs in this process:
without an interpreter start or imports, which favours the SciPy side).
``paper_over_scipy`` in the JSON; the issue's target is at most 0.5. ``--e2e-repeat 0``
skips it.

The machine line (CPU model, vector width, cores) is printed first.

Run: ``python benchmarks/bench_paper.py``.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _machine  # benchmarks/ is on sys.path when this file is run as a script
import numpy as np
from scipy.integrate import solve_ivp

from dualarm.core import loop
from dualarm.core import types as T
from dualarm.experiments import paper
from dualarm.experiments import scenarios as S
from dualarm.metrics import alpha_metrics, channel_metrics
from dualarm.references import table as reference_table

# ------------------------------------------------------------------ the plain reference

SAMPLE = paper.DT  # sample the reference as finely as our step, for alpha min/max


FIXED = reference_table([])  # the reference table of a fixed goal


def qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def conj(q):
    return np.array([q[0], -q[1], -q[2], -q[3]])


def qpow(q, t):
    if q[0] < 0:
        q = -q
    n = np.linalg.norm(q[1:])
    if n < 1e-15:
        return np.array([1.0, 0, 0, 0])
    ang = 2 * math.atan2(n, q[0])
    return np.concatenate([[math.cos(t * ang / 2)], math.sin(t * ang / 2) * q[1:] / n])


DIRECT = False  # integrate the barrier's alpha directly (as printed) instead of its logit


def to_alpha(kind, x):
    """The barrier state is z = logit(alpha) unless DIRECT (docs/math.md#numerics)."""
    return 1 / (1 + np.exp(-x)) if kind == "barrier" and not DIRECT else x


def initial(kind, alpha0):
    return math.log(alpha0 / (1 - alpha0)) if kind == "barrier" and not DIRECT else alpha0


def law_rate(kind, x, c, use_abs, gamma=100.0, k=0.25):
    """Rate of the law state: alpha_dot of laws 1-4, or z_dot = gamma s for the barrier."""
    if kind in ("symmetric", "constant"):
        return 0.0
    alpha = to_alpha(kind, x)
    d = k + abs(c) if use_abs else k
    s = c - (alpha - 0.5) * d
    if kind == "asymmetric":
        return gamma * s
    return gamma * alpha * (1 - alpha) * s if DIRECT else gamma * s


def points_rhs(t, x, n, pd, kind, k):
    p1, p2, a = x[:n], x[n:2 * n], to_alpha(kind, x[2 * n])
    e = pd - 0.5 * (p1 + p2)
    vr = p1 - p2
    vad = e
    return np.concatenate([vad - (1 - a) * vr, vad + a * vr,
                           [law_rate(kind, x[2 * n], e @ vr, True, k=k)]])


def frames_rhs(t, x, pd, qd, kind):
    p1, p2 = x[:3], x[3:6]
    q1 = x[6:10] / np.linalg.norm(x[6:10])
    q2 = x[10:14] / np.linalg.norm(x[10:14])
    ap, aw = to_alpha(kind, x[14]), to_alpha(kind, x[15])
    qa = qmul(q1, qpow(qmul(conj(q1), q2), 0.5))
    qe = qmul(qd, conj(qa))
    if qe[0] < 0:
        qe = -qe
    e = pd - 0.5 * (p1 + p2)
    qr = qmul(q1, conj(q2))
    if qr[0] < 0:
        qr = -qr
    vr = np.concatenate([p1 - p2, qr[1:]])
    vad = np.concatenate([e, qe[1:]])
    lam = np.array([ap] * 3 + [aw] * 3)
    v1 = vad - (1 - lam) * vr
    v2 = vad + lam * vr
    dq1 = 0.5 * qmul(np.concatenate([[0.0], v1[3:]]), q1)
    dq2 = 0.5 * qmul(np.concatenate([[0.0], v2[3:]]), q2)
    return np.concatenate([v1[:3], v2[:3], dq1, dq2,
                           [law_rate(kind, x[14], e @ vr[:3], True),
                            law_rate(kind, x[15], qe[1:] @ vr[3:], False)]])


def reference_points(pb, kind, k):
    n = pb.dim
    t_eval = np.linspace(0, pb.duration, int(round(pb.duration / SAMPLE)) + 1)
    x0 = np.concatenate([pb.p1, pb.p2, [initial(kind, pb.law_p.alpha0)]])
    sol = solve_ivp(points_rhs, (0, pb.duration), x0, method="DOP853", rtol=1e-10, atol=1e-12,
                    t_eval=t_eval, args=(n, pb.p_d, kind, k))
    p1, p2, a = sol.y[:n].T, sol.y[n:2 * n].T, to_alpha(kind, sol.y[2 * n])
    err = np.linalg.norm(pb.p_d - 0.5 * (p1 + p2), axis=-1)
    return {**channel_metrics(sol.t, err), **alpha_metrics(a, "alpha_p")}


def reference_pose(pb, kind):
    t_eval = np.linspace(0, pb.duration, int(round(pb.duration / SAMPLE)) + 1)
    x0 = np.concatenate([pb.p1, pb.p2, pb.q1, pb.q2, [initial(kind, pb.law_p.alpha0),
                                                      initial(kind, pb.law_w.alpha0)]])
    sol = solve_ivp(frames_rhs, (0, pb.duration), x0, method="DOP853", rtol=1e-10,
                    atol=1e-12, t_eval=t_eval, args=(pb.p_d, pb.q_d, kind))
    ep, ew = [], []
    for x in sol.y.T:
        q1, q2 = x[6:10] / np.linalg.norm(x[6:10]), x[10:14] / np.linalg.norm(x[10:14])
        qa = qmul(q1, qpow(qmul(conj(q1), q2), 0.5))
        qe = qmul(pb.q_d, conj(qa))
        ep.append(np.linalg.norm(pb.p_d - 0.5 * (x[:3] + x[3:6])))
        ew.append(np.linalg.norm(qe[1:]))
    return {"position": channel_metrics(sol.t, ep), "orientation": channel_metrics(sol.t, ew),
            **alpha_metrics(to_alpha(kind, sol.y[14]), "alpha_p"),
            **alpha_metrics(to_alpha(kind, sol.y[15]), "alpha_w")}


def reference_all():
    out = {"one_d": {}, "damping": {"asymmetric": {}, "barrier": {}}, "planar": {}, "pose": {}}
    for name in ("symmetric", "asymmetric", "barrier"):
        out["one_d"][name] = reference_points(S.one_d(name), name, S.K)
    for name in ("asymmetric", "barrier"):
        for k in S.DAMPING_KS:
            out["damping"][name][str(k)] = reference_points(S.damping(name, k), name, k)
    for name in ("symmetric", "constant", "asymmetric", "barrier"):
        out["planar"][name] = reference_points(S.planar(name), name, S.K)
        out["pose"][name] = reference_pose(S.pose(name), name)
    return out


# --------------------------------------------------------------- the kernel per step


def kernel_ns_per_step(repeat):
    """``{"points": ns, "pose": ns}``: the one-scenario RK4 kernel's time a step, best of
    ``repeat`` for each of the paper's runs (total time / total steps per plant)."""
    every = int(round(paper.OUTPUT_DT / paper.DT))
    runs = []
    for items in S.all_problems().values():
        for pb in items.values():
            for p in pb.values() if isinstance(pb, dict) else [pb]:
                steps = int(round(p.duration / paper.DT))
                runs.append((p.plant, p.record(), np.ascontiguousarray(p.initial_vector()),
                             steps, np.zeros(steps // every + 1, T.SAMPLE), np.zeros(1, T.METRICS)))
    best = [math.inf] * len(runs)
    for _ in range(repeat):
        for i, (_, rec, x0, steps, traj, met) in enumerate(runs):
            t0 = time.perf_counter()
            loop.run(rec, FIXED, x0, paper.DT, steps, every, T.RK4, traj, met[0])
            best[i] = min(best[i], time.perf_counter() - t0)
    out = {}
    for plant, key in (("points", "points"), ("frames", "pose")):
        idx = [i for i, r in enumerate(runs) if r[0] == plant]
        out[key] = sum(best[i] for i in idx) / sum(runs[i][3] for i in idx) * 1e9
    return out


# ------------------------------------------------------------------------ end to end

#: Issue 22's target: ``dualarm paper`` (figures included) over the plain SciPy computation.
TARGET_PAPER_OVER_SCIPY = 0.5


def paper_command(repeat):
    """``(best wall s, every wall s, the command's own "in X s" of the best run)`` of
    ``python -m dualarm.cli paper --out <fresh dir>``, after one untimed run."""
    walls, inner = [], []
    with tempfile.TemporaryDirectory(prefix="bench_paper_") as d:
        for i in range(repeat + 1):
            out = Path(d) / f"run{i}"
            cmd = [sys.executable, "-m", "dualarm.cli", "paper", "--out", str(out)]
            t0 = time.perf_counter()
            done = subprocess.run(cmd, capture_output=True, text=True, check=False)
            wall = time.perf_counter() - t0
            if done.returncode != 0:
                raise RuntimeError(f"dualarm paper failed ({done.returncode}):\n"
                                   f"{done.stdout}\n{done.stderr}")
            figures = sorted(p.name for p in out.iterdir())
            if not any(f.endswith(".png") for f in figures):
                raise RuntimeError(f"dualarm paper wrote no figures: {figures}")
            m = re.findall(r" in ([0-9.]+) s", " ".join(done.stdout.split()))
            if i:  # the first run is the warm-up
                walls.append(wall)
                inner.append(float(m[-1]) if m else math.nan)
    k = int(np.argmin(walls))
    return walls[k], walls, inner[k]


# ------------------------------------------------------------------------- comparison


def leaves(a, b, path=()):
    if isinstance(a, dict):
        for key in a:
            yield from leaves(a[key], b[key], path + (key,))
    else:
        yield "/".join(path), a, b


def agree(a, b, rel=1e-4, floor=1e-8):
    if a is None or b is None:
        return a is None and b is None
    return abs(a - b) <= rel * max(abs(a), abs(b)) + floor


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--e2e-repeat", type=int, default=3,
                    help="timed runs of `dualarm paper` (the best counts; 0: skip)")
    args = ap.parse_args()
    mach = _machine.machine()
    print(_machine.line(mach), flush=True)

    paper.run_all()  # load the compiled kernels (cached on disk after the first run)
    ours_t, ref_t = math.inf, math.inf
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        ours = paper.metrics_of(paper.run_all())
        ours_t = min(ours_t, time.perf_counter() - t0)
    kernel = kernel_ns_per_step(args.repeat)
    for _ in range(max(1, args.repeat - 1)):
        t0 = time.perf_counter()
        ref = reference_all()
        ref_t = min(ref_t, time.perf_counter() - t0)

    # the printed form of the barrier (alpha integrated directly) under the same solver
    global DIRECT
    DIRECT = True
    direct = reference_points(S.one_d("barrier"), "barrier", S.K)
    DIRECT = False
    direct_ok = 0.0 <= direct["alpha_p_min"] and direct["alpha_p_max"] <= 1.0
    print(f"barrier law 2 with alpha integrated directly (1-D case): alpha in "
          f"[{direct['alpha_p_min']:.3g}, {direct['alpha_p_max']:.3g}] -> "
          f"{'stays in [0, 1]' if direct_ok else 'LEAVES [0, 1]'}; dualarm and the "
          "reference integrate logit(alpha)")

    worst_rel, bad = 0.0, []
    for path, a, b in leaves(ours, ref):
        if not agree(a, b):
            bad.append((path, a, b))
        elif a is not None and b is not None and max(abs(a), abs(b)) > 1e-4:
            worst_rel = max(worst_rel, abs(a - b) / max(abs(a), abs(b)))
    for path, a, b in bad:
        print(f"DISAGREE {path}: ours {a} reference {b}")
    speedup = ref_t / ours_t
    print(f"21 runs of the paper: dualarm rk4 {ours_t:.3f} s, solve_ivp DOP853 {ref_t:.3f} s,"
          f" speed-up {speedup:.1f}x; metrics agree: {not bad} (worst relative difference "
          f"{worst_rel:.2e})")
    print(f"one-scenario RK4 kernel: {kernel['points']:.0f} ns a step (17 point runs), "
          f"{kernel['pose']:.0f} ns a step (4 pose runs)")
    e2e = None
    if args.e2e_repeat > 0:
        wall, walls, inner = paper_command(args.e2e_repeat)
        ratio = wall / ref_t
        e2e = {"paper_command_s": round(wall, 4),
               "paper_command_s_all": [round(w, 4) for w in walls],
               "paper_command_inner_s": inner, "paper_over_scipy": round(ratio, 4),
               "target_paper_over_scipy_met": ratio <= TARGET_PAPER_OVER_SCIPY}
        print(f"end to end: `dualarm paper` (figures included, a subprocess) {wall:.2f} s "
              f"(runs: {', '.join(f'{w:.2f}' for w in walls)} s; the command's own count "
              f"{inner:.2f} s) over the plain solve_ivp computation {ref_t:.2f} s = "
              f"{ratio:.3f}; target <= {TARGET_PAPER_OVER_SCIPY:g}: "
              f"{'met' if ratio <= TARGET_PAPER_OVER_SCIPY else 'NOT met'}")
    print(json.dumps({"benchmark": "paper", "ours_s": round(ours_t, 4),
                      "kernel_points_ns_per_step": round(kernel["points"], 1),
                      "kernel_pose_ns_per_step": round(kernel["pose"], 1),
                      "reference_s": round(ref_t, 4), "speedup": round(speedup, 2),
                      "metrics_agree": not bad, "worst_relative_difference": worst_rel,
                      "disagreements": len(bad),
                      "direct_alpha_barrier_stays_in_0_1": direct_ok,
                      "machine": _machine.text(mach),
                      "python": mach["python"],
                      **(e2e or {"paper_over_scipy": None}),
                      "machine_info": mach}))


if __name__ == "__main__":
    main()
