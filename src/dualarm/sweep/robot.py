"""Run one robot chunk: every run's experiment closed loop on the MuJoCo model, one row each.

A robot sweep's base is a robot experiment (:mod:`dualarm.experiments.robot.schema`); each
run's configuration names exactly one variant (the grid shorthand ``law`` sets
``variants = [law]``): one of :data:`dualarm.experiments.robot.VARIANTS`, or ``"mink"``, the
same task solved by mink 1.3 (:mod:`dualarm.sweep.mink_baseline`, an optional dependency).
The model is loaded once per process (:func:`~dualarm.experiments.robot.load_experiment_model`
caches it), so a chunk costs its runs' closed loops. :func:`check_config` validates a run's
configuration as it will run (the experiment schema alone refuses ``"mink"``).

Row columns (names and meaning shared with :func:`dualarm.sweep.taskspace.run_chunk` where
they overlap, so :func:`dualarm.sweep.summary.summarise` applies):

* ``run_id``, ``task_id``; the grid values (one column per ``[grid]`` key) and the sampled
  values (one per ``[random]`` key, vectors as ``key[i]``);
* ``position_iae`` (m s), ``position_settling`` (s, within 2 % of the initial error for
  good; NaN if never), ``position_final`` (m, at the last tick), ``position_initial`` (m);
  the same for ``orientation`` (error angle, rad s, s, rad, rad);
* ``relative_position_final`` (m), ``relative_rotation_final`` (rad): the mating errors at
  the last tick; ``relative_position_initial``, ``relative_rotation_initial``;
* ``alpha_p_min/max/final``, ``alpha_w_min/max/final`` (NaN for ``mink``: no alpha);
* ``c_p0`` (m^2/s), ``c_w0`` (rad/s): the couplings ``e_p . v_rd[:3]``, ``eps_e . v_rd[3:]``
  at ``t = 0`` (the same for every variant of a task);
* ``V_monotone`` (no tick increases ``V`` by more than 1e-12), ``V_max_increase``;
* ``position_limit_fraction``, ``velocity_limit_fraction`` (share of ticks with a joint at
  its position / velocity bound of the QP box), ``limit_active_fraction`` (ticks with any
  joint at a bound), ``limit_hit`` (any bound active in any tick), ``closest_limit_rad``
  (smallest distance of a joint to a position limit over the run, rad);
* ``clearance_min`` (m, the smallest signed distance of the model's default collision pairs
  over the run, checked at every tick (:data:`CLEARANCE_EVERY`); negative:
  interpenetration),
  ``clearance_pair`` (``"geom1|geom2"``),
  ``collision_free`` (``clearance_min >= collision_margin - 1 mm``, the margin kept with
  collision avoidance; with ``ik.collision = false``: ``clearance_min > 0``);
* ``fallbacks`` (QPs without solution: zero velocity applied), ``reached`` (both absolute
  channels settled, i.e. within 2 % of their initial error for good, and the mating within
  1 mm and 0.01 rad at the end), ``diverged`` (a non-finite joint trajectory; its metrics
  are then NaN), ``variant`` (the run's variant, also without a ``law`` grid key).

No wall times are stored: a chunk's rows are the same bit for bit on every run.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dualarm.errors import ScenarioError
from dualarm.sweep.sample import Run
from dualarm.sweep.spec import SweepSpec
from dualarm.sweep.taskspace import flatten, to_columns

MINK = "mink"
"""The baseline variant name (not one of the experiment schema's variants)."""
REACHED_RELATIVE = (1e-3, 1e-2)
"""Mating tolerances of ``reached`` (m, rad)."""
CLEARANCE_TOLERANCE = 1e-3
"""Tolerance below the collision margin that still counts as collision-free (m)."""

_FLOAT_COLUMNS = (
    "position_iae", "position_settling", "position_final", "position_initial",
    "orientation_iae", "orientation_settling", "orientation_final", "orientation_initial",
    "relative_position_final", "relative_rotation_final", "relative_position_initial",
    "relative_rotation_initial", "alpha_p_min", "alpha_p_max", "alpha_p_final", "alpha_w_min",
    "alpha_w_max", "alpha_w_final", "c_p0", "c_w0", "V_max_increase",
    "position_limit_fraction", "velocity_limit_fraction", "limit_active_fraction",
    "closest_limit_rad", "clearance_min",
)


CLEARANCE_EVERY = 1
"""The clearance is checked on every CLEARANCE_EVERY-th tick: every tick. It was every 5th
(10 ms at 500 Hz) while measuring every pair at every tick cost more than the closed loop
itself; :func:`~dualarm.robot.collision.trajectory_clearance` now measures only the pairs
that can be the closest, and every tick costs less than every 5th did."""

def _nan(v: Any) -> float:
    return math.nan if v is None else float(v)


def run_variant_of(config: Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    """``(variant, schema-valid mapping)`` of a run's configuration.

    Raises:
        ScenarioError: the configuration names no or several variants.
    """
    cfg = copy.deepcopy(dict(config))
    variants = cfg.get("variants")
    if not isinstance(variants, list) or len(variants) != 1:
        raise ScenarioError("each run of a robot sweep runs one variant: put the variants in "
                            "the grid, e.g. [grid] law = [\"symmetric\", \"asymmetric\"]; got "
                            f"variants = {variants!r}")
    variant = str(variants[0])
    if variant == MINK:  # the schema knows our variants only; the setup is the same
        cfg["variants"] = ["symmetric"]
    return variant, cfg


def check_config(config: Mapping[str, Any]) -> str:
    """Validate one run's configuration as :func:`run_chunk` will run it; its variant.

    The experiment schema knows our variants only, so a ``"mink"`` run is validated as the
    same experiment with ``symmetric`` (and mink must be importable).

    Raises:
        ScenarioError: the configuration fails the schema (one line naming the field) or
            names no or several variants.
        InvalidInputError: a ``mink`` run without mink installed.
    """
    from dualarm.experiments.robot import parse_experiment

    variant, data = run_variant_of(config)
    parse_experiment(data)
    if variant == MINK:
        from dualarm.sweep.mink_baseline import require_mink

        require_mink()
    return variant


def metrics_row(setup: Any, variant: str, rec: Any) -> dict[str, Any]:
    """The metric columns of one run (module docstring) from its setup and record."""
    from dualarm.experiments import robot as rx

    ik = setup.cfg.ik
    row: dict[str, Any] = {k: math.nan for k in _FLOAT_COLUMNS}
    row["c_p0"], row["c_w0"] = float(rec.c_p[0]), float(rec.c_w[0])
    diverged = not (np.all(np.isfinite(rec.q)) and np.all(np.isfinite(rec.q_final)))
    row.update(V_monotone=False, limit_hit=False, clearance_pair="", collision_free=False,
               fallbacks=int(rec.fallbacks), reached=False, diverged=bool(diverged))
    if diverged:
        return row
    m = rx.variant_metrics(setup.dm, rec, ik.limit_gain, clearance_every=CLEARANCE_EVERY)
    for ch in ("position", "orientation"):
        row[f"{ch}_iae"] = _nan(m[ch]["iae"])
        row[f"{ch}_settling"] = _nan(m[ch]["settling_time"])
        row[f"{ch}_final"] = _nan(m[ch]["final_error"])
        row[f"{ch}_initial"] = _nan(m[ch]["initial_error"])
    r = m["relative"]
    for a, b in (("position", "position"), ("rotation", "rotation")):
        row[f"relative_{a}_final"] = _nan(r[f"{b}_final"])
        row[f"relative_{a}_initial"] = _nan(r[f"{b}_initial"])
    for a in ("alpha_p", "alpha_w"):
        for s in ("min", "max", "final"):
            row[f"{a}_{s}"] = _nan(m["alpha"].get(f"{a}_{s}"))
    lim = m["limits"]
    row["V_monotone"] = bool(m["lyapunov"]["monotone"])
    row["V_max_increase"] = float(m["lyapunov"]["max_increase"])
    row["position_limit_fraction"] = float(lim["position_bound_fraction"])
    row["velocity_limit_fraction"] = float(lim["velocity_bound_fraction"])
    row["limit_active_fraction"] = float(lim["active_fraction"])
    row["limit_hit"] = bool(lim["active_fraction"] > 0)
    row["closest_limit_rad"] = float(lim["closest_rad"])
    cl = m["clearance"]
    row["clearance_min"] = float(cl["min_distance"])
    row["clearance_pair"] = "|".join(cl["pair"])
    floor = ik.collision_margin - CLEARANCE_TOLERANCE if ik.collision else 0.0
    row["collision_free"] = bool(row["clearance_min"] >= floor)
    row["reached"] = bool(math.isfinite(row["position_settling"])
                          and math.isfinite(row["orientation_settling"])
                          and row["relative_position_final"] <= REACHED_RELATIVE[0]
                          and row["relative_rotation_final"] <= REACHED_RELATIVE[1])
    return row


def run_one(config: Mapping[str, Any]) -> tuple[str, Any, Any]:
    """Build and run one configuration: ``(variant, setup, record)``."""
    from dualarm.experiments import robot as rx

    variant, data = run_variant_of(config)
    setup = rx.build(rx.parse_experiment(data))
    if variant == MINK:
        from dualarm.sweep.mink_baseline import run_mink

        return variant, setup, run_mink(setup)
    return variant, setup, rx.run_variant(setup, variant)


def run_chunk(spec: SweepSpec, runs: Sequence[Run]) -> dict[str, list[Any]]:
    """Run ``runs`` one after another; the rows as a column mapping (module docstring).

    Raises:
        ScenarioError: a run's configuration is invalid (one line naming the field) or
            names several variants.
        InvalidInputError: a ``mink`` run without mink installed.
    """
    rows: list[dict[str, Any]] = []
    for r in runs:
        variant, setup, rec = run_one(r.config)
        row: dict[str, Any] = {"run_id": r.run_id, "task_id": r.task_id}
        for k, v in r.grid.items():
            flatten(k, v, row)
        for k, v in r.sampled.items():
            flatten(k, v, row)
        row["variant"] = variant
        row.update(metrics_row(setup, variant, rec))
        rows.append(row)
    return to_columns(rows)


__all__ = ["MINK", "check_config", "metrics_row", "run_chunk", "run_one", "run_variant_of"]
