"""The joint-space QP's configuration: weights, limit handling, solver (:class:`IKConfig`).

Also the robot's joint limits as the QP takes them (:class:`JointLimits`,
:func:`make_limits`). The QP itself is assembled and solved by
:class:`dualarm.control.qp.Assembler` from the task levels and limits that
:func:`dualarm.control.controller.task_levels` and :func:`~dualarm.control.controller.limit_list`
build from a controller; the guide's robot page and ``docs/math.md#jacobian`` describe it.
Units: joint positions rad, joint velocities rad/s, distances m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from dualarm.errors import InvalidInputError
from dualarm.rotations import Array


class JointLimits(NamedTuple):
    """Joint position limits ``q_min, q_max`` (rad), velocity limits ``v_max`` (rad/s).

    ``v_neg = -v_max`` and ``q_range = [q_min; q_max]`` (2, n) are stored to save work per
    tick; build with
    :func:`make_limits` (validated) or :meth:`from_model`.
    """

    q_min: Array
    q_max: Array
    v_max: Array
    v_neg: Array
    q_range: Array

    @classmethod
    def from_model(cls, dm: Any) -> JointLimits:
        """Read ``q_min``, ``q_max``, ``v_max`` from a :class:`DualArmModel`-like object."""
        return make_limits(dm.q_min, dm.q_max, dm.v_max)


def make_limits(q_min: ArrayLike, q_max: ArrayLike, v_max: ArrayLike) -> JointLimits:
    """Validated :class:`JointLimits`: finite, ``q_min < q_max`` and ``v_max > 0``.

    Raises:
        InvalidInputError: on mismatched shapes, non-finite values, ``q_min >= q_max`` or
            ``v_max <= 0``.

    """
    lo = np.array(q_min, dtype=np.float64).ravel()
    hi = np.array(q_max, dtype=np.float64).ravel()
    vm = np.array(v_max, dtype=np.float64).ravel()
    if not lo.shape == hi.shape == vm.shape:
        raise InvalidInputError(
            f"q_min, q_max, v_max must have one entry per joint, got shapes "
            f"{lo.shape}, {hi.shape}, {vm.shape}"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(np.isfinite(vm))):
        raise InvalidInputError(f"joint limits must be finite, got q_min={lo.tolist()}, "
                                f"q_max={hi.tolist()}, v_max={vm.tolist()}")
    if np.any(lo >= hi):
        bad = np.flatnonzero(lo >= hi)
        raise InvalidInputError(
            f"q_min must be < q_max; violated at joints {bad.tolist()} (q_min "
            f"{lo[bad].tolist()}, q_max {hi[bad].tolist()})")
    if np.any(vm <= 0):
        raise InvalidInputError(f"v_max must be > 0 rad/s, got {vm.tolist()}")
    return JointLimits(lo, hi, vm, -vm, np.stack([lo, hi]))


@dataclass(frozen=True)
class IKConfig:
    """Weights and limit handling of the joint-space QP (see the module docstring).

    Attributes:
        relative_weight: ``w_r`` of the soft relative task (ignored if ``hard_relative``).
        absolute_weight: ``w_a`` of the absolute task.
        damping: Levenberg-Marquardt damping ``lambda`` (> 0 keeps ``H`` definite).
        posture_weight: ``w_q`` of the posture task (0 disables it).
        posture_gain: ``k_q`` (1/s), posture velocity ``k_q (q_home - q)`` (also of the
            null-space posture task).
        null_posture_weight: weight of the null-space posture task of the weighted QP
            (:class:`~dualarm.control.tasks.NullSpacePostureTask`: ``k_q (q_home - q)``
            projected onto the null space of ``[J_r; J_a]``, so it does not bias the
            cooperative tasks); 0 disables it. On by default: without it an arm that was
            stretched toward an unreachable target can fold into a joint limit and stay
            there (docs/guide/reliability.md, faults). Ignored by ``hierarchical`` (whose posture
            level is ``posture_weight``).
        limit_gain: ``g`` in ``(0, 1]``: fraction of the distance to a position limit that
            may be covered in one tick.
        hard_relative: make the relative task an equality constraint instead of a cost.
        hierarchical: strict priorities (limits, then relative, then absolute, then
            posture) instead of weights (:mod:`dualarm.control.qp`).
        level_damping: damping of a hierarchy level that cannot be met, relative to the
            level's smallest task weight (> 0): one value per level, the last one repeated
            for deeper levels. Default ``(0.1, 1e-3)``: measured on
            ``examples/robot_collision.toml`` with ``hierarchical``, a blocked first level
            with ``1e-4`` lets the wrists chatter (+-0.35 rad/s from tick to tick), with
            ``0.1`` not (0.007 rad/s, as the weighted QP); on the far goal, a blocked
            absolute level with ``1e-2`` ends 57 mm from the goal, with ``1e-3`` 25 mm (as
            the weighted QP).
        solver: ``"daqp"`` or any ``qpsolvers`` backend (weighted QP only).
        collision: velocity-damper collision avoidance on the model's default geom pairs
            (arm-arm and arm-table, :func:`dualarm.robot.collision.default_pairs`).
        collision_margin: distance (m) the damper keeps between the geoms of a pair.
        collision_detection: distance (m) below which a pair gets a constraint row.
        collision_gain: fraction of ``d - margin`` that one tick may close, in ``(0, 1]``.
        acceleration_limit: joint acceleration limit (rad/s^2) or ``None`` for none.

    """

    relative_weight: float = 1e3
    absolute_weight: float = 1.0
    damping: float = 1e-6
    posture_weight: float = 0.0
    posture_gain: float = 1.0
    null_posture_weight: float = 1e-4
    limit_gain: float = 0.95
    hard_relative: bool = False
    hierarchical: bool = False
    level_damping: float | tuple[float, ...] = (0.1, 1e-3)
    solver: str = "daqp"
    collision: bool = False
    collision_margin: float = 0.01
    collision_detection: float = 0.10
    collision_gain: float = 0.05
    acceleration_limit: float | None = None

    def __post_init__(self) -> None:
        for name in ("relative_weight", "absolute_weight", "damping", "posture_weight",
                     "posture_gain", "null_posture_weight"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0):
                raise InvalidInputError(f"{name} must be finite and >= 0, got {v!r}")
        if not 0.0 < float(self.limit_gain) <= 1.0:
            raise InvalidInputError(f"limit_gain must be in (0, 1], got {self.limit_gain!r}")
        if float(self.absolute_weight) + float(self.damping) <= 0.0:
            raise InvalidInputError("absolute_weight + damping must be > 0 (H definite)")
        if self.hierarchical and self.hard_relative:
            raise InvalidInputError(
                "hard_relative applies to the weighted QP; in the hierarchical QP the "
                "relative task is already a strict level (set hard_relative = false)")
        lds = (self.level_damping if isinstance(self.level_damping, (tuple, list))
               else (self.level_damping,))
        if not lds or not all(math.isfinite(float(v)) and float(v) > 0.0 for v in lds):
            raise InvalidInputError(
                f"level_damping must be one or more finite values > 0, got {self.level_damping!r}")
        object.__setattr__(self, "level_damping", tuple(float(v) for v in lds))
        for name in ("collision_margin", "collision_detection"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0):
                raise InvalidInputError(f"{name} must be finite and >= 0 m, got {v!r}")
        if not float(self.collision_detection) > float(self.collision_margin):
            raise InvalidInputError(
                f"collision_detection ({self.collision_detection!r} m) must exceed "
                f"collision_margin ({self.collision_margin!r} m)")
        if not 0.0 < float(self.collision_gain) <= 1.0:
            raise InvalidInputError(
                f"collision_gain must be in (0, 1], got {self.collision_gain!r}")
        a = self.acceleration_limit
        if a is not None and not (math.isfinite(float(a)) and float(a) > 0.0):
            raise InvalidInputError(
                f"acceleration_limit must be > 0 rad/s^2 or None, got {a!r}")
        from dualarm.control.qp import check_solver

        check_solver(self.solver, self.hierarchical)


__all__ = ["IKConfig", "JointLimits", "make_limits"]
