"""Joint-space tasks: posture (toward a configuration) and damping (toward rest)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualarm.control.tasks.base import JointTask, TickContext, check_weight
from dualarm.errors import InvalidInputError
from dualarm.rotations import Array


@dataclass(frozen=True)
class PostureTask(JointTask):
    """``qdot ~ k (q_t - q)``: pull every joint toward ``q_t`` (default: the model's home).

    Attributes:
        gain: ``k`` (1/s).
        weight: cost weight (small: a posture task only uses what the others leave).
        target_q: ``q_t`` (rad), ``n`` values, or ``None`` for the model's home.
    """

    gain: float = 1.0
    weight: float = 1e-3
    target_q: tuple[float, ...] | None = None
    name: str = "posture"

    def __post_init__(self) -> None:
        check_weight(self.gain, "gain")
        check_weight(self.weight)
        if self.target_q is not None and not np.all(np.isfinite(self.target_q)):
            raise InvalidInputError(f"PostureTask.target_q must be finite, got {self.target_q!r}")

    def target(self, ctx: TickContext, v: Array) -> None:
        """``k (q_t - q)``."""
        qt = ctx.dm.q_home if self.target_q is None else np.asarray(self.target_q)
        if len(qt) != ctx.n:
            raise InvalidInputError(
                f"PostureTask.target_q has {len(qt)} values; the model has {ctx.n} joints")
        np.subtract(qt, ctx.q, out=v)
        v *= self.gain


@dataclass(frozen=True)
class DampingTask(JointTask):
    """``qdot ~ 0``: Levenberg-Marquardt damping, ``1/2 w |qdot|^2`` (keeps the QP definite)."""

    weight: float = 1e-6
    name: str = "damping"

    def __post_init__(self) -> None:
        check_weight(self.weight)

    def target(self, ctx: TickContext, v: Array) -> None:
        """Zero."""
        v[:] = 0.0
