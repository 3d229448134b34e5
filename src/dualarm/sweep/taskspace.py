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

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dualarm.config import parse_scenario
from dualarm.core.types import METRICS
from dualarm.errors import InvalidInputError
from dualarm.problem import TaskSpaceProblem
from dualarm.sim import BatchRecords, check_rk4, initial_couplings, simulate_batch_records
from dualarm.sweep.sample import Run
from dualarm.sweep.spec import SweepSpec


def flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    """``value`` as columns: a scalar under ``prefix``, a vector under ``prefix[i]``."""
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            out[f"{prefix}[{i}]"] = v
    else:
        out[prefix] = value


def _metric_columns(recs: BatchRecords, frames: np.ndarray, done: np.ndarray,
                    cols: dict[str, Any]) -> None:
    """The metric columns of the module docstring from the records (NaN where not run)."""
    m = recs.metrics
    for ch, sel in (("position", done), ("orientation", done & frames)):
        c = m[ch]
        cols[f"{ch}_iae"] = np.where(sel, c["iae"], np.nan)
        settling = c["settling_time"]
        cols[f"{ch}_settling"] = np.where(sel & (settling >= 0.0), settling, np.nan)
        cols[f"{ch}_final"] = np.where(sel, c["final_error"], np.nan)
    for a, sel in (("alpha_p", done), ("alpha_w", done & frames)):
        for s in ("min", "max", "final"):
            cols[f"{a}_{s}"] = np.where(sel, m[f"{a}_{s}"], np.nan)
    cols["V_max_increase"] = np.where(done, m["V_max_increase"], np.nan)
    cols["diverged"] = done & m["diverged"]


def _simulate(spec: SweepSpec, runs: Sequence[Run], problems: list[TaskSpaceProblem],
              errors: list[str]) -> tuple[BatchRecords, np.ndarray]:
    """Every run in as few compiled batches as possible; ``(records, ran)`` in run order.

    RK4 runs the integrator refuses (e.g. dt too large for their gamma) get their reason in
    ``errors`` and ``ran = False``; the others still run in one batch (not one by one: a
    batch of one fills one lane of the 64 of a lane block).
    """
    n = len(problems)
    out = BatchRecords(np.zeros(n, METRICS), np.full((n, 2), np.nan), np.zeros((n, 0)))
    ran = np.ones(n, np.bool_)
    if spec.integrator == "rk4":
        try:
            return simulate_batch_records(problems, "rk4", dt=spec.dt), ran
        except InvalidInputError:
            pass
        ok = []
        for i, pb in enumerate(problems):
            try:
                check_rk4(pb, spec.dt)
                ok.append(i)
            except InvalidInputError as exc:
                errors[i] = " ".join(str(exc).split())
                ran[i] = False
        groups: list[tuple[list[int], float]] = [(ok, spec.rate_hz)]
        kind = "rk4"
    else:
        # the control rate may itself be swept ("integrator.rate_hz"): one batch per rate
        swept = "integrator.rate_hz" in spec.grid or "integrator.rate_hz" in spec.random
        rates = [float(r.config["integrator"]["rate_hz"]) if swept else spec.rate_hz
                 for r in runs]
        groups = [([i for i, x in enumerate(rates) if x == rate], rate)
                  for rate in dict.fromkeys(rates)]
        kind = spec.integrator  # "discrete" (V-safe step) or "discrete-frozen"
    for members, rate in groups:
        if not members:
            continue
        got = simulate_batch_records([problems[i] for i in members], kind, dt=spec.dt,
                                     rate_hz=rate)
        out.metrics[members] = got.metrics
        out.couplings[members] = got.couplings
    refused = np.flatnonzero(~ran)
    if refused.size:  # their couplings at the start are still a row's inputs
        out.couplings[refused] = initial_couplings([problems[i] for i in refused])
    return out, ran


def run_chunk(spec: SweepSpec, runs: Sequence[Run]) -> dict[str, Any]:
    """Simulate ``runs`` in one batch; the rows as a column mapping (see module docstring)."""
    problems = [parse_scenario(r.config).problem() for r in runs]
    errors = [""] * len(runs)
    recs, ran = _simulate(spec, runs, problems, errors)
    frames = np.array([pb.plant == "frames" for pb in problems], np.bool_)
    inputs = []
    for r in runs:
        row: dict[str, Any] = {"run_id": r.run_id, "task_id": r.task_id}
        for k, v in r.grid.items():
            flatten(k, v, row)
        for k, v in r.sampled.items():
            flatten(k, v, row)
        inputs.append(row)
    cols: dict[str, Any] = to_columns(inputs)
    cols["c_p0"] = recs.couplings[:, 0]
    cols["c_w0"] = recs.couplings[:, 1]  # 0 for points
    cols["error"] = errors
    _metric_columns(recs, frames, ran, cols)
    return cols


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
