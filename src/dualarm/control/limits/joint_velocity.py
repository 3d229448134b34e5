"""Joint velocity limits ``|qdot| <= v_max``."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dualarm.control.limits.base import Limit
from dualarm.control.tasks.base import TickContext
from dualarm.control.tasks.kernels import symmetric_box
from dualarm.errors import InvalidInputError
from dualarm.rotations import Array


@dataclass(frozen=True)
class JointVelocityLimit(Limit):
    """``-v_max <= qdot <= v_max`` (rad/s); ``v_max = None`` uses the model's."""

    v_max: tuple[float, ...] | None = None
    name: str = "joint_velocity"
    _cache: dict[int, Array] = field(default_factory=dict, init=False, repr=False,
                                     compare=False)

    def __post_init__(self) -> None:
        if self.v_max is not None:
            v = np.asarray(self.v_max, dtype=np.float64)
            if not (np.all(np.isfinite(v)) and np.all(v > 0)):
                raise InvalidInputError(f"v_max must be finite and > 0 rad/s, got {self.v_max!r}")

    def box(self, ctx: TickContext, lower: Array, upper: Array) -> None:
        """Intersect with ``[-v_max, v_max]``."""
        symmetric_box(self._limits(ctx), lower, upper)

    def _limits(self, ctx: TickContext) -> Array:
        """``v_max`` (rad/s) for ``ctx``'s model (validated, cached)."""
        v = self._cache.get(id(ctx.dm))
        if v is None:
            v = np.array(ctx.dm.v_max if self.v_max is None else self.v_max, dtype=np.float64)
            if len(v) != ctx.n:
                raise InvalidInputError(
                    f"JointVelocityLimit has {len(v)} values; the model has {ctx.n} joints")
            self._cache.clear()
            self._cache[id(ctx.dm)] = v
        return v
