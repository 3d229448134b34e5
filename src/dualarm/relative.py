"""Relative-task generators: ``v_rd = f(t, state)``.

A relative task maps time ``t`` (s) and the pair's state to the desired relative velocity
``v_rd = v2 - v1`` in the **world** frame: an ``n``-vector for point pairs, a twist
``[p_dot; omega]`` (m/s, rad/s) for frame pairs. Any callable ``f(t, state) -> v_rd`` is a
relative task; this module ships the paper's feedback law and a periodic (shears-like) one,
both evaluated by the compiled core (:mod:`dualarm.core.relative`), which is also what the
integrators and the robot tick run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from dualarm.core import quat as _core_quat
from dualarm.core import relative as _core
from dualarm.core.types import FEEDBACK, PERIODIC
from dualarm.errors import InvalidInputError
from dualarm.rotations import Array

_IDENTITY = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PairState:
    """The two end effectors, in the pose order of the whole package ``(p1, q1, p2, q2)``.

    Positions in m (world frame); orientations unit quaternions ``(w, x, y, z)``, ``None``
    for point pairs.
    """

    p1: Array
    q1: Array | None
    p2: Array
    q2: Array | None = None


RelativeTask = Callable[[float, PairState], Array]


def plain_floats(x: Any) -> tuple[float, ...] | None:
    """``x`` as floats if it is a Python number or a flat list/tuple of them, else ``None``.

    The configurations of a sweep arrive as plain lists: converting them through numpy cost
    more than the rest of building a problem. Callers send anything else (arrays, numpy
    scalars, bools, nested lists) through numpy. No value check here.
    """
    t = type(x)
    if t is float or t is int:
        return (float(x),)
    if (t is list or t is tuple) and _NUMBER_TYPES.issuperset(map(type, x)):
        return tuple(map(float, x))
    return None


_NUMBER_TYPES = frozenset((float, int))  # (not bool: a flag is not a number here)


def scaled_norm(v: tuple[float, ...]) -> tuple[tuple[float, ...], float]:
    """``(v, |v|)``, ``v`` first divided by its largest magnitude if the squares overflow.

    Components beyond about 1e154 have squares of ``inf``, so ``v / |v|`` came out zero;
    scaled, the direction is kept. Below that ``v`` and ``sqrt(sum v_i^2)`` as they are.
    """
    s = sum(c * c for c in v)
    if s == math.inf:
        big = max(abs(c) for c in v)
        v = tuple(c / big for c in v)
        s = sum(c * c for c in v)
    return v, math.sqrt(s)


def has_flags(x: Any) -> bool:
    """Whether ``x`` is a flag or holds one (``True``, a list with ``False``, a bool array).

    numpy converts flags to 0 and 1 without a word; the validators refuse them instead.
    """
    if isinstance(x, (bool, np.bool_)):
        return True
    if isinstance(x, np.ndarray):
        return x.dtype == np.bool_
    if isinstance(x, (list, tuple)):
        return any(has_flags(v) for v in x)
    return False


def _floats(x: Any, name: str) -> tuple[float, ...]:
    # a non-finite plain value goes on to numpy and the error below (showing ``x`` as given)
    vals = plain_floats(x)
    if vals is not None and all(math.isfinite(v) for v in vals):
        return vals
    if has_flags(x):
        raise InvalidInputError(f"{name} must be numbers, got {x!r}")
    try:
        a = np.atleast_1d(np.asarray(x, dtype=np.float64))
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be numbers, got {x!r}") from None
    if a.ndim != 1 or not np.all(np.isfinite(a)):
        raise InvalidInputError(f"{name} must be a finite number or vector, got {x!r}")
    return tuple(float(v) for v in a)


def _pad(v: tuple[float, ...], n: int, fill: float = 0.0) -> tuple[float, ...]:
    return v + (fill,) * (n - len(v))


@dataclass(frozen=True)
class RelativeFeedback:
    """The paper's relative feedback (``relative_control`` and its pose version).

    Points: ``v_rd = Kr (p1 + offset - p2)``. Frames: ``v_rd = Kr [p1 + R1 offset - p2;
    eps_r]`` with ``eps_r`` the vector part of ``Q1 (x) Q_rd (x) Q2^-1`` (shortest path),
    ``Q_rd`` the desired ``Q1^-1 (x) Q2``. With zero offset and identity ``Q_rd`` this is
    exactly the paper's ``v_r = Kr [p1 - p2; eps_r]``, ``Q_r = Q1 (x) Q2^-1``.

    Attributes:
        kr: positive gain (1/s), a scalar or one per component (``n`` for points, 6 for
            frames).
        offset: desired ``p2 - p1`` expressed in frame 1 (frames) or world (points), m.
        q_rd: desired relative orientation ``Q1^-1 (x) Q2`` (frames only); normalised here,
            once, so every path (integrators, robot tick, this call) uses the same unit
            quaternion. A zero or non-finite one is an error.
        feedforward: frames only: the controller adds ``omega_1 x R1 offset`` to ``p_rd``
            (``omega_1`` its command for frame 1), the motion of tool 2's target as frame 1
            turns, so that the relative position error decays at ``Kr`` while the pair
            turns instead of lagging by about ``omega_1 x R1 offset / Kr``
            (``docs/math.md#feedforward``). ``False`` (default) is the paper's form; the
            robot experiment files and scenario files turn it on. Calling the task
            (:meth:`__call__`) gives the feedback part only: ``omega_1`` is the controller's
            (the trajectory's own rates are included).
        trajectory: a relative pose trajectory (:mod:`dualarm.references`, in frame 1):
            ``offset(t) = offset + P(t)``, ``Q_rd(t) = Q_m(t) (x) Q_rd``, and its rates are
            fed forward, ``v_rd += [R1 P_dot; R1 omega_m]`` (opening shears, screwing a
            cap). ``None`` (default): the pose stands still in frame 1. Frames only for
            the rotation; points use the position part in the world frame.

    """

    kr: float | tuple[float, ...] = 1.0
    offset: tuple[float, ...] | None = None
    q_rd: tuple[float, float, float, float] = _IDENTITY
    feedforward: bool = False
    trajectory: Any = None

    def __post_init__(self) -> None:
        from dualarm.references import Reference

        object.__setattr__(self, "feedforward", bool(self.feedforward))
        if self.trajectory is not None and not isinstance(self.trajectory, Reference):
            raise InvalidInputError(
                f"trajectory must be a dualarm.references reference (Waypoints, PeriodicPath, "
                f"FunctionReference) or None, got {self.trajectory!r}")
        g = _floats(self.kr, "relative gain kr")
        if len(g) not in (1, 2, 3, 6) or any(v <= 0 for v in g):
            raise InvalidInputError(
                f"relative gain kr must be > 0, a scalar or one per component (n for points, "
                f"6 for frames), got {self.kr!r}")
        object.__setattr__(self, "kr", g[0] if len(g) == 1 else g)
        if self.offset is not None:
            off = _floats(self.offset, "offset")
            if len(off) > 3:
                raise InvalidInputError(f"offset must have at most 3 numbers, got {self.offset!r}")
            object.__setattr__(self, "offset", off)
        q, n = scaled_norm(_floats(self.q_rd, "q_rd"))
        if len(q) != 4 or n < 1e-12:
            raise InvalidInputError(
                f"q_rd must be a non-zero quaternion (w, x, y, z), got {self.q_rd!r}")
        object.__setattr__(self, "q_rd", tuple(c / n for c in q))

    def gains(self, m: int) -> tuple[float, ...]:
        """``kr`` as ``m`` numbers (``m = n`` for points, 6 for frames)."""
        g = (self.kr,) if isinstance(self.kr, float) else tuple(self.kr)  # type: ignore[arg-type]
        if len(g) == 1:
            return g * m
        if len(g) != m:
            raise InvalidInputError(
                f"relative gain kr must be a scalar or {m} numbers, got {self.kr!r}")
        return g

    def offset_for(self, n: int) -> tuple[float, ...]:
        """The offset as ``n`` numbers (zeros if not given)."""
        if self.offset is None:
            return (0.0,) * n
        if len(self.offset) != n:
            raise InvalidInputError(f"offset must have {n} numbers, got {self.offset!r}")
        return tuple(self.offset)

    def fill(self, rec: Any, frames: bool, n: int) -> None:
        """Write this task into a :data:`dualarm.core.types.SCENARIO` record."""
        rec["relative"] = FEEDBACK
        g = self.gains(6 if frames else n)
        rec["kr"] = _pad(g, 6, 1.0)
        rec["offset"] = _pad(self.offset_for(3 if frames else n), 3)
        rec["q_rd"] = self.q_rd
        # with a zero offset the term vanishes: the record keeps the paper's form (and the
        # lane kernel, which has no row for it)
        rec["feedforward"] = self.feedforward and frames and (
            any(rec["offset"] != 0.0) or self.trajectory is not None)

    def __call__(self, t: float, state: PairState) -> Array:
        """Desired relative velocity at ``state``."""
        p1 = np.asarray(state.p1, dtype=np.float64)
        p2 = np.asarray(state.p2, dtype=np.float64)
        if state.q1 is None or state.q2 is None:
            n = p1.size
            if n > 3:
                raise InvalidInputError(f"point pairs have at most 3 dimensions, got {n}")
            off3 = _pad(self.offset_for(n), 3)
            extra = np.zeros(3)
            if self.trajectory is not None:
                g = self.trajectory.sample([t], off3)[0]
                off3, extra = tuple(g[:3]), g[7:10]
            v, _ = _core.feedback_points(tuple(_pad(tuple(p1), 3)), tuple(_pad(tuple(p2), 3)),
                                         _pad(self.gains(n), 3, 1.0), off3)
            return np.asarray(v[:n]) + extra[:n]
        q1 = tuple(float(c) for c in state.q1)
        q2 = tuple(float(c) for c in state.q2)
        off, q_rd = self.offset_for(3), self.q_rd
        rates = None
        if self.trajectory is not None:  # the pose at t, and its rates turned to the world
            g = self.trajectory.sample([t], off, q_rd)[0]
            off, q_rd = tuple(g[:3]), tuple(g[3:7])
            rates = (np.asarray(_core_quat.qrotate(q1, tuple(g[7:10]))),
                     np.asarray(_core_quat.qrotate(q1, tuple(g[10:13]))))
        lin, ang, _, _ = _core.feedback_frames(
            tuple(float(c) for c in p1), q1, tuple(float(c) for c in p2), q2,
            self.gains(6), off, q_rd)
        out = np.asarray(lin + ang)
        if rates is not None:
            out[:3] += rates[0]
            out[3:] += rates[1]
        return out


@dataclass(frozen=True)
class PeriodicRelative:
    """A periodic relative motion, e.g. shears opening and closing.

    ``v_rd(t) = amplitude * 2 pi f cos(2 pi f t + phase)``, so the relative displacement is
    ``amplitude * sin(2 pi f t + phase)`` (m or rad per component, world frame).
    """

    amplitude: tuple[float, ...]
    frequency: float = 0.5
    phase: float = 0.0

    def __post_init__(self) -> None:
        if not (isinstance(self.frequency, (int, float)) and math.isfinite(self.frequency)
                and self.frequency > 0):
            raise InvalidInputError(f"frequency must be > 0 Hz, got {self.frequency!r}")
        if not (isinstance(self.phase, (int, float)) and math.isfinite(self.phase)):
            raise InvalidInputError(f"phase must be a finite number (rad), got {self.phase!r}")
        object.__setattr__(self, "amplitude", _floats(self.amplitude, "amplitude"))

    def fill(self, rec: Any, frames: bool, n: int) -> None:
        """Write this task into a :data:`dualarm.core.types.SCENARIO` record."""
        m = 6 if frames else n
        if len(self.amplitude) != m:
            raise InvalidInputError(
                f"amplitude must have {m} numbers for this plant, got {self.amplitude!r}")
        rec["relative"] = PERIODIC
        amp = self.amplitude if frames else _pad(self.amplitude, 3) + (0.0,) * 3
        rec["amplitude"] = amp
        rec["frequency"] = float(self.frequency)
        rec["phase"] = float(self.phase)

    def __call__(self, t: float, state: PairState) -> Array:
        """Desired relative velocity at time ``t``."""
        f = _core.periodic_factor(float(t), float(self.frequency), float(self.phase))
        return np.asarray(self.amplitude, dtype=np.float64) * f
