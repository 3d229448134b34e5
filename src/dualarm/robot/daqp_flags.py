"""DAQP's exit flags: which mean a solution, and what the others mean.

Shared by the reference IK (:mod:`dualarm.robot.ik`) and the tick's QP
(:mod:`dualarm.robot.qp`); a module of its own so that neither imports the other at import
time (``import dualarm.robot.qp`` first was a circular import).
"""

from __future__ import annotations

#: DAQP exit flags that mean an optimal solution was found (1 optimal, 2 soft optimal).
DAQP_OK = (1, 2)
#: What DAQP's failure exit flags mean.
DAQP_FLAGS = {
    -1: "infeasible",
    -2: "cycling detected",
    -3: "unbounded",
    -4: "iteration limit reached",
    -5: "non-convex problem",
    -6: "initial working set overdetermined",
    -7: "time limit reached",
}


def daqp_reason(flag: int) -> str:
    """Human-readable meaning of a DAQP exit flag (``exit flag N`` if unknown)."""
    return DAQP_FLAGS.get(int(flag), f"exit flag {flag}")
