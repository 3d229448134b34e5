"""The tables and figures of docs/guide/study.md, from the study sweeps' results.parquet files.

Run the sweeps first (commands in docs/guide/study.md), then:

    python examples/study_report.py [--root out] [--figures out/study]

It looks for ROOT/study_taskspace, study_gamma_k, study_rate, study_robot,
study_robot_mink, study_robot_posture and study_robot_yumi (each the
--out of a `dualarm sweep`), falls back to out/examples/study_* (the small versions CI
runs), prints markdown tables and writes the figures. Missing sweeps are skipped.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def _load(d: Path) -> dict[str, np.ndarray] | None:
    import pyarrow.parquet as pq

    p = d / "results.parquet"
    if not p.exists():
        return None
    t = pq.read_table(p).to_pydict()
    return {k: np.asarray(v, dtype=object) for k, v in t.items()}


def _f(t: dict[str, np.ndarray], k: str) -> np.ndarray:
    return np.asarray(t[k], dtype=float)


def match(a: dict[str, np.ndarray], law_a: str, b: dict[str, np.ndarray], law_b: str,
          keys: list[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``law_a`` in ``a`` and of ``law_b`` in ``b``: the same task (and ``keys``)."""
    keys = keys or []
    idx = {}
    for i in np.flatnonzero(b["law"] == law_b):
        idx[(b["task_id"][i],) + tuple(b[k][i] for k in keys)] = i
    ia, ib = [], []
    for i in np.flatnonzero(a["law"] == law_a):
        j = idx.get((a["task_id"][i],) + tuple(a[k][i] for k in keys))
        if j is not None:
            ia.append(i)
            ib.append(j)
    return np.asarray(ia, dtype=int), np.asarray(ib, dtype=int)


def pairs(t: dict[str, np.ndarray], law: str, keys: list[str],
          ref: str = "symmetric") -> tuple[np.ndarray, np.ndarray]:
    """Row indices of ``law`` and of the ``ref`` run of the same task and other keys."""
    return match(t, law, t, ref, keys)


def headline(t: dict[str, np.ndarray], keys: list[str], title: str) -> list[str]:
    laws = [x for x in dict.fromkeys(t["law"].tolist()) if x != "symmetric"]
    lines = [f"**{title}** ({len(set(t['task_id'].tolist()))} tasks)", "",
             "| law | win IAE p | median IAE p ratio (5-95 %) | win IAE θ | median IAE θ ratio |"
             " settling p worse | alpha_p range | alpha outside [0, 1] |",
             "|---|---|---|---|---|---|---|---|"]
    for law in laws:
        a, b = pairs(t, law, keys)
        r = _f(t, "position_iae")[a] / _f(t, "position_iae")[b]
        rw = _f(t, "orientation_iae")[a] / _f(t, "orientation_iae")[b]
        sa, sb = _f(t, "position_settling")[a], _f(t, "position_settling")[b]
        worse = np.mean((sa > sb + 1e-9) | (np.isnan(sa) & ~np.isnan(sb)))
        lo = np.nanmin(_f(t, "alpha_p_min")[a])
        hi = np.nanmax(_f(t, "alpha_p_max")[a])
        out = np.mean((_f(t, "alpha_p_min")[a] < 0) | (_f(t, "alpha_p_max")[a] > 1)
                      | (_f(t, "alpha_w_min")[a] < 0) | (_f(t, "alpha_w_max")[a] > 1))
        okw = np.isfinite(rw)
        lines.append(
            f"| {law} | {np.mean(r < 1):.1%} | {np.median(r):.3f} ({np.percentile(r, 5):.2f}-"
            f"{np.percentile(r, 95):.2f}) | {np.mean(rw[okw] < 1) if okw.any() else np.nan:.1%} |"
            f" {np.median(rw[okw]) if okw.any() else np.nan:.3f} | {worse:.1%} | "
            f"[{lo:.2f}, {hi:.2f}] | {out:.1%} |")
    return lines


def by_coupling(t: dict[str, np.ndarray], keys: list[str]) -> list[str]:
    lines = ["| law | abs(c_p0) < 0.05 | 0.05-0.2 | 0.2-1 | >= 1 (m^2/s) |",
             "|---|---|---|---|---|"]
    for law in ("asymmetric", "barrier"):
        a, b = pairs(t, law, keys)
        if not a.size:
            continue
        r = _f(t, "position_iae")[a] / _f(t, "position_iae")[b]
        c = np.abs(_f(t, "c_p0")[b])
        cells = []
        for lo, hi in ((0, 0.05), (0.05, 0.2), (0.2, 1.0), (1.0, np.inf)):
            s = (c >= lo) & (c < hi)
            cells.append(f"{np.median(r[s]):.3f} (n={s.sum()})" if s.any() else "-")
        lines.append(f"| {law} | " + " | ".join(cells) + " |")
    return lines


def by_key(t: dict[str, np.ndarray], keys: list[str], show: list[str]) -> list[str]:
    lines = ["| law | " + " | ".join(show) + " | tasks | win IAE p | median IAE p ratio | "
             "V increased (share of runs) | refused |", "|---|" + "---|" * (len(show) + 5)]
    for law in ("asymmetric", "barrier"):
        a, b = pairs(t, law, keys)
        if not a.size:
            continue
        combos = sorted(set(tuple(t[k][i] for k in show) for i in a))
        for combo in combos:
            s = np.array([tuple(t[k][i] for k in show) == combo for i in a])
            r = _f(t, "position_iae")[a[s]] / _f(t, "position_iae")[b[s]]
            ok = np.isfinite(r)  # runs the integrator refused (RK4 step too large) are NaN
            vinc = np.mean(_f(t, "V_max_increase")[a[s]][ok] > 1e-12)
            lines.append(f"| {law} | " + " | ".join(str(x) for x in combo) +
                         f" | {s.sum()} | {np.mean(r[ok] < 1):.1%} | {np.median(r[ok]):.3f} | "
                         f"{vinc:.1%} | {int((~ok).sum())} |")
    return lines


def robot_table(t: dict[str, np.ndarray]) -> list[str]:
    lines = ["| law | tasks | win IAE p | median IAE p ratio | win IAE θ | median IAE θ ratio |"
             " runs with a joint limit hit | median ratio, limit hit / not | min clearance (mm) |",
             "|---|---|---|---|---|---|---|---|---|"]
    laws = [x for x in dict.fromkeys(t["law"].tolist()) if x != "symmetric"]
    for law in laws:
        a, b = pairs(t, law, [])
        r = _f(t, "position_iae")[a] / _f(t, "position_iae")[b]
        rw = _f(t, "orientation_iae")[a] / _f(t, "orientation_iae")[b]
        hit = np.asarray(t["limit_hit"][a], dtype=bool) | np.asarray(t["limit_hit"][b], dtype=bool)
        med_hit = f"{np.median(r[hit]):.3f}" if hit.any() else "-"
        med_free = f"{np.median(r[~hit]):.3f}" if (~hit).any() else "-"
        clear = 1000 * np.nanmin(_f(t, "clearance_min")[a])
        lines.append(f"| {law} | {a.size} | {np.mean(r < 1):.1%} | {np.median(r):.3f} | "
                     f"{np.mean(rw < 1):.1%} | {np.median(rw):.3f} | {np.mean(hit):.1%} | "
                     f"{med_hit} / {med_free} | {clear:.1f} |")
    return lines


def against_mink(t: dict[str, np.ndarray]) -> list[str]:
    """Each of our variants against the mink run of the same task (ratio < 1: ours better)."""
    if "mink" not in set(t["law"].tolist()):
        return []
    lines = ["| ours | tasks | lower IAE p than mink | median IAE p ratio to mink |"
             " lower IAE θ | median IAE θ ratio | reached: ours / mink |",
             "|---|---|---|---|---|---|---|"]
    for law in [x for x in dict.fromkeys(t["law"].tolist()) if x != "mink"]:
        a, b = pairs(t, law, [], ref="mink")
        if not a.size:
            continue
        r = _f(t, "position_iae")[a] / _f(t, "position_iae")[b]
        rw = _f(t, "orientation_iae")[a] / _f(t, "orientation_iae")[b]
        ra = np.mean(np.asarray(t["reached"][a], dtype=bool))
        rb = np.mean(np.asarray(t["reached"][b], dtype=bool))
        lines.append(f"| {law} | {a.size} | {np.mean(r < 1):.1%} | {np.median(r):.3f} | "
                     f"{np.mean(rw < 1):.1%} | {np.median(rw):.3f} | {ra:.1%} / {rb:.1%} |")
    return lines


#: Column prefixes of a robot task's sampled parameters (the [random] keys of the study files).
TASK_KEYS = ("duration", "goal.", "mating.", "start.")


def check_same_tasks(a: dict[str, np.ndarray], ia: np.ndarray, b: dict[str, np.ndarray],
                     ib: np.ndarray) -> None:
    """Rows ``ia`` of ``a`` and ``ib`` of ``b`` are the same tasks (every sampled parameter)."""
    cols = [k for k in a if k.startswith(TASK_KEYS) and k in b]
    if not cols:
        raise SystemExit("study_report: no task parameter columns to pair the sweeps by")
    for k in cols:
        if not np.array_equal(_f(a, k)[ia], _f(b, k)[ib]):
            raise SystemExit(f"study_report: the paired sweeps' tasks differ in {k!r}: "
                             "were they run with the same seed, chunk size and distributions?")


def posture_effect(off: dict[str, np.ndarray], on: dict[str, np.ndarray]) -> list[str]:
    """Each law's runs with the null-space posture task against the same law and task without."""
    lines = ["| law | tasks | median IAE p ratio, posture on / off | median IAE θ ratio |"
             " joint limit hit, off -> on | reached the goal, off -> on |",
             "|---|---|---|---|---|---|"]
    for law in [x for x in dict.fromkeys(on["law"].tolist()) if x in set(off["law"].tolist())]:
        runs_off = off["task_id"][off["law"] == law]
        if len(set(runs_off.tolist())) != runs_off.size:
            raise SystemExit(f"study_report: several {law} runs of one task without posture")
        ia, ib = match(on, law, off, law)
        if not ia.size:
            continue
        check_same_tasks(on, ia, off, ib)
        r = _f(on, "position_iae")[ia] / _f(off, "position_iae")[ib]
        rw = _f(on, "orientation_iae")[ia] / _f(off, "orientation_iae")[ib]
        hit_off = np.mean(np.asarray(off["limit_hit"][ib], dtype=bool))
        hit_on = np.mean(np.asarray(on["limit_hit"][ia], dtype=bool))
        reach_off = np.mean(np.asarray(off["reached"][ib], dtype=bool))
        reach_on = np.mean(np.asarray(on["reached"][ia], dtype=bool))
        lines.append(f"| {law} | {ia.size} | {np.median(r):.3f} ({np.percentile(r, 5):.3f}-"
                     f"{np.percentile(r, 95):.3f}) | {np.median(rw):.3f} | {hit_off:.1%} -> "
                     f"{hit_on:.1%} | {reach_off:.1%} -> {reach_on:.1%} |")
    return lines


def figure(t: dict[str, np.ndarray], keys: list[str], path: Path) -> None:
    """The sweep figure of ``dualarm sweep`` (IAE-ratio histogram, ratio against c_p0)."""
    import pyarrow as pa

    from dualarm import plots
    from dualarm.sweep.summary import build_figure

    fig = build_figure(pa.table({k: v.tolist() for k, v in t.items()}), ["law", *keys])
    if fig is not None:
        plots.save(fig, path.with_suffix(""), ("png",))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default="out")
    ap.add_argument("--figures", default="out/study")
    args = ap.parse_args()
    root = Path(args.root)
    figs = Path(args.figures)

    def find(name: str) -> dict[str, np.ndarray] | None:
        for d in (root / name, Path("out/examples") / name):
            t = _load(d)
            if t is not None:
                print(f"<!-- {name}: {d} -->")
                return t
        print(f"<!-- {name}: not found (run the sweep first) -->")
        return None

    t = find("study_taskspace")
    if t is not None:
        print("\n".join(headline(t, [], "Task space, 4 laws")))
        print()
        print("IAE p ratio to symmetric by the initial coupling (median):\n")
        print("\n".join(by_coupling(t, [])))
        figure(t, [], figs / "taskspace.png")
        print()
    t = find("study_gamma_k")
    if t is not None:
        print("\n".join(by_key(t, ["law.gamma", "law.k"], ["law.gamma", "law.k"])))
        print()
    t = find("study_rate")
    if t is not None:
        print("\n".join(by_key(t, ["integrator.rate_hz"], ["integrator.rate_hz"])))
        print()
    robot = {}
    for name in ("study_robot", "study_robot_mink", "study_robot_posture", "study_robot_yumi"):
        t = find(name)
        if t is not None:
            robot[name] = t
            print("\n".join(robot_table(t)))
            print()
            if "mink" in set(t["law"].tolist()):
                print("Against mink on the same tasks:\n")
                print("\n".join(against_mink(t)))
                print()
    if "study_robot" in robot and "study_robot_mink" in robot:
        # the mink file's tasks are the first 300 of study_robot (same seed and chunks)
        a, m = robot["study_robot"], robot["study_robot_mink"]
        ia, ib = match(a, "symmetric", m, "symmetric")
        check_same_tasks(a, ia, m, ib)
        ids = set(m["task_id"].tolist())
        keep = np.array([x in ids and law in ("asymmetric", "barrier")
                         for x, law in zip(a["task_id"], a["law"], strict=True)])
        mink_rows = m["law"] == "mink"
        cols = ("law", "task_id", "position_iae", "orientation_iae", "reached")
        both = {k: np.concatenate([m[k][mink_rows], a[k][keep]]) for k in cols}
        print("Laws 1 + 3 and 2 + 4 (study_robot) against mink on the same tasks:\n")
        print("\n".join(against_mink(both)))
        print()
    if "study_robot" in robot and "study_robot_posture" in robot:
        print("The same tasks with the null-space posture task (posture) against without:\n")
        print("\n".join(posture_effect(robot["study_robot"], robot["study_robot_posture"])))
        print()
    print(f"\nfigures in {figs}")


if __name__ == "__main__":
    main()
