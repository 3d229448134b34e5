"""What a joint-velocity limit is: bounds ``lower <= qdot <= upper`` or rows ``G qdot <= h``.

A **box limit** narrows the per-joint bounds in place (:meth:`Limit.box`); a **row limit**
writes linear inequalities ``G x <= h`` on the QP variable ``x = [qdot; ...]``
(:meth:`Limit.rows`, at most :meth:`Limit.max_rows` of them). Both are evaluated at the
tick's :class:`~dualarm.control.tasks.base.TickContext`. The assembler applies box limits in
the order of their ``order`` attribute (position and velocity before acceleration), so a
later one can stay inside what the earlier ones allow.
"""

from __future__ import annotations

from dualarm.control.tasks.base import TickContext
from dualarm.rotations import Array


class Limit:
    """A limit on the joint velocities (override :meth:`box` and/or :meth:`rows`)."""

    #: Box limits are applied in increasing ``order``.
    order: int = 0
    name: str = "limit"

    def box(self, ctx: TickContext, lower: Array, upper: Array) -> None:
        """Narrow ``lower``/``upper`` (rad/s, length ``n``) in place; default: nothing."""

    def max_rows(self, ctx: TickContext) -> int:
        """Largest number of inequality rows :meth:`rows` may write (fixed for a run)."""
        return 0

    def rows(self, ctx: TickContext, G: Array, h: Array) -> int:
        """Write up to :meth:`max_rows` rows of ``G x <= h``; return how many were written."""
        return 0
