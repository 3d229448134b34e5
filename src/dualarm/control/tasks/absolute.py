"""The absolute task: ``J_a qdot = v_a*`` (where the pair goes), with the ECTS disturbance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualarm.control.tasks.base import Task, TickContext, check_weight
from dualarm.control.tasks.kernels import copy_rows
from dualarm.rotations import Array


@dataclass(frozen=True)
class AbsoluteTask(Task):
    """``J_a qdot ~ v_a*``: 6 rows on the exact CTS absolute Jacobian (world frame).

    ``v_a* = (Lambda(alpha_p, alpha_w) - I/2) v_rd + v_ad``: the motion of the symmetric (CTS)
    absolute frame when the relative motion is split by ``alpha`` (paper ``vr_disturbance``,
    ``docs/math.md#erratum-2`` for the exact ``J_a``), so that when the relative and
    absolute tasks are met the task-space analysis of the paper, and its Lyapunov function, hold.

    When the controller's cooperation is chosen by the QP (:class:`QPAlpha`), the variables
    ``u_p = alpha_p - 1/2`` and ``u_w = alpha_w - 1/2`` (columns ``n`` and ``n + 1``) enter the
    rows: ``J_a qdot - [u_p p_rd; u_w w_rd] ~ v_ad``.

    Attributes:
        weight: cost weight in the weighted QP.
    """

    weight: float = 1.0
    name: str = "absolute"

    def __post_init__(self) -> None:
        check_weight(self.weight)

    def size(self, ctx: TickContext) -> int:
        """Six rows."""
        return 6

    def fill(self, ctx: TickContext, J: Array, v: Array) -> None:
        """``J = [J_a 0]``, ``v = v_a*``; or, with alpha variables, ``[J_a -P]``, ``v_ad``."""
        n = ctx.n
        if ctx.alpha_variables:
            np.copyto(J[:, :n], ctx.J_a)
            J[:, n:] = 0.0
            J[:3, n] = -ctx.v_rd[:3]
            J[3:, n + 1] = -ctx.v_rd[3:]
            np.copyto(v, ctx.v_ad)
        else:
            copy_rows(J, ctx.J_a, v, ctx.v_a, n)
