"""Collision avoidance as velocity-damper inequalities (Faverjon-Tournassoud).

For every monitored geom pair closer than the detection distance ``d_i`` (m), one row
``d_dot >= -gain (d - d_s) / dt`` with ``d_dot = n^T (J_p(x2) - J_p(x1)) qdot`` the rate of
MuJoCo's signed distance between the two geoms (``mj_geomDistance``; nearest points ``x1``,
``x2``, normal ``n``): the geometry and its Jacobian are :mod:`dualarm.robot.collision`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dualarm.control.limits.base import Limit
from dualarm.control.tasks.base import TickContext
from dualarm.errors import InvalidInputError
from dualarm.robot.collision import CollisionModel, GeomPairs, default_pairs
from dualarm.rotations import Array


@dataclass(frozen=True, eq=False)
class CollisionLimit(Limit):
    """Keep the monitored geom pairs at least ``margin`` apart.

    Attributes:
        pairs: the geom pairs (:class:`~dualarm.robot.collision.GeomPairs`), or ``None`` for
            the model's defaults (arm-arm and arm-table,
            :func:`~dualarm.robot.collision.default_pairs`).
        margin: ``d_s`` (m), the distance kept.
        detection: ``d_i`` (m), pairs farther than this write no row.
        gain: fraction of ``d - d_s`` one tick may close, in ``(0, 1]``.
    """

    pairs: GeomPairs | None = None
    margin: float = 0.01
    detection: float = 0.10
    gain: float = 0.05
    name: str = "collision"
    _cache: dict[int, Any] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.margin) and self.margin >= 0.0):
            raise InvalidInputError(f"CollisionLimit.margin must be >= 0 m, got {self.margin!r}")
        if not (math.isfinite(self.detection) and self.detection > self.margin):
            raise InvalidInputError(
                f"CollisionLimit.detection must exceed margin = {self.margin!r} m, got "
                f"{self.detection!r}")
        if not (math.isfinite(self.gain) and 0.0 < self.gain <= 1.0):
            raise InvalidInputError(f"CollisionLimit.gain must be in (0, 1], got {self.gain!r}")

    def geometry(self, dm: Any) -> CollisionModel:
        """The :class:`CollisionModel` of ``dm`` (built once per model)."""
        cm = self._cache.get(id(dm))
        if cm is None or cm.dm is not dm:
            pairs = default_pairs(dm) if self.pairs is None else self.pairs
            cm = CollisionModel(dm, pairs, detection_distance=self.detection)
            self._cache.clear()
            self._cache[id(dm)] = cm
        return cm

    def max_rows(self, ctx: TickContext) -> int:
        """One row per monitored pair, at most."""
        return len(self.geometry(ctx.dm).pairs)

    def rows(self, ctx: TickContext, G: Array, h: Array) -> int:
        """The damper rows of the pairs within ``detection``."""
        cm = self.geometry(ctx.dm)
        n = ctx.n
        if G.shape[1] == n:
            return cm.rows(ctx.data, None, self.margin, self.gain, ctx.dt, G, h)
        buf = np.zeros((G.shape[0], n))
        k = cm.rows(ctx.data, None, self.margin, self.gain, ctx.dt, buf, h)
        G[:k, :n] = buf[:k]
        G[:k, n:] = 0.0
        return int(k)
