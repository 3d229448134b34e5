"""A per-arm frame task: drive one tool to a pose (world frame)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dualarm.control.tasks.base import Task, TickContext, check_weight
from dualarm.errors import InvalidInputError
from dualarm.rotations import Array, quat_conj, quat_mul, quat_normalize, quat_to_rotvec


@dataclass(frozen=True)
class FrameTask(Task):
    """Tool ``arm`` to the pose ``(position, orientation)``: 6 rows ``J_i qdot ~ v``.

    ``v = [k_p (p_t - p_i); k_w Log(Q_t (x) Q_i^-1)]`` (m/s, rad/s; world frame, the
    rotation vector of the shortest rotation from the tool's orientation to the target's), on
    the tool's ``6 x n`` Jacobian ``J_i``. A gain of zero holds that part still.

    Attributes:
        arm: 1 or 2.
        position: target position (m, world).
        orientation: target orientation ``(w, x, y, z)`` (normalised here).
        gain_p: position gain ``k_p`` (1/s); gain_w: orientation gain ``k_w`` (1/s).
        weight: cost weight in the weighted QP.
    """

    arm: int
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    gain_p: float = 1.0
    gain_w: float = 1.0
    weight: float = 1.0
    name: str = "frame"
    _q: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.arm not in (1, 2):
            raise InvalidInputError(f"FrameTask.arm must be 1 or 2, got {self.arm!r}")
        p = np.asarray(self.position, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InvalidInputError(
                f"FrameTask.position must be 3 finite values (m), got {self.position!r}")
        object.__setattr__(self, "_q", quat_normalize(self.orientation, "FrameTask.orientation"))
        for name in ("gain_p", "gain_w", "weight"):
            check_weight(getattr(self, name), name)
        if not (math.isfinite(self.gain_p) and math.isfinite(self.gain_w)):
            raise InvalidInputError("FrameTask gains must be finite")

    def size(self, ctx: TickContext) -> int:
        """Six rows."""
        return 6

    def fill(self, ctx: TickContext, J: Array, v: Array) -> None:
        """``J = [J_i 0]`` and the pose feedback."""
        n = ctx.n
        np.copyto(J[:, :n], ctx.arm_jacobian(self.arm))
        if J.shape[1] > n:
            J[:, n:] = 0.0
        p, q = ctx.tool_pose(self.arm)
        v[:3] = self.gain_p * (np.asarray(self.position) - p)
        v[3:] = self.gain_w * quat_to_rotvec(quat_mul(self._q, quat_conj(q)))
