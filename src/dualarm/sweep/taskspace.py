"""Run one task-space chunk: every run's scenario through one compiled batch, one row each.

Row columns: ``run_id``, ``task_id``; the grid values (one column per ``[grid]`` key) and
the sampled values (one column per ``[random]`` key, vectors as ``key[i]``); the initial
couplings ``c_p0 = e_p . v_rd[:3]`` and ``c_w0 = eps_e . v_rd[3:]`` (``e_p``, ``eps_e`` the
absolute errors at ``t = 0``, ``v_rd`` the relative task's velocity there); the metrics of
:func:`dualarm.simulate_batch` (``position_iae`` in m s, ``position_settling`` in s or NaN
if never within 2 %, ``position_final`` in m, the same for ``orientation`` on frames, alpha
minimum/maximum/final), ``V_max_increase``, ``diverged`` and ``error`` (empty, or why the
integrator refused the run, e.g. an RK4 step too large for its gamma: its metrics are NaN).

With ``integrator = "discrete"`` the control rate is ``rate_hz`` of the sweep, or, when
``integrator.rate_hz`` is a grid or random key, each run's own (one batch per rate).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from dualarm.config import parse_scenario
from dualarm.errors import InvalidInputError
from dualarm.problem import TaskSpaceProblem
from dualarm.sim import check_rk4, commands, simulate_batch
from dualarm.sweep.sample import Run
from dualarm.sweep.spec import SweepSpec


def flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    """``value`` as columns: a scalar under ``prefix``, a vector under ``prefix[i]``."""
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            out[f"{prefix}[{i}]"] = v
    else:
        out[prefix] = value


def initial_couplings(pb: TaskSpaceProblem) -> tuple[float, float]:
    """``(c_p0, c_w0)`` at ``t = 0`` (``c_w0 = 0`` for points), from the compiled controller."""
    ctl = commands(pb, 0.0, pb.initial_vector())
    return float(ctl["c_p"]), float(ctl["c_w"])


def _nan(v: float | None) -> float:
    return math.nan if v is None else float(v)


def run_chunk(spec: SweepSpec, runs: Sequence[Run]) -> dict[str, list[Any]]:
    """Simulate ``runs`` in one batch; the rows as a column mapping (see module docstring)."""
    problems = [parse_scenario(r.config).problem() for r in runs]
    errors = [""] * len(runs)
    if spec.integrator == "rk4":
        try:
            results = simulate_batch(problems, "rk4", errors="flag", dt=spec.dt)
        except InvalidInputError:
            # runs the integrator refuses (e.g. dt too large for their gamma): recorded in
            # their rows, the others still in one batch (not one by one: a batch of one
            # fills one lane of the 64 of a lane block)
            ok = []
            for i, pb in enumerate(problems):
                try:
                    check_rk4(pb, spec.dt)
                    ok.append(i)
                except InvalidInputError as exc:
                    errors[i] = " ".join(str(exc).split())
            results = [None] * len(runs)  # type: ignore[list-item]
            out = simulate_batch([problems[i] for i in ok], "rk4", errors="flag", dt=spec.dt)
            for i, res in zip(ok, out, strict=True):
                results[i] = res
    else:
        # the control rate may itself be swept ("integrator.rate_hz"): one batch per rate
        swept = "integrator.rate_hz" in spec.grid or "integrator.rate_hz" in spec.random
        rates = [float(r.config["integrator"]["rate_hz"]) if swept else spec.rate_hz
                 for r in runs]
        results = [None] * len(runs)  # type: ignore[list-item]
        for rate in dict.fromkeys(rates):
            members = [i for i, x in enumerate(rates) if x == rate]
            out = simulate_batch([problems[i] for i in members], "discrete", errors="flag",
                                 rate_hz=rate)
            for i, res in zip(members, out, strict=True):
                results[i] = res
    rows: list[dict[str, Any]] = []
    for idx, (r, pb, res) in enumerate(zip(runs, problems, results, strict=True)):
        row: dict[str, Any] = {"run_id": r.run_id, "task_id": r.task_id}
        for k, v in r.grid.items():
            flatten(k, v, row)
        for k, v in r.sampled.items():
            flatten(k, v, row)
        row["c_p0"], row["c_w0"] = initial_couplings(pb)
        row["error"] = errors[idx]
        if res is None:
            for ch in ("position", "orientation"):
                for s in ("iae", "settling", "final"):
                    row[f"{ch}_{s}"] = math.nan
            for a in ("alpha_p", "alpha_w"):
                for s in ("min", "max", "final"):
                    row[f"{a}_{s}"] = math.nan
            row["V_max_increase"] = math.nan
            row["diverged"] = False
            rows.append(row)
            continue
        m: Mapping[str, Any] = res.metrics
        channels = ("position", "orientation") if pb.plant == "frames" else ("position",)
        for ch in ("position", "orientation"):
            mc = (m[ch] if pb.plant == "frames" else m) if ch in channels else {}
            row[f"{ch}_iae"] = _nan(mc.get("iae"))
            row[f"{ch}_settling"] = _nan(mc.get("settling_time"))
            row[f"{ch}_final"] = _nan(mc.get("final_error"))
        for a in ("alpha_p", "alpha_w"):
            for s in ("min", "max", "final"):
                row[f"{a}_{s}"] = _nan(m.get(f"{a}_{s}"))
        row["V_max_increase"] = float(res.V_max_increase)
        row["diverged"] = bool(res.diverged)
        rows.append(row)
    return to_columns(rows)


def to_columns(rows: Sequence[Mapping[str, Any]]) -> dict[str, list[Any]]:
    """Rows as columns: every key of any row, in first-seen order; ``None`` where absent."""
    cols: dict[str, list[Any]] = {}
    for row in rows:
        for k in row:
            cols.setdefault(k, [])
    for row in rows:
        for k in cols:
            cols[k].append(row.get(k))
    return cols
