"""Sweep files: a base scenario, a grid and seeded random samples over its fields.

A sweep TOML (``examples/sweep_quick.toml``)::

    name = "quick"
    kind = "taskspace"      # or "robot" (a robot experiment as the base)
    tasks = 40              # random tasks (each one is run at every grid point)
    seed = 1
    chunk_size = 10         # tasks per chunk (the unit of work, storage and resumption)
    base_file = "pose_asymmetric.toml"   # or an inline [base] table (relative to this file)

    [grid]                  # dotted field paths -> values; their cartesian product
    "law" = ["symmetric", "asymmetric", "barrier"]
    "law.gamma" = [10.0, 100.0]

    [random]                # dotted field paths -> distributions, sampled per task
    "initial.p1" = {uniform = [[0.5, -0.5, -0.5], [1.5, 0.5, 0.5]]}
    "initial.q1" = {rotation = 1.0}     # uniform rotation within 1 rad of the base's
    "relative.kr" = {choice = [0.5, 1.0, 2.0]}

A run is one task at one grid point, so ``tasks x prod(len(grid values))`` runs. Shorthands:
``law`` sets both channels' law kind (``law.translation.kind`` and ``law.rotation.kind``; for
a robot sweep it names the variant), ``law.gamma`` / ``law.k`` / ``law.alpha0`` both
channels' parameter. Distributions: ``uniform = [lo, hi]`` (scalars or equal-length vectors),
``normal = [mean, std]``, ``choice = [values]``, ``rotation = max_angle`` (rad: a rotation
uniform in SO(3) restricted to angles <= max_angle, composed with the base quaternion at that
path, or with the identity).

Every run's configuration is validated with the base's own schema
(:func:`dualarm.config.parse_scenario` or :func:`dualarm.experiments.robot.parse_experiment`),
so a bad value is a one-line :class:`~dualarm.errors.ScenarioError` naming the field.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from dualarm.errors import ScenarioError
from dualarm.validation import Count, Number, read_toml, validate

_STRICT = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
FORMAT_VERSION = "sweep-4"  # 2: V-safe robot tick, carried branch; 3: relative feed-forward;
# 4: a robot run's clearance at every tick (it was every 5th)
"""Bump when the meaning of a stored chunk changes (part of the sweep hash)."""
BOTH_CHANNELS = ("law.gamma", "law.k", "law.alpha0")
"""Shorthand grid/random keys that set both channels of the task-space laws."""


def _finite(x: Any) -> bool:
    """``x`` is a finite real number (not a bool, not an int beyond the float range)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:
        return False


class Distribution(BaseModel):
    """One of ``uniform``, ``normal``, ``choice``, ``rotation`` (exactly one)."""

    model_config = _STRICT
    uniform: list[Any] | None = None
    normal: list[Any] | None = None
    choice: list[Any] | None = None
    rotation: Number | None = Field(None, gt=0, le=math.pi)

    @model_validator(mode="after")
    def _one(self) -> Distribution:
        given = [k for k in ("uniform", "normal", "choice", "rotation")
                 if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("a distribution needs exactly one of uniform = [lo, hi], "
                             "normal = [mean, std], choice = [...], rotation = max_angle; "
                             f"got {given or 'none'}")
        for k in ("uniform", "normal"):
            v = getattr(self, k)
            if v is not None:
                if len(v) != 2:
                    what = "lo, hi" if k == "uniform" else "mean, std"
                    raise ValueError(f"{k} needs two entries [{what}], got {v!r}")
                a, b = v
                if isinstance(a, list) != isinstance(b, list) or (
                        isinstance(a, list) and len(a) != len(b)):
                    raise ValueError(f"{k} bounds must be two scalars or two equal-length "
                                     f"vectors, got {v!r}")
                lo = a if isinstance(a, list) else [a]
                hi = b if isinstance(b, list) else [b]
                if not all(_finite(x) for x in lo + hi) or (k == "uniform" and not all(
                        math.isfinite(float(y) - float(x)) for x, y in zip(lo, hi, strict=True))):
                    need = ("finite numbers with a finite range hi - lo" if k == "uniform"
                            else "finite numbers")
                    raise ValueError(f"{k} needs {need}, got {v!r}")
                if k == "uniform" and any(x > y for x, y in zip(lo, hi, strict=True)):
                    raise ValueError(f"uniform needs lo <= hi, got {v!r}")
                if k == "normal" and any(s < 0 for s in hi):
                    raise ValueError(f"normal needs std >= 0, got {v!r}")
        if self.choice is not None and not self.choice:
            raise ValueError("choice needs at least one value")
        return self


class SweepSpec(BaseModel):
    """A parsed sweep file (see the module docstring)."""

    model_config = _STRICT
    name: str = "sweep"
    kind: Literal["taskspace", "robot"] = "taskspace"
    tasks: Count = Field(1, ge=1, le=10_000_000, description="random tasks")
    seed: Count = Field(0, ge=0)
    chunk_size: Count = Field(100, ge=1, le=1_000_000, description="tasks per chunk")
    base: dict[str, Any] | None = None
    base_file: str | None = None
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    random: dict[str, Distribution] = Field(default_factory=dict)
    integrator: Literal["rk4", "discrete", "discrete-frozen"] = "rk4"
    dt: Number = Field(5e-4, gt=0, le=0.1, description="RK4 step (s)")
    rate_hz: Number = Field(1000.0, gt=0, description="control rate of 'discrete' (Hz)")

    @model_validator(mode="after")
    def _check(self) -> SweepSpec:
        if (self.base is None) == (self.base_file is None):
            raise ValueError("give the base scenario as exactly one of [base] or base_file")
        for k, v in self.grid.items():
            if not isinstance(v, list) or not v:
                raise ValueError(f"grid.{k} must be a non-empty list of values")
        both = set(self.grid) & set(self.random)
        if both:
            raise ValueError(f"{sorted(both)} are in both [grid] and [random]")
        return self

    @property
    def n_chunks(self) -> int:
        """Number of chunks: ``ceil(tasks / chunk_size)``."""
        return -(-self.tasks // self.chunk_size)

    @property
    def grid_size(self) -> int:
        """Number of grid points (1 without a grid)."""
        n = 1
        for v in self.grid.values():
            n *= len(v)
        return n

    @property
    def n_runs(self) -> int:
        """Runs in the sweep: tasks times grid points."""
        return self.tasks * self.grid_size


def parse_sweep(data: Mapping[str, Any], directory: str | Path = ".") -> tuple[SweepSpec,
                                                                           dict[str, Any]]:
    """Validate a sweep mapping; return it and its base scenario as a plain mapping.

    ``base_file`` is read relative to ``directory``.

    Raises:
        ScenarioError: one line naming the bad field.
    """
    spec = validate(SweepSpec, data)
    if spec.base is not None:
        base = dict(spec.base)
    else:
        assert spec.base_file is not None
        path = Path(directory) / spec.base_file
        base = read_toml(path, "robot experiment" if spec.kind == "robot" else "scenario")
    if spec.kind == "taskspace" and "plant" not in base and "model" in base:
        raise ScenarioError("the base looks like a robot experiment: set kind = \"robot\"")
    if spec.kind == "robot" and "plant" in base:
        raise ScenarioError("the base is a task-space scenario: set kind = \"taskspace\"")
    return spec, base


def load_sweep(path: str | Path) -> tuple[SweepSpec, dict[str, Any]]:
    """Load a sweep TOML file (see :func:`parse_sweep`)."""
    p = Path(path)
    return parse_sweep(read_toml(p, "sweep"), p.parent)


def sweep_hash(spec: SweepSpec, base: Mapping[str, Any]) -> str:
    """SHA-256 of everything that determines the sweep's table (not its ``name``)."""
    payload = {"format": FORMAT_VERSION,
               "spec": spec.model_dump(mode="json", exclude={"name", "base", "base_file"}),
               "base": base}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()
