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
def feedback_points_twist(p1, p2, kr, offset):  # type: ignore[no-untyped-def]
    """``Kr (p1 + offset - p2)`` (offset in the world frame); returns ``(v_rd, error)``."""
    e = (p1[0] + offset[0] - p2[0], p1[1] + offset[1] - p2[1], p1[2] + offset[2] - p2[2])
    return (kr[0] * e[0], kr[1] * e[1], kr[2] * e[2]), e


@jit(inline="always")
def feedback_points(p1, p2, kr, offset):  # type: ignore[no-untyped-def]
    """:func:`feedback_points_twist` with the size of its error: ``(v_rd, |error|)``."""
    v, e = feedback_points_twist(p1, p2, kr, offset)
    return v, math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])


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
def error_sizes(e, f):  # type: ignore[no-untyped-def]
    """``(|e| (m), 2 atan2(|eps_F|, eta_F) (rad))`` of a feedback task's errors ``e``, ``F``."""
    nf = math.sqrt(f[1] * f[1] + f[2] * f[2] + f[3] * f[3])
    return math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]), 2.0 * math.atan2(nf, f[0])


@jit(inline="always")
def feedback_frames(p1, q1, p2, q2, kr, offset, q_rd):  # type: ignore[no-untyped-def]
    """:func:`feedback_frames_twist` with the sizes of its errors (:func:`error_sizes`).

    Returns ``(v_rd linear, v_rd angular, |position error| (m), error angle (rad))``.
    """
    lin, ang, e, f = feedback_frames_twist(p1, q1, p2, q2, kr, offset, q_rd)
    size, angle = error_sizes(e, f)
    return lin, ang, size, angle


@jit
def periodic_factor(t, frequency, phase):  # type: ignore[no-untyped-def]
    """``2 pi f cos(2 pi f t + phase)``: ``v_rd = amplitude * factor``."""
    w = 2.0 * math.pi * frequency
    return w * math.cos(w * t + phase)


@jit(inline="always")
def relative_twist(kind, frames, f, amplitude, kr, offset, q_rd,  # type: ignore[no-untyped-def]
                   p1, q1, p2, q2, given):
    """``v_rd`` of a relative task given by its kind and parameters; the one dispatch on it.

    ``amplitude`` (6), ``kr`` (6), ``offset`` (3), ``q_rd`` (4): the task's parameters
    (record fields or tuples); ``f``: :func:`periodic_factor` (periodic task); ``given`` (6):
    the value of a ``GIVEN`` task. Returns ``(v_rd linear, v_rd angular, e, F)``, with the
    feedback task's errors ``e`` and ``F`` (:func:`feedback_frames_twist`; for points
    ``F`` is the identity) and zero and the identity for the other tasks. Free of library
    calls: the lane kernel (:mod:`dualarm.core.lanes`) calls it with its parameter rows, the
    one-scenario kernel and the robot tick through
    :func:`dualarm.core.loop.relative_command`.
    """
    zero = (0.0, 0.0, 0.0)
    e = zero
    err_q = (1.0, 0.0, 0.0, 0.0)
    if kind == FEEDBACK:
        if frames:
            lin, ang, e, err_q = feedback_frames_twist(p1, q1, p2, q2, kr, offset, q_rd)
        else:
            lin, e = feedback_points_twist(p1, p2, kr, offset)
            ang = zero
    elif kind == PERIODIC:
        lin = (amplitude[0] * f, amplitude[1] * f, amplitude[2] * f)
        ang = (amplitude[3] * f, amplitude[4] * f, amplitude[5] * f)
    else:
        lin = (given[0], given[1], given[2])
        ang = (given[3], given[4], given[5])
    return lin, ang, e, err_q
