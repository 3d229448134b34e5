"""More ways to choose alpha on a robot: by the QP itself, or from the arms' manipulability.

Both replace the laws' state ``z`` (the controller's laws must be fixed, e.g.
:func:`dualarm.laws.symmetric`); ``alpha`` is then recomputed every tick, with no memory.

* :class:`QPAlpha`: ``u = alpha - 1/2`` (translation and rotation) are decision variables
  of the joint-velocity QP, bounded to ``[-1/2, 1/2]``. The absolute task becomes
  ``J_a qdot - [u_p p_rd; u_w w_rd] ~ v_ad`` (the ECTS disturbance term, linear in ``u``),
  and the cost gets ``1/2 rho_p u_p^2 - c_p u_p + 1/2 rho_w u_w^2 - c_w u_w``. The linear term
  is the part of ``dV/dt`` that ``alpha`` controls (``dV/dt = -e^T K e - u_p c_p - u_w c_w``
  when both tasks are met, with the couplings ``c_p = e_p . p_rd``, ``c_w = eps_e . w_rd``),
  the quadratic one keeps ``alpha`` near the symmetric split when the couplings are small:
  where the tasks are compatible ``u = clip(c / rho, -1/2, 1/2)``, where the limits bind the
  QP trades ``alpha`` against the residuals. ``rho`` has the units of ``c`` (m^2/s and
  1/s).
* :class:`ManipulabilityRatio`: a baseline heuristic. The arm that can move more easily does
  more of the relative motion: with ``w_i = sqrt(det(J_i J_i^T))`` of arm ``i``'s own columns
  (translational rows for ``alpha_p``, rotational rows for ``alpha_w``),
  ``alpha = w2 / (w1 + w2)`` (``alpha = 1``: arm 2 performs the whole relative motion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualarm.errors import InvalidInputError
from dualarm.rotations import Array


@dataclass(frozen=True)
class QPAlpha:
    """``alpha_p``, ``alpha_w`` chosen by the QP each tick (see the module docstring).

    Attributes:
        rho_p: translation regulariser (m^2/s), > 0.
        rho_w: rotation regulariser (1/s), > 0.
    """

    rho_p: float = 0.2
    rho_w: float = 0.5
    name: str = "qp"

    def __post_init__(self) -> None:
        for n in ("rho_p", "rho_w"):
            v = float(getattr(self, n))
            if not (math.isfinite(v) and v > 0.0):
                raise InvalidInputError(f"QPAlpha.{n} must be finite and > 0, got {v!r}")


@dataclass(frozen=True)
class ManipulabilityRatio:
    """``alpha = w2 / (w1 + w2)`` from the two arms' manipulabilities, each tick."""

    name: str = "manipulability"

    @staticmethod
    def alphas(J1: Array, J2: Array, arm1: slice, arm2: slice) -> tuple[float, float]:
        """``(alpha_p, alpha_w)`` from the ``6 x n`` tool Jacobians and the arms' columns."""
        out = []
        for rows in (slice(0, 3), slice(3, 6)):
            a = J1[rows, arm1]
            b = J2[rows, arm2]
            w1 = math.sqrt(max(float(np.linalg.det(a @ a.T)), 0.0))
            w2 = math.sqrt(max(float(np.linalg.det(b @ b.T)), 0.0))
            out.append(0.5 if w1 + w2 <= 0.0 else w2 / (w1 + w2))
        return out[0], out[1]


Cooperation = QPAlpha | ManipulabilityRatio
