"""Regenerate the paper's five figures, its metrics table and ``metrics.json``.

All runs use the compiled RK4 integrator (:func:`dualarm.sim.simulate_rk4`) at
``dt = 5e-4`` s; ``tests/test_paper.py`` checks that halving ``dt`` changes no metric by
more than 0.1 % and ``benchmarks/bench_paper.py`` that an independent DOP853 integration
(rtol 1e-10) agrees to 1e-4.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dualarm.experiments import scenarios as S
from dualarm.io import write_json, write_text
from dualarm.sim import Trajectory, simulate_rk4

DT = 5e-4
OUTPUT_DT = 1e-3


def run_all(dt: float = DT, output_dt: float = OUTPUT_DT) -> dict[str, Any]:
    """Every experiment's trajectory, keyed as ``metrics.json``."""
    out: dict[str, Any] = {}
    for group, items in S.all_problems().items():
        out[group] = {}
        for name, pb in items.items():
            if isinstance(pb, dict):
                out[group][name] = {k: simulate_rk4(p, dt, output_dt) for k, p in pb.items()}
            else:
                out[group][name] = simulate_rk4(pb, dt, output_dt)
    return out


def metrics_of(runs: dict[str, Any]) -> dict[str, Any]:
    """The nested metrics dictionary in the issue's exact form."""

    def walk(x: Any) -> Any:
        if isinstance(x, Trajectory):
            return x.metrics
        return {k: walk(v) for k, v in x.items()}

    return walk(runs)  # type: ignore[no-any-return]


def planar_components(tr: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Absolute error components along and across the line ``p1 - p2`` (m)."""
    e = np.asarray(S.planar("symmetric").p_d) - 0.5 * (tr.p1 + tr.p2)
    u = tr.p2 - tr.p1
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    perp = np.stack([-u[:, 1], u[:, 0]], -1)
    return np.sum(e * u, -1), np.sum(e * perp, -1)


_FIGURE_RUNS: dict[str, Any] = {}  # set before forking the figure workers


def _figure_jobs(runs: dict[str, Any]) -> list[tuple[str, str, Any, Any]]:
    """``(file stem, title, labelled runs, extra panels)`` for the five figures."""
    jobs: list[tuple[str, str, Any, Any]] = [
        ("fig_one_d", "1-D point pair (p1=0, p2=1, p_d=3, k=0.25)", runs["one_d"], None)]
    for law, title in (("asymmetric", "law 1 (asymmetric)"), ("barrier", "law 2 (barrier)")):
        labelled = {f"k = {k}": tr for k, tr in runs["damping"][law].items()}
        jobs.append((f"fig_damping_{law}", f"Damping k of {title}, 1-D case", labelled, None))
    comps = {n: planar_components(tr) for n, tr in runs["planar"].items()}
    extra = {
        "along": ("p_d − p_a along p_2 − p_1 (m)", {n: c[0] for n, c in comps.items()}),
        "across": ("p_d − p_a across p_2 − p_1 (m)", {n: c[1] for n, c in comps.items()}),
    }
    jobs.append(("fig_planar", "Planar point pair (p_d = [-0.1, 0.1])", runs["planar"], extra))
    jobs.append(("fig_pose", "Dual-arm pose (two rigid frames)", runs["pose"], None))
    return jobs


def _render(args: tuple[int, str]) -> list[str]:
    from dualarm import plots

    index, out = args
    stem, title, labelled, extra = _figure_jobs(_FIGURE_RUNS)[index]
    panels = plots.PANELS_POSE if stem == "fig_pose" else plots.PANELS_POINTS
    fig = plots.figure(labelled, panels, title, extra)
    return [str(p) for p in plots.save(fig, Path(out) / stem)]


def make_figures(runs: dict[str, Any], out: Path, workers: int | None = None) -> list[Path]:
    """The paper's five figures as PNG and SVG under ``out``.

    Rendering dominates ``dualarm paper``; with more than one core the figures are drawn in
    forked worker processes (which inherit the trajectories, nothing is pickled).
    """
    import multiprocessing as mp
    import os

    from dualarm import plots  # noqa: F401  (import matplotlib once, before forking)

    _FIGURE_RUNS.clear()
    _FIGURE_RUNS.update(runs)
    jobs = [(i, str(out)) for i in range(5)]
    n = min(5, workers if workers is not None else (os.cpu_count() or 1))
    if n > 1 and "fork" in mp.get_all_start_methods():
        with mp.get_context("fork").Pool(n) as pool:
            done = pool.map(_render, jobs)
    else:
        done = [_render(j) for j in jobs]
    return [Path(p) for files in done for p in files]


def _fmt(x: float | None, digits: int = 3) -> str:
    return "never" if x is None else f"{x:.{digits}g}"


def table_rows(metrics: dict[str, Any]) -> list[list[str]]:
    """Rows ``[experiment, law, settling (s), IAE, final, alpha range]`` for printing."""
    rows = []
    for group in ("one_d", "planar"):
        for name, m in metrics[group].items():
            rows.append([group, name, _fmt(m["settling_time"]), _fmt(m["iae"], 4),
                         _fmt(m["final_error"]),
                         f"[{m['alpha_p_min']:.3g}, {m['alpha_p_max']:.3g}]"])
    for law, ks in metrics["damping"].items():
        for k, m in ks.items():
            rows.append([f"damping {law}", f"k={k}", _fmt(m["settling_time"]),
                         _fmt(m["iae"], 4), _fmt(m["final_error"]),
                         f"[{m['alpha_p_min']:.3g}, {m['alpha_p_max']:.3g}]"])
    for name, m in metrics["pose"].items():
        for ch, key in (("position", "alpha_p"), ("orientation", "alpha_w")):
            c = m[ch]
            rows.append([f"pose {ch}", name, _fmt(c["settling_time"]), _fmt(c["iae"], 4),
                         _fmt(c["final_error"]),
                         f"[{m[key + '_min']:.3g}, {m[key + '_max']:.3g}]"])
    return rows


TABLE_HEADER = ["experiment", "law", "settling (s)", "IAE", "final error", "alpha range"]


def markdown_table(metrics: dict[str, Any]) -> str:
    """The metrics table as GitHub markdown."""
    lines = ["| " + " | ".join(TABLE_HEADER) + " |", "|" + "---|" * len(TABLE_HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in table_rows(metrics)]
    return "\n".join(lines) + "\n"


def run_paper(out: str | Path, figures: bool = True) -> dict[str, Any]:
    """Run everything; write ``metrics.json``, ``table.md`` (and figures); return metrics."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = run_all()
    metrics = metrics_of(runs)
    write_json(out / "metrics.json", metrics)
    write_text(out / "table.md", markdown_table(metrics))
    if figures:
        make_figures(runs, out)
    return metrics
