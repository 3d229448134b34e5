"""Joint position limits as velocity bounds."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dualarm.control.limits.base import Limit
from dualarm.control.tasks.base import TickContext
from dualarm.control.tasks.kernels import position_box
from dualarm.errors import InvalidInputError
from dualarm.rotations import Array


@dataclass(frozen=True)
class JointPositionLimit(Limit):
    """``g (q_min - q)/dt <= qdot <= g (q_max - q)/dt`` with ``0 < g <= 1``.

    With the exact integration ``q+ = q + qdot dt`` the next configuration stays inside the
    limits whenever the current one is; a joint outside is pulled back.

    Attributes:
        gain: ``g``, the fraction of the distance to a limit that one tick may cover.
        q_min, q_max: limits (rad), ``n`` values each, or ``None`` for the model's.
    """

    gain: float = 0.95
    q_min: tuple[float, ...] | None = None
    q_max: tuple[float, ...] | None = None
    name: str = "joint_position"
    _cache: dict[int, tuple[Array, Array]] = field(default_factory=dict, init=False,
                                                   repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gain) and 0.0 < self.gain <= 1.0):
            raise InvalidInputError(
                f"JointPositionLimit.gain must be in (0, 1], got {self.gain!r}")
        if (self.q_min is None) != (self.q_max is None):
            raise InvalidInputError("give both q_min and q_max, or neither (the model's)")
        if self.q_min is not None and self.q_max is not None:
            lo, hi = np.asarray(self.q_min, float), np.asarray(self.q_max, float)
            if lo.shape != hi.shape or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
                raise InvalidInputError("q_min and q_max must be finite and of equal length")
            if np.any(lo >= hi):
                bad = np.flatnonzero(lo >= hi).tolist()
                raise InvalidInputError(f"q_min must be < q_max; violated at joints {bad}")

    def box(self, ctx: TickContext, lower: Array, upper: Array) -> None:
        """Intersect with the position bounds."""
        lo, hi = self._limits(ctx)
        position_box(ctx.q, lo, hi, self.gain / ctx.dt, lower, upper)

    def _limits(self, ctx: TickContext) -> tuple[Array, Array]:
        c = self._cache.get(id(ctx.dm))
        if c is None:
            dm = ctx.dm
            lo = np.array(dm.q_min if self.q_min is None else self.q_min, dtype=np.float64)
            hi = np.array(dm.q_max if self.q_max is None else self.q_max, dtype=np.float64)
            if len(lo) != ctx.n:
                raise InvalidInputError(
                    f"JointPositionLimit has {len(lo)} values; the model has {ctx.n} joints")
            self._cache.clear()
            c = self._cache[id(ctx.dm)] = (lo, hi)
        return c
