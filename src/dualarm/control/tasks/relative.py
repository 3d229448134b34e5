"""The relative task: ``J_r qdot = v_rd`` (how the hands move with respect to each other)."""

from __future__ import annotations

from dataclasses import dataclass

from dualarm.control.tasks.base import Task, TickContext, check_weight
from dualarm.control.tasks.kernels import copy_rows
from dualarm.rotations import Array


@dataclass(frozen=True)
class RelativeTask(Task):
    """The relative task ``J_r qdot ~ v_rd`` (6 rows).

    ``J_r = J2 - J1`` (world frame); ``v_rd`` is the desired relative twist ``v2 - v1`` of
    the controller's relative task (m/s, rad/s).

    Attributes:
        weight: cost weight in the weighted QP (``1e3`` by default, so that the mating wins
            over the absolute motion when the two conflict).
        hard: in the weighted QP, an equality constraint instead of a cost (the QP is then
            infeasible whenever the limits cannot realise ``v_rd``: prefer a hierarchy).
    """

    weight: float = 1e3
    hard: bool = False
    name: str = "relative"

    def __post_init__(self) -> None:
        check_weight(self.weight)

    def size(self, ctx: TickContext) -> int:
        """Six rows."""
        return 6

    def fill(self, ctx: TickContext, J: Array, v: Array) -> None:
        """``J = [J_r 0]``, ``v = v_rd``."""
        copy_rows(J, ctx.J_r, v, ctx.v_rd, ctx.n)
