"""Joint acceleration limits ``|qdot - qdot_prev| <= a_max dt``."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualarm.control.limits.base import Limit
from dualarm.control.tasks.base import TickContext
from dualarm.errors import InvalidInputError
from dualarm.rotations import Array


@dataclass(frozen=True)
class JointAccelerationLimit(Limit):
    """``qdot_prev - a_max dt <= qdot <= qdot_prev + a_max dt`` (rad/s^2 limits).

    Applied after the position and velocity limits and kept inside them (``order = 10``):
    when the two disagree (a joint moving fast toward its position limit), safety wins and
    the acceleration bound gives way.

    Attributes:
        a_max: one value for every joint, or ``n`` values (rad/s^2), > 0.
    """

    a_max: float | tuple[float, ...] = 10.0
    order: int = 10
    name: str = "joint_acceleration"

    def __post_init__(self) -> None:
        a = np.atleast_1d(np.asarray(self.a_max, dtype=np.float64))
        if not (np.all(np.isfinite(a)) and np.all(a > 0)):
            raise InvalidInputError(
                f"a_max must be finite and > 0 rad/s^2, got {self.a_max!r}")

    def box(self, ctx: TickContext, lower: Array, upper: Array) -> None:
        """Intersect with the acceleration bounds, clipped into the current box."""
        a = np.asarray(self.a_max, dtype=np.float64)
        if a.ndim and len(a) != ctx.n:
            raise InvalidInputError(
                f"JointAccelerationLimit has {len(a)} values; the model has {ctx.n} joints")
        step = a * ctx.dt
        lo = np.clip(ctx.qdot_prev - step, lower, upper)
        hi = np.clip(ctx.qdot_prev + step, lower, upper)
        lower[:] = lo
        upper[:] = hi
        if not math.isfinite(float(lo.sum() + hi.sum())):  # pragma: no cover - defensive
            raise InvalidInputError("non-finite acceleration bounds")
