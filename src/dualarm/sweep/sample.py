"""The runs of a chunk: seeded random tasks crossed with the grid, as configuration mappings.

Chunk ``c`` holds tasks ``c * chunk_size`` to ``min((c + 1) * chunk_size, tasks) - 1``; its
random numbers come from ``numpy.random.default_rng([seed, c])``, drawn task by task in a
fixed order (the sorted ``[random]`` keys), so a chunk's runs are the same whichever worker
computes it and whether or not the other chunks ran. Within a task, runs follow the grid's
cartesian product in the order of the ``[grid]`` keys.
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from dualarm.errors import ScenarioError
from dualarm.sweep.spec import BOTH_CHANNELS, Distribution, SweepSpec


@dataclass(frozen=True)
class Run:
    """One run: ids, the values set by the grid and by the samples, the full configuration.

    ``config`` shares the tables and arrays no key changed with the base and the other runs
    of the chunk: read it, do not change it in place (copy it first, as the robot engine
    does).
    """

    run_id: int
    task_id: int
    grid: dict[str, Any]
    sampled: dict[str, Any]
    config: dict[str, Any]


def _get(d: Mapping[str, Any], path: str) -> Any:
    cur: Any = d
    for part in path.split("."):
        if not isinstance(cur, Mapping) or part not in cur:
            return None
        cur = cur[part]
    return cur


def _set(d: dict[str, Any], path: str, value: Any) -> None:
    """Set ``path`` in ``d``, copying the tables on the way (copy on write).

    ``d`` is a shallow copy of the base (:func:`chunk_runs`): the tables along ``path`` are
    copied before they change, so the base and the other runs never see the change, and
    what no key touches stays shared (a copy of the whole tree per run cost more than
    parsing it).
    """
    parts = path.split(".")
    cur = d
    for part in parts[:-1]:
        nxt = cur.get(part)
        if nxt is None:
            nxt = {}
        elif isinstance(nxt, dict):
            nxt = dict(nxt)
        else:
            raise ScenarioError(f"sweep key {path!r}: {part!r} is a value, not a table")
        cur[part] = nxt
        cur = nxt
    cur[parts[-1]] = value


def label(value: Any) -> Any:
    """The table value of a grid value: a law table ``{kind, ..., name}`` shows its name."""
    if isinstance(value, Mapping):
        return str(value.get("name", value.get("kind", "?")))
    return value


def assign(config: dict[str, Any], key: str, value: Any, kind: str) -> None:
    """Set ``key`` (a dotted path or a shorthand of :mod:`dualarm.sweep.spec`) in place.

    ``law`` may be a kind (``"asymmetric"``) or a table of law fields with an optional
    ``name`` (``{kind = "constant", alpha0 = 1.0, name = "master-slave"}``), set on both
    channels.
    """
    if kind == "robot" and key == "law":
        config["variants"] = [value]
        return
    channels = ("translation",) if config.get("plant") == "points" else ("translation",
                                                                           "rotation")
    if kind == "taskspace" and key == "law":
        fields = ({k: v for k, v in value.items() if k != "name"}
                  if isinstance(value, Mapping) else {"kind": value})
        for ch in channels:
            for f, v in fields.items():
                _set(config, f"law.{ch}.{f}", v)
        return
    if kind == "taskspace" and key in BOTH_CHANNELS:
        leaf = key.split(".")[1]
        for ch in channels:
            _set(config, f"law.{ch}.{leaf}", value)
        return
    _set(config, key, value)


def random_rotation(rng: np.random.Generator, max_angle: float) -> list[float]:
    """A unit quaternion uniform in SO(3) restricted to rotation angles <= ``max_angle``.

    The Haar measure's angle density is ``(1 - cos t) / pi`` on ``[0, pi]``, so the angle is
    drawn by inverting ``F(t) = (t - sin t) / (m - sin m)`` (Newton), the axis uniformly on
    the sphere.
    """
    u = float(rng.random()) * (max_angle - math.sin(max_angle))
    t = min(max_angle, (6.0 * u) ** (1.0 / 3.0))  # t - sin t ~ t^3 / 6
    for _ in range(50):
        f = t - math.sin(t) - u
        d = 1.0 - math.cos(t)
        if d <= 1e-300:
            break
        step = f / d
        t = min(max(t - step, 0.0), max_angle)
        if abs(step) < 1e-15:
            break
    axis = rng.normal(size=3)
    n = max(math.sqrt(float(axis.dot(axis))), 1e-300)  # numpy.linalg.norm's own formula
    a0, a1, a2 = axis.tolist()
    s = math.sin(t / 2.0)
    return [math.cos(t / 2.0), a0 / n * s, a1 / n * s, a2 / n * s]


def _qmul(a: list[float], b: list[float]) -> list[float]:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return [w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2]


def _uniform(rng: np.random.Generator, lo: Any, hi: Any) -> Any:
    """``rng.uniform(lo, hi)`` for finite scalars or lists: the same numbers, ~10x cheaper.

    numpy computes ``lo + (hi - lo) u`` from the generator's next doubles ``u`` (the ones
    ``rng.random`` returns); with arrays its argument checks cost ten times the draw. Returns
    ``None`` for anything else, including a range ``hi - lo`` that overflows (numpy's own
    path then checks and draws, or refuses).
    """
    bounds = _uniform_bounds(lo, hi)
    return None if bounds is None else _uniform_draw(rng, *bounds)


def _uniform_bounds(lo: Any, hi: Any) -> tuple[Any, Any] | None:
    """``(lo, hi - lo)`` as floats (or lists of floats) for :func:`_uniform`, else ``None``."""
    if isinstance(lo, list):
        if not all(type(x) in (float, int) for x in lo + hi):
            return None
        los = [float(x) for x in lo]
        widths = [float(b) - a for a, b in zip(los, hi, strict=True)]
        if not all(math.isfinite(w) for w in widths):
            return None  # also a non-finite bound
        return los, widths
    if type(lo) in (float, int) and type(hi) in (float, int) \
            and math.isfinite(float(hi) - float(lo)):  # also a non-finite bound
        return float(lo), float(hi) - float(lo)
    return None


def _uniform_draw(rng: np.random.Generator, lo: Any, width: Any) -> Any:
    """``lo + width u`` with ``u`` the generator's next double(s) (``numpy``'s formula)."""
    if isinstance(lo, list):
        u = rng.random(len(lo)).tolist()
        return [a + w * t for a, w, t in zip(lo, width, u, strict=True)]
    return lo + width * float(rng.random())


def draw(rng: np.random.Generator, dist: Distribution, base_value: Any) -> Any:
    """One sample of ``dist`` (plain Python values, ready for the schema)."""
    if dist.uniform is not None:
        lo, hi = dist.uniform
        fast = _uniform(rng, lo, hi)
        if fast is not None:
            return fast
        v = rng.uniform(np.asarray(lo, float), np.asarray(hi, float))
        return v.tolist() if isinstance(lo, list) else float(v)
    if dist.normal is not None:
        mu, sd = dist.normal
        v = rng.normal(np.asarray(mu, float), np.asarray(sd, float))
        return v.tolist() if isinstance(mu, list) else float(v)
    if dist.choice is not None:
        return copy.deepcopy(dist.choice[int(rng.integers(len(dist.choice)))])
    assert dist.rotation is not None
    r = random_rotation(rng, dist.rotation)
    if base_value is None:
        return r
    q = [float(x) for x in base_value]
    n = math.sqrt(sum(x * x for x in q)) or 1.0
    return _qmul(r, [x / n for x in q])


def drawer(dist: Distribution, base_value: Any) -> Callable[[np.random.Generator], Any]:
    """``lambda rng: draw(rng, dist, base_value)``: the same numbers, fewer checks per draw.

    The checks that do not depend on the draw (bounds, the base orientation's norm) are done
    once: a chunk draws each key once per task.
    """
    if dist.uniform is not None:
        bounds = _uniform_bounds(*dist.uniform)
        if bounds is not None:
            lo, width = bounds
            return lambda rng: _uniform_draw(rng, lo, width)
    elif dist.rotation is not None and base_value is not None:
        m = dist.rotation
        q = [float(x) for x in base_value]
        n = math.sqrt(sum(x * x for x in q)) or 1.0
        unit = [x / n for x in q]
        return lambda rng: _qmul(random_rotation(rng, m), unit)
    return lambda rng: draw(rng, dist, base_value)


def grid_points(spec: SweepSpec) -> list[dict[str, Any]]:
    """The grid's points in order (one empty point without a grid)."""
    keys = list(spec.grid)
    return [dict(zip(keys, vals, strict=True))
            for vals in itertools.product(*(spec.grid[k] for k in keys))]


def chunk_tasks(spec: SweepSpec, chunk: int) -> range:
    """Task ids of chunk ``chunk``."""
    if not 0 <= chunk < spec.n_chunks:
        raise ScenarioError(f"chunk {chunk} out of range [0, {spec.n_chunks})")
    return range(chunk * spec.chunk_size, min((chunk + 1) * spec.chunk_size, spec.tasks))


def chunk_runs(spec: SweepSpec, base: Mapping[str, Any], chunk: int) -> list[Run]:
    """Every run of chunk ``chunk`` (deterministic, see the module docstring)."""
    rng = np.random.default_rng([spec.seed, chunk])
    points = grid_points(spec)
    draws = [(k, drawer(spec.random[k], _get(base, k))) for k in sorted(spec.random)]
    runs = []
    for task in chunk_tasks(spec, chunk):
        sampled = {k: f(rng) for k, f in draws}
        for g, point in enumerate(points):
            cfg = dict(base)  # the tables a key changes are copied by _set
            for k, v in sampled.items():
                assign(cfg, k, v, spec.kind)
            for k, v in point.items():
                assign(cfg, k, v, spec.kind)
            runs.append(Run(task * len(points) + g, task,
                            {k: label(v) for k, v in point.items()}, sampled, cfg))
    return runs
