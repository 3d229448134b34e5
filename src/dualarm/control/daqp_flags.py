"""DAQP's exit flags: which mean a solution, and what the others mean.

Used by the tick's QP (:mod:`dualarm.control.qp`) and the test oracle ``tests/fused_qp.py``;
a module of its own, below both, so that no two modules import each other.
"""

from __future__ import annotations

DAQP_OK = (1, 2)
"""DAQP exit flags that mean an optimal solution was found (1 optimal, 2 soft optimal)."""
DAQP_FLAGS = {
    -1: "infeasible",
    -2: "cycling detected",
    -3: "unbounded",
    -4: "iteration limit reached",
    -5: "non-convex problem",
    -6: "initial working set overdetermined",
    -7: "time limit reached",
}
"""What DAQP's failure exit flags mean."""


def daqp_reason(flag: int) -> str:
    """Human-readable meaning of a DAQP exit flag (``exit flag N`` if unknown)."""
    return DAQP_FLAGS.get(int(flag), f"exit flag {flag}")
