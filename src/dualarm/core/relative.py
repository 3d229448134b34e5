"""Compiled relative tasks ``v_rd = f(t, state)`` (world-frame ``v2 - v1``).

* feedback (paper ``relative_control`` and its pose version): points
  ``v_rd = Kr (p1 + offset - p2)``; frames ``v_rd = Kr [p1 + R1 offset - p2; eps_r]`` with
  ``eps_r`` the vector part of ``Q1 (x) Q_rd (x) Q2^-1`` (shortest path) and ``Q_rd`` the
  desired ``Q1^-1 (x) Q2`` (unit: normalised once, where the task is built);
* periodic (shears): ``v_rd = A 2 pi f cos(2 pi f t + phase)`` per component.
"""

from __future__ import annotations

import math

from dualarm.core.jit import jit
from dualarm.core.quat import qconj, qmul, qpositive, qrotate
from dualarm.core.types import FEEDBACK, PERIODIC


@jit(inline="always")
def feedback_points(p1, p2, kr, offset):  # type: ignore[no-untyped-def]
    """``Kr (p1 + offset - p2)`` (offset in the world frame); returns ``(v_rd, |error|)``."""
    e0 = p1[0] + offset[0] - p2[0]
    e1 = p1[1] + offset[1] - p2[1]
    e2 = p1[2] + offset[2] - p2[2]
    return (kr[0] * e0, kr[1] * e1, kr[2] * e2), math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)


@jit(inline="always")
def feedback_frames_twist(p1, q1, p2, q2, kr, offset, q_rd):  # type: ignore[no-untyped-def]
    """``Kr [p1 + R1 offset - p2; eps_r]`` and the errors it is made of.

    Returns ``(v_rd linear, v_rd angular, e, F)``: ``e = p1 + R1 offset - p2`` (m) and
    ``F = Q1 (x) Q_rd (x) Q2^-1`` with ``eta >= 0`` (``eps_r`` is its vector part). Free of
    library calls, so that the lane kernel (:mod:`dualarm.core.lanes`) vectorises it.
    """
    o = qrotate(q1, offset)
    e = (p1[0] + o[0] - p2[0], p1[1] + o[1] - p2[1], p1[2] + o[2] - p2[2])
    f = qpositive(qmul(qmul(q1, q_rd), qconj(q2)))
    lin = (kr[0] * e[0], kr[1] * e[1], kr[2] * e[2])
    ang = (kr[3] * f[1], kr[4] * f[2], kr[5] * f[3])
    return lin, ang, e, f


@jit(inline="always")
def feedback_frames(p1, q1, p2, q2, kr, offset, q_rd):  # type: ignore[no-untyped-def]
    """:func:`feedback_frames_twist` with the sizes of its errors.

    Returns ``(v_rd linear, v_rd angular, |position error| (m), error angle (rad))``.
    """
    lin, ang, e, f = feedback_frames_twist(p1, q1, p2, q2, kr, offset, q_rd)
    nf = math.sqrt(f[1] * f[1] + f[2] * f[2] + f[3] * f[3])
    return lin, ang, math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]), \
        2.0 * math.atan2(nf, f[0])


@jit
def periodic_factor(t, frequency, phase):  # type: ignore[no-untyped-def]
    """``2 pi f cos(2 pi f t + phase)``: ``v_rd = amplitude * factor``."""
    w = 2.0 * math.pi * frequency
    return w * math.cos(w * t + phase)


@jit(inline="always")
def desired_twist(sc, frames, f, p1, q1, p2, q2, v_rd_given):  # type: ignore[no-untyped-def]
    """``v_rd`` of a :data:`~dualarm.core.types.SCENARIO` record's relative task.

    ``f`` is :func:`periodic_factor` at the current time (periodic task only); ``v_rd_given``
    (6: an array or a tuple) is the task's value when it is a Python callable (``GIVEN``).
    Inlined (like the feedback tasks) into its callers, the one-scenario kernel's controls
    and the robot tick, so that no array crosses a call there (numba's reference counts
    around such calls cost atomic operations: issue 6). Returns
    ``(v_rd linear, v_rd angular, |position error|, error angle)``, the errors of a feedback
    task (NaN otherwise; the angle is 0 for points).
    """
    rel_pos = math.nan
    rel_rot = math.nan
    if sc.relative == FEEDBACK:
        if frames:
            lin, ang, rel_pos, rel_rot = feedback_frames(p1, q1, p2, q2, sc.kr, sc.offset,
                                                         sc.q_rd)
        else:
            lin, rel_pos = feedback_points(p1, p2, sc.kr, sc.offset)
            ang = (0.0, 0.0, 0.0)
    elif sc.relative == PERIODIC:
        a = sc.amplitude
        lin = (a[0] * f, a[1] * f, a[2] * f)
        ang = (a[3] * f, a[4] * f, a[5] * f)
    else:
        lin = (v_rd_given[0], v_rd_given[1], v_rd_given[2])
        ang = (v_rd_given[3], v_rd_given[4], v_rd_given[5])
    return lin, ang, rel_pos, rel_rot
