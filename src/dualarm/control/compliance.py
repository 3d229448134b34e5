"""A compliant relative task: an admittance on the relative reference, driven by the squeeze.

When both hands hold one part, the relative task fixes where hand 2 is with respect to hand 1;
any disagreement between that and the part (the hands' tracking errors differ, the grasp
yields, the part is not the size the task assumed) is taken up by the part as an internal
wrench: the hands squeeze it or pull it apart. :class:`RelativeAdmittance` lets the relative
reference give way to the measured internal force (the passive role the paper gives a slave
arm that "complies to contact forces"):

``d(delta)/dt = c R_1^T f_int - delta / tau``, ``|delta| <= delta_max``,

with ``delta`` (m, frame 1) the shift of the relative position reference (the offset ``o``
becomes ``o + delta``), ``f_int`` the internal force of hand 1 (N, world,
:func:`dualarm.robot.wrench.internal_wrench`: positive along the line from hand 1 to hand 2
when the hands push the part together), ``c`` the admittance (m/s per N) and ``tau`` (s) an
optional leak back to the nominal reference (``inf``: none, the admittance integrates the
force to zero). Hand 2's target moves away from hand 1 when the part is squeezed and toward it
when it is stretched, until the internal force is gone. Internal torques are not used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dualarm.errors import InvalidInputError
from dualarm.rotations import Array


@dataclass
class RelativeAdmittance:
    """State and law of the relative-reference admittance (see the module's docstring).

    Attributes:
        gain: ``c`` (m/s per N), > 0.
        leak: ``tau`` (s), > 0; ``inf`` for none.
        max_shift: ``delta_max`` (m), > 0.
        bound: the squeeze (N) the scene promises to stay under with the admittance on
            (reported, and checked by the tests); not used by the law.
        shift: ``delta`` (m, frame 1), the state.

    """

    gain: float = 0.004
    leak: float = math.inf
    max_shift: float = 0.01
    bound: float = 5.0
    shift: Array = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for name in ("gain", "leak", "max_shift", "bound"):
            v = float(getattr(self, name))
            if not (v > 0 and (math.isfinite(v) or name == "leak")):
                raise InvalidInputError(f"{name} must be > 0 (finite, except leak), got {v!r}")

    def reset(self) -> None:
        """Back to the nominal reference (``delta = 0``)."""
        self.shift = np.zeros(3)

    def update(self, f_int: Array, r1: Array, dt: float) -> Array:
        """One explicit step of the admittance; returns the new ``delta`` (m, frame 1).

        ``f_int``: hand 1's internal force (N, world); ``r1``: tool 1's rotation (3 x 3);
        ``dt``: the step (s).
        """
        c, sh = self.gain, self.shift
        leak = 1.0 / self.leak if math.isfinite(self.leak) else 0.0
        f0, f1, f2 = float(f_int[0]), float(f_int[1]), float(f_int[2])
        new = [0.0, 0.0, 0.0]
        for j in range(3):  # delta + dt (c R1^T f - delta / tau), in floats: a tick's budget
            rt_f = float(r1[0, j]) * f0 + float(r1[1, j]) * f1 + float(r1[2, j]) * f2
            new[j] = float(sh[j]) + dt * (c * rt_f - leak * float(sh[j]))
        n = math.sqrt(new[0] ** 2 + new[1] ** 2 + new[2] ** 2)
        scale = self.max_shift / n if n > self.max_shift else 1.0
        self.shift = np.array([new[0] * scale, new[1] * scale, new[2] * scale])
        return self.shift


__all__ = ["RelativeAdmittance"]
