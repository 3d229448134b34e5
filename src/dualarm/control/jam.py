"""Jam detection for an insertion: no progress while the contact force rises.

A peg jams when it wedges in the hole: the relative task keeps pushing, the contact force
grows, the peg does not go deeper. Left running, the servos push until a force limit, and a
real robot trips or breaks the part. :class:`JamDetector` watches the insertion depth ``z``
(m) and the contact force ``F`` (N) between the parts over a sliding window ``W`` (s) and
reports a jam at time ``t`` when all of these hold:

* the tip is at the hole: within ``capture`` (m) of its axis, and not fully in:
  ``z < depth - tol``;
* no progress: ``z(t) - z(t - W) < min_progress``;
* the contact force is large and rising: ``F(t) > min_force`` and
  ``F(t) - F(t - W) > min_rise``.

The loop that feeds it (:func:`dualarm.control.loops.run_dynamic`) stops the run there and
records why.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from dualarm.errors import InvalidInputError


@dataclass
class JamDetector:
    """A sliding-window jam test (see the module's docstring); units m, N, s."""

    depth: float
    capture: float
    window: float = 0.5
    min_progress: float = 0.5e-3
    min_force: float = 5.0
    min_rise: float = 1.0
    tol: float = 1e-3
    _hist: deque[tuple[float, float, float]] = field(default_factory=deque, repr=False)

    def __post_init__(self) -> None:
        for name in ("depth", "capture", "window", "min_progress", "min_force", "tol"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise InvalidInputError(f"{name} must be a finite number > 0, got {v!r}")
        if not math.isfinite(float(self.min_rise)):
            raise InvalidInputError(f"min_rise must be a finite number (N), got "
                                    f"{self.min_rise!r}")

    def reset(self) -> None:
        """Forget the window (a new run)."""
        self._hist.clear()

    def update(self, t: float, z: float, force: float, lateral: float = 0.0) -> str | None:
        """Feed one tick; returns a one-line description of the jam, or ``None``.

        ``z``: depth (m); ``force``: contact force between the parts (N); ``lateral``: the
        tip's distance from the hole's axis (m).
        """
        h = self._hist
        h.append((t, z, force))
        while h and h[0][0] < t - self.window - 1e-12:
            h.popleft()
        t0, z0, f0 = h[0]
        if (t - t0 < self.window - 1e-9 or z >= self.depth - self.tol
                or not lateral <= self.capture):
            return None
        if z - z0 < self.min_progress and force > self.min_force and force - f0 > self.min_rise:
            return (f"jammed at t = {t:.3f} s: depth {1e3 * z:.1f} mm of {1e3 * self.depth:.0f}, "
                    f"{1e3 * (z - z0):+.2f} mm in {self.window:g} s while the contact force "
                    f"rose {f0:.1f} -> {force:.1f} N")
        return None


__all__ = ["JamDetector"]
