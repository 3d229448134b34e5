"""What a joint-velocity task is, and what it reads at a control tick.

A **task** asks for ``J x ~ v``: ``m`` rows of a Jacobian ``J`` (``m x n_var``, the decision
variable ``x`` being the ``n`` joint velocities ``qdot`` (rad/s), optionally followed by the
cooperation variables of :class:`~dualarm.control.tasks.absolute.AbsoluteTask`) and a desired
velocity ``v`` (world frame, ``[p_dot; omega]`` in m/s and rad/s, or rad/s per joint). In the
weighted QP it is the cost ``1/2 w |J x - v|^2``; in the hierarchical QP its rows are one
level (or part of one) solved as exactly as the levels above allow.

A :class:`JointTask` is the special case ``J = [I 0]`` (one row per joint); the weighted
assembler adds it as ``w I`` to the Hessian without forming the rows.

Tasks are frozen configuration; per-tick data come from the :class:`TickContext`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any

import numpy as np

from dualarm.errors import InvalidInputError
from dualarm.rotations import Array

if TYPE_CHECKING:  # pragma: no cover
    import mujoco


class TickContext:
    """The state of one control tick, as tasks and limits read it (views, valid for a tick).

    Attributes:
        dm: the two-arm model (:class:`~dualarm.robot.model.DualArmModel`).
        model: its ``MjModel``; ``data``: an ``MjData`` after ``mj_kinematics`` and
            ``mj_comPos`` at ``q``.
        n: number of controlled joints; ``n_var``: number of QP variables (``n`` plus the
            cooperation variables, if any).
        t: time (s); ``dt``: control period (s); ``q``: joints (rad);
            ``qdot_prev``: the joint velocities commanded at the previous tick (rad/s).
        J_r, v_rd: relative Jacobian ``J2 - J1`` (``6 x n``) and desired relative twist.
        J_a, v_a: exact CTS absolute Jacobian and the absolute twist to track,
            ``v_a* = (Lambda(alpha) - I/2) v_rd + v_ad`` at the tick's ``alpha``.
        v_ad: the absolute feedback command ``[Kp e_p; Kw eps_e]`` (with compensation if
            configured), the part of ``v_a*`` that does not depend on ``alpha``.
        info: the :data:`~dualarm.control.tick_types.TICK_INFO` record (tool poses, errors,
            couplings, alphas).
        alpha_variables: the QP chooses ``alpha_p, alpha_w`` (variables ``n`` and ``n + 1``).
    """

    def __init__(self, dm: Any, data: mujoco.MjData, n_var: int, jac: Array, dof: Any,
                 J: Array, b: Array, v_ad: Array, info: Any, dt: float) -> None:
        self.dm = dm
        self.model = dm.model
        self.data = data
        self.n = int(len(dof))
        self.n_var = int(n_var)
        self.alpha_variables = n_var > self.n
        self.dt = float(dt)
        self.t = 0.0
        self.q: Array = np.zeros(self.n)
        self.qdot_prev: Array = np.zeros(self.n)
        self.J_r = J[:6]
        self.J_a = J[6:]
        self.v_rd = b[:6]
        self.v_a = b[6:]
        self.v_ad = v_ad
        self.info = info
        self._jac = jac
        self._dof = dof
        self._arm: list[Array | None] = [None, None]

    def begin(self, t: float, q: Array, qdot_prev: Array) -> None:
        """Start a tick (the tick calls this after the kinematics)."""
        self.t = t
        self.q = q
        self.qdot_prev = qdot_prev
        self._arm[0] = self._arm[1] = None

    def arm_jacobian(self, arm: int) -> Array:
        """``6 x n`` Jacobian ``[J_v; J_w]`` of tool ``arm`` (1 or 2), world frame (cached)."""
        if arm not in (1, 2):
            raise InvalidInputError(f"arm must be 1 or 2, got {arm!r}")
        j = self._arm[arm - 1]
        if j is None:
            j = self._jac[arm - 1][:, self._dof]
            self._arm[arm - 1] = j
        return j

    def tool_pose(self, arm: int) -> tuple[Array, Array]:
        """Position (m) and orientation ``(w, x, y, z)`` of tool ``arm`` (1 or 2)."""
        if arm not in (1, 2):
            raise InvalidInputError(f"arm must be 1 or 2, got {arm!r}")
        info = self.info
        return (info["p1"], info["q1"]) if arm == 1 else (info["p2"], info["q2"])


def check_weight(value: float, name: str = "weight") -> float:
    """``value`` as a finite float ``>= 0``, else :class:`InvalidInputError`."""
    v = float(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise InvalidInputError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


class Task(ABC):
    """A velocity task ``J x ~ v`` of :attr:`rows` rows (see the module docstring).

    Subclasses set ``weight`` (used by the weighted QP; within a hierarchy level the rows are
    scaled by ``sqrt(weight)``) and implement :meth:`size` and :meth:`fill`.
    """

    weight: float = 1.0
    name: str = "task"

    @abstractmethod
    def size(self, ctx: TickContext) -> int:
        """Number of rows ``m`` (fixed for a run)."""

    @abstractmethod
    def fill(self, ctx: TickContext, J: Array, v: Array) -> None:
        """Write the ``m x n_var`` Jacobian into ``J`` and the target into ``v`` (in place).

        ``J`` arrives zeroed in the columns a task does not own only at the first tick:
        write every entry the task uses, each tick.
        """

    def add_weighted(self, ctx: TickContext, J: Array, v: Array, H: Array, c: Array) -> None:
        """Optional, weighted QP: write the rows (as :meth:`fill`) and add the cost to ``H``, ``c``.

        The cost is ``w J^T J`` on ``H`` and ``-w J^T v`` on ``c`` (or an equivalent one the
        task documents).

        For a task whose rows have a structure that makes this cheaper than the weighted
        QP's dense sum over rows; the weighted QP then calls this instead of :meth:`fill`.
        Not overridden (the default), the assembler fills and sums the rows itself.
        """
        raise NotImplementedError


class JointTask(Task):
    """A task on the joint velocities themselves: ``qdot ~ v`` (``J = [I 0]``)."""

    def size(self, ctx: TickContext) -> int:
        """One row per controlled joint."""
        return ctx.n

    @abstractmethod
    def target(self, ctx: TickContext, v: Array) -> None:
        """Write the desired joint velocities (rad/s) into ``v`` (length ``n``)."""

    def fill(self, ctx: TickContext, J: Array, v: Array) -> None:
        """Identity rows and :meth:`target`."""
        J[:, : ctx.n] = np.eye(ctx.n)
        J[:, ctx.n:] = 0.0
        self.target(ctx, v)
