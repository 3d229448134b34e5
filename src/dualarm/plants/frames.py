"""The dual-arm plant: two rigid end-effector frames moving with commanded world twists."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from dualarm.rotations import Array, quat_from_rotvec, quat_mul


def _quat_rate(q: Array, omega: Array) -> Array:
    """``Q_dot = 1/2 [0, omega] (x) Q`` for a world-frame angular velocity (rad/s)."""
    zero = np.zeros(omega.shape[:-1] + (1,))
    return 0.5 * quat_mul(np.concatenate([zero, omega], -1), q)


@dataclass(frozen=True)
class FramePair:
    """Two frames ``(p_i, Q_i)`` with twists ``v_i = [p_dot; omega]`` in the world frame.

    Quaternions are ``(w, x, y, z)``. :meth:`step` is exact on the manifold for constant
    twists: ``Q+ = Exp(omega dt) (x) Q``, so unit quaternions stay unit to round-off.
    """

    def derivative(
        self, q1: ArrayLike, q2: ArrayLike, v1: ArrayLike, v2: ArrayLike
    ) -> tuple[Array, Array, Array, Array]:
        """State rates ``(p1_dot, p2_dot, Q1_dot, Q2_dot)``."""
        v1 = np.asarray(v1, dtype=np.float64)
        v2 = np.asarray(v2, dtype=np.float64)
        return (v1[..., :3], v2[..., :3], _quat_rate(np.asarray(q1), v1[..., 3:]),
                _quat_rate(np.asarray(q2), v2[..., 3:]))

    def step(
        self,
        p1: ArrayLike,
        q1: ArrayLike,
        p2: ArrayLike,
        q2: ArrayLike,
        v1: ArrayLike,
        v2: ArrayLike,
        dt: float,
    ) -> tuple[Array, Array, Array, Array]:
        """Exact advance over ``dt`` seconds with both twists held constant."""
        v1 = np.asarray(v1, dtype=np.float64)
        v2 = np.asarray(v2, dtype=np.float64)
        return (
            np.asarray(p1) + dt * v1[..., :3],
            quat_mul(quat_from_rotvec(dt * v1[..., 3:]), q1),
            np.asarray(p2) + dt * v2[..., :3],
            quat_mul(quat_from_rotvec(dt * v2[..., 3:]), q2),
        )
