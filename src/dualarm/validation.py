"""Reading TOML files and validating them with pydantic, with one-line errors.

Shared by the task-space scenarios (:mod:`dualarm.config`) and the robot experiments
(:mod:`dualarm.experiments.robot.schema`). Deliberately light: it imports neither the
task-space integrators nor MuJoCo, so reading a file stays cheap.

Unknown keys are rejected with a suggestion; every failure is a
:class:`dualarm.errors.ScenarioError` naming the field and the valid range.
"""

from __future__ import annotations

import difflib
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from dualarm.errors import ScenarioError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

M = TypeVar("M", bound=BaseModel)


def check_quaternion(name: str, q: list[float] | None) -> list[float] | None:
    """``q`` normalised; ``ValueError`` for a wrong length or a zero quaternion."""
    if q is None:
        return None
    if len(q) != 4:
        raise ValueError(f"{name} must have 4 components (w, x, y, z), got {len(q)}")
    n = math.sqrt(sum(c * c for c in q))
    if n < 1e-9:
        raise ValueError(f"{name} must be a non-zero quaternion (w, x, y, z), got {q}")
    return [c / n for c in q]


def _fields_of(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """Valid keys at ``loc`` (for suggestions)."""
    cur: Any = model
    for part in loc[:-1]:
        f = cur.model_fields.get(part) if isinstance(part, str) else None
        if f is None or not isinstance(f.annotation, type):
            return []
        cur = f.annotation
    return list(cur.model_fields) if hasattr(cur, "model_fields") else []


def _describe(err: ValidationError, model: type[BaseModel]) -> str:
    e = err.errors()[0]
    loc = tuple(e["loc"])
    where = ".".join(str(p) for p in loc) or "scenario"
    if e["type"] == "extra_forbidden":
        valid = _fields_of(model, loc)
        close = difflib.get_close_matches(str(loc[-1]), valid, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        return f"unknown key '{where}'{hint} (valid keys here: {', '.join(valid)})"
    msg = e["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    got = e.get("input")
    tail = "" if isinstance(got, dict) else f" (got {got!r})"
    return f"invalid '{where}': {msg}{tail}"


def validate(model: type[M], data: Mapping[str, Any]) -> M:
    """Validate ``data`` against a pydantic ``model``; one-line :class:`ScenarioError`."""
    try:
        return model.model_validate(dict(data))
    except ValidationError as err:
        raise ScenarioError(_describe(err, model)) from None


def read_toml(path: str | Path, what: str = "scenario") -> dict[str, Any]:
    """Parse a TOML file; a missing, binary or malformed file is a :class:`ScenarioError`."""
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"{what} file not found: {p}")
    try:
        return tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{p}: not valid TOML: {err}") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{p}: not a text (TOML) file") from None


__all__ = ["check_quaternion", "read_toml", "validate"]
