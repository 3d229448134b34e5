"""The case study's plant: two holonomic points in ``R^n`` (paper ``point_system``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from dualarm.rotations import Array


@dataclass(frozen=True)
class PointPair:
    """``p1_dot = v1``, ``p2_dot = v2`` (m/s, world frame)."""

    def derivative(self, v1: ArrayLike, v2: ArrayLike) -> tuple[Array, Array]:
        """State rates ``(p1_dot, p2_dot)``."""
        return np.asarray(v1, dtype=np.float64), np.asarray(v2, dtype=np.float64)

    def step(
        self, p1: ArrayLike, p2: ArrayLike, v1: ArrayLike, v2: ArrayLike, dt: float
    ) -> tuple[Array, Array]:
        """Exact advance over ``dt`` seconds with the velocities held constant."""
        return (np.asarray(p1) + dt * np.asarray(v1), np.asarray(p2) + dt * np.asarray(v2))
