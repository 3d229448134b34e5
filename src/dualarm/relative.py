"""Relative-task generators: ``v_rd = f(t, state)``.

A relative task maps time ``t`` (s) and the pair's state to the desired relative velocity
``v_rd = v2 - v1`` in the **world** frame: an ``n``-vector for point pairs, a twist
``[p_dot; omega]`` (m/s, rad/s) for frame pairs. Any callable ``f(t, state) -> v_rd`` is a
relative task; this module ships the paper's feedback law and a periodic (shears-like) one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from dualarm.errors import InvalidInputError
from dualarm.rotations import Array, quat_conj, quat_mul, quat_positive, quat_rotate


@dataclass(frozen=True)
class PairState:
    """Positions (and, for frames, orientations ``(w, x, y, z)``) of the two end effectors."""

    p1: Array
    p2: Array
    q1: Array | None = None
    q2: Array | None = None


RelativeTask = Callable[[float, PairState], Array]


@dataclass(frozen=True)
class RelativeFeedback:
    """The paper's relative feedback (``relative_control`` and its pose version).

    Points: ``v_rd = Kr (p1 + offset - p2)``. Frames: ``v_rd = Kr [p1 + R1 offset - p2;
    eps_r]`` with ``eps_r`` the vector part of ``Q1 (x) Q_rd (x) Q2^-1`` (shortest path),
    ``Q_rd`` the desired ``Q1^-1 (x) Q2``. With zero offset and identity ``Q_rd`` this is
    exactly the paper's ``v_r = Kr [p1 - p2; eps_r]``, ``Q_r = Q1 (x) Q2^-1``.

    Attributes:
        kr: positive gain (1/s), scalar or one per component.
        offset: desired ``p2 - p1`` expressed in frame 1 (frames) or world (points), m.
        q_rd: desired relative orientation ``Q1^-1 (x) Q2`` (frames only).

    """

    kr: float | tuple[float, ...] = 1.0
    offset: tuple[float, ...] | None = None
    q_rd: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    _gain: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        g = np.atleast_1d(np.asarray(self.kr, dtype=np.float64))
        if not np.all(np.isfinite(g)) or np.any(g <= 0):
            raise InvalidInputError(f"relative gain kr must be finite and > 0, got {self.kr!r}")
        object.__setattr__(self, "_gain", g)

    def __call__(self, t: float, state: PairState) -> Array:
        """Desired relative velocity at ``state``."""
        p1 = np.asarray(state.p1, dtype=np.float64)
        p2 = np.asarray(state.p2, dtype=np.float64)
        off = np.zeros_like(p1) if self.offset is None else np.asarray(self.offset, float)
        m = p1.size if state.q1 is None or state.q2 is None else 6
        if self._gain.size not in (1, m) or off.shape != p1.shape:
            raise InvalidInputError(
                f"relative gain kr must be a scalar or {m} numbers and offset {p1.size} "
                f"numbers, got kr={self.kr!r}, offset={self.offset!r}")
        if state.q1 is None or state.q2 is None:
            return self._gain * (p1 + off - p2)
        target = p1 + quat_rotate(state.q1, off)
        qe = quat_positive(quat_mul(quat_mul(state.q1, np.asarray(self.q_rd)),
                                    quat_conj(state.q2)))
        return self._gain * np.concatenate([target - p2, qe[1:]])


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
        if not (math.isfinite(self.frequency) and self.frequency > 0):
            raise InvalidInputError(f"frequency must be > 0 Hz, got {self.frequency!r}")
        if not np.all(np.isfinite(self.amplitude)):
            raise InvalidInputError(f"amplitude must be finite, got {self.amplitude!r}")

    def __call__(self, t: float, state: PairState) -> Array:
        """Desired relative velocity at time ``t``."""
        w = 2.0 * math.pi * self.frequency
        return np.asarray(self.amplitude, dtype=np.float64) * (w * math.cos(w * t + self.phase))
