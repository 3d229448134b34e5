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
import re
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, TypeVar, get_args, get_origin

import numpy as np
from pydantic import BaseModel, BeforeValidator, ValidationError
from pydantic_core import PydanticCustomError

from dualarm.errors import ScenarioError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

M = TypeVar("M", bound=BaseModel)


def _number(value: Any) -> Any:
    """A number field's input as pydantic's lax mode takes it, but not a flag or a string.

    Lax mode turns ``true`` into 1.0 and ``"10"`` into 10.0; strict mode would also refuse
    the tuples and numpy arrays a Python caller passes for lists. So only these are refused.
    """
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise PydanticCustomError("float_type", "Input should be a valid number")
    return value


def _flag(value: Any) -> Any:
    """A flag field's input: ``True``/``False`` (numpy's too), not ``1`` or ``"no"``."""
    if isinstance(value, np.bool_):
        return bool(value)
    if not isinstance(value, bool):
        raise PydanticCustomError("bool_type", "Input should be a valid boolean")
    return value


def _count(value: Any) -> Any:
    """An integer field's input, not a flag or a string (``true`` would count as 1)."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise PydanticCustomError("int_type", "Input should be a valid integer")
    return value


Number = Annotated[float, BeforeValidator(_number)]
"""A float field of a file's schema: integers count, flags and strings do not."""
Flag = Annotated[bool, BeforeValidator(_flag)]
"""A bool field of a file's schema: ``true`` or ``false`` only."""
Count = Annotated[int, BeforeValidator(_count)]
"""An int field of a file's schema: integers (and integral floats, as pydantic takes them)."""


def check_quaternion(name: str, q: list[float] | None) -> list[float] | None:
    """``q`` normalised; ``ValueError`` for a wrong length or a zero quaternion."""
    if q is None:
        return None
    if len(q) != 4:
        raise ValueError(f"{name} must have 4 components (w, x, y, z), got {len(q)}")
    s = sum(c * c for c in q)
    if s == math.inf:  # components beyond about 1e154: their squares overflow; scale first
        big = max(abs(c) for c in q)
        q = [c / big for c in q]
        s = sum(c * c for c in q)
    n = math.sqrt(s)
    if n < 1e-9:
        raise ValueError(f"{name} must be a non-zero quaternion (w, x, y, z), got {q}")
    return [c / n for c in q]


_FOREIGN_DEFAULTS: dict[tuple[type[BaseModel], str], list[tuple[str, Any]]] = {}


def check_kind_keys(model: BaseModel, kind: str, own: Mapping[str, set[str]],
                    where: str, kind_field: str = "kind") -> None:
    """Raise if ``model`` sets a key of another ``kind`` than its own to other than its default.

    ``own``: the keys of each kind, the same mapping at every call for a given model class
    (the other kinds' keys and their defaults are kept per model class and kind: a sweep
    validates thousands of scenarios). A dumped and re-read configuration holds every key at its
    value, so a key counts only where it differs from its default. The message names the keys
    and the keys of every kind.
    """
    key = (type(model), kind)
    defaults = _FOREIGN_DEFAULTS.get(key)
    if defaults is None:  # the other kinds' keys and their defaults, once per model and kind
        fields = type(model).model_fields
        defaults = _FOREIGN_DEFAULTS[key] = [
            (k, fields[k].get_default(call_default_factory=True))
            for k in sorted(set().union(*own.values()) - own[kind])]
    foreign = [k for k, default in defaults if getattr(model, k) != default]
    if foreign:
        kinds = "; ".join(f"{k}: {', '.join(sorted(v)) or 'none'}" for k, v in own.items())
        raise ValueError(f"{where} keys {foreign} do not apply to {kind_field} '{kind}' "
                         f"({kinds})")


def _fields_of(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """Valid keys at ``loc`` (for suggestions); ``dict[str, Model]`` fields are followed."""
    cur: Any = model
    parts = list(loc[:-1])
    while parts:
        part = parts.pop(0)
        f = cur.model_fields.get(part) if isinstance(part, str) else None
        if f is None:
            return []
        ann = f.annotation
        args = [a for a in get_args(ann) if a is not type(None)]
        if get_origin(ann) is dict and len(args) == 2 and parts:
            parts.pop(0)  # the dict's key: the value is the model below
            ann = args[1]
        elif not isinstance(ann, type) and len(args) == 1:  # Model | None
            ann = args[0]
        if not isinstance(ann, type):
            return []
        cur = ann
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
    if e["type"] == "literal_error" and isinstance(got, str):
        options = re.findall(r"'([^']*)'", str(e.get("ctx", {}).get("expected", "")))
        close = difflib.get_close_matches(got, options, n=1)
        if close:
            tail += f"; did you mean '{close[0]}'?"
    return f"invalid '{where}': {msg}{tail}"


def validate(model: type[M], data: Mapping[str, Any]) -> M:
    """Validate ``data`` against a pydantic ``model``; one-line :class:`ScenarioError`."""
    try:
        return model.model_validate(dict(data))
    except ValidationError as err:
        raise ScenarioError(_describe(err, model)) from None


_FILE_KINDS = (
    ("sweep", "dualarm sweep", ("tasks", "seed", "chunk_size", "base", "base_file", "grid",
                                "random")),
    ("robot experiment", "dualarm robot", ("model", "variants", "mating", "rate_hz", "mode",
                                           "physics_dt", "start", "goal", "laws", "ik")),
)
"""Top-level keys only a sweep file or only a robot experiment has (a task-space scenario has
``plant``): they tell which command a file given to the wrong one is for."""


def check_file_kind(data: Mapping[str, Any], path: str | Path, expected: str) -> None:
    """Reject a file meant for another command, saying which one.

    ``expected`` is ``"scenario"`` (``dualarm simulate``) or ``"robot experiment"``
    (``dualarm robot``).

    Raises:
        ScenarioError: ``data`` is a sweep file, a robot experiment given as a scenario or a
            task-space scenario (it has ``plant``) given as a robot experiment.
    """
    if expected == "robot experiment" and "plant" in data:
        raise ScenarioError(f"{path} is a task-space scenario (it has 'plant'), not a robot "
                            "experiment: run it with `dualarm simulate`")
    what = "task-space scenario" if expected == "scenario" else expected
    for kind, command, keys in _FILE_KINDS:
        found = [k for k in keys if k in data]
        if kind == expected or not found or "plant" in data:
            continue
        raise ScenarioError(f"{path} looks like a {kind} file (it has "
                            f"{', '.join(repr(k) for k in found)}), not a {what}: run it "
                            f"with `{command}`")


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


__all__ = ["check_file_kind", "check_quaternion", "read_toml", "validate"]
