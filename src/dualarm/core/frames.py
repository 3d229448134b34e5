"""Compiled cooperative-task-space primitives (CTS / ECTS): the only implementation.

World frame throughout; twists ``[p_dot; omega]`` (m/s, rad/s) as pairs of 3-tuples,
quaternions ``(w, x, y, z)``.

* relative frame ``p_r = p2 - p1``, ``Q_r = Q1^-1 (x) Q2``; ``phi = Log(Q_r)`` (frame 1) and
  ``psi = R1 phi = Log(Q2 (x) Q1^-1)`` (world frame), both shortest path;
* ECTS absolute frame ``p_aE = a_p p1 + (1 - a_p) p2``,
  ``Q_aE = Q1 (x) Exp((1 - a_w) phi) = Exp((1 - a_w) psi) (x) Q1``; CTS: ``a = 1/2``, where the
  half power needs no trigonometry (:func:`dualarm.core.quat.qsqrt`);
* exact ECTS angular velocity (erratum 2 of ``docs/math.md#erratum-2``) for fixed alphas,
  ``omega_aE = (I - M) omega1 + M omega2`` with ``M = b J_l(b psi) J_l(psi)^-1``,
  ``b = 1 - a_w``. ``M`` is a polynomial in ``S(psi)``: ``M = b ((1 - k2 t^2) I + k1 S + k2
  psi psi^T)`` (:func:`ects_block`). The alpha rates add ``(p1 - p2) a_p_dot`` and
  ``-psi a_w_dot``;
* resolution (paper ``two_alphas_res``), per channel: ``v1 = v_a - (1 - a) v_r``,
  ``v2 = v_a + a v_r``.

The per-component forms (:func:`blend`, :func:`resolve_component`,
:func:`absolute_target_component`) are the formulas; the 3-channel versions apply them
component by component, and :mod:`dualarm.frames` broadcasts them over any number of
components (points of any dimension, 6-twists with ``Lambda = diag(a_p I3, a_w I3)``).
"""

from __future__ import annotations

import math

import numpy as np

from dualarm.core.jit import jit
from dualarm.core.quat import (
    SMALL,
    inverse_jacobian_coefficient,
    jacobian_coefficients,
    matvec,
    qconj,
    qexp,
    qlog,
    qlog_branch,
    qmul,
    qsqrt,
    qsqrt_branch,
)


@jit(inline="always")
def relative_quat(q1, q2):  # type: ignore[no-untyped-def]
    """``Q_r = Q1^-1 (x) Q2``."""
    return qmul(qconj(q1), q2)


@jit
def relative_rotvec_world(q1, q2):  # type: ignore[no-untyped-def]
    """``psi = Log(Q2 (x) Q1^-1) = R1 Log(Q1^-1 (x) Q2)`` (rad, world frame, shortest path)."""
    return qlog(qmul(q2, qconj(q1)))


@jit
def blend(x1, x2, a):  # type: ignore[no-untyped-def]
    """One component of the ECTS weighting ``a x1 + (1 - a) x2``.

    It is both the absolute position ``p_aE = a_p p1 + (1 - a_p) p2`` and the ECTS twist map
    ``v_aE = Lambda v1 + (I - Lambda) v2`` (linear part exact, angular part the average that
    erratum 2 corrects), component by component.
    """
    return a * x1 + (1.0 - a) * x2


@jit
def ects_position(p1, p2, a_p):  # type: ignore[no-untyped-def]
    """``a_p p1 + (1 - a_p) p2``."""
    return (blend(p1[0], p2[0], a_p), blend(p1[1], p2[1], a_p), blend(p1[2], p2[2], a_p))


@jit
def ects_orientation(q1, q2, a_w):  # type: ignore[no-untyped-def]
    """``Q1 (x) Exp((1 - a_w) Log(Q1^-1 (x) Q2))``; at ``a_w = 1/2`` the trig-free half power."""
    r = relative_quat(q1, q2)
    if a_w == 0.5:
        return qmul(q1, qsqrt(r))
    phi = qlog(r)
    b = 1.0 - a_w
    return qmul(q1, qexp((b * phi[0], b * phi[1], b * phi[2])))


@jit(inline="always")
def cts_orientation(q1, q2):  # type: ignore[no-untyped-def]
    """CTS absolute orientation ``Q1 (x) sqrt(Q1^-1 (x) Q2)`` on the branch the signs give.

    The square root is taken of ``Q1^-1 (x) Q2`` as it is (:func:`qsqrt_branch`), not of its
    shortest-path representative: a loop whose ``Q1``, ``Q2`` move continuously (the
    integrated states, or the tick's sign-carried tool quaternions) gets a continuous
    absolute frame through a relative rotation of pi and beyond (``docs/math.md#branch``).
    Callers that want the shortest path flip ``Q2`` first (:func:`carried_branch` from the
    identity).
    """
    return qmul(q1, qsqrt_branch(relative_quat(q1, q2)))


@jit(inline="always")
def carried_branch(q1, q2, r_prev):  # type: ignore[no-untyped-def]
    """``Q2`` or ``-Q2``, whichever keeps ``Q1^-1 (x) Q2`` nearest the previous tick's ``r_prev``.

    The sign of a quaternion read from a rotation matrix is arbitrary; choosing the one that
    makes ``r . r_prev >= 0`` carries the branch of the relative quaternion from tick to tick
    (the relative rotation turns by less than pi a tick). Returns ``(Q2, r)``.

    The first-tick rule is this from ``r_prev = 1`` (the identity): ``w >= 0``, the shortest
    path (``Q2`` kept at ``w = 0``).
    """
    r = relative_quat(q1, q2)
    if r[0] * r_prev[0] + r[1] * r_prev[1] + r[2] * r_prev[2] + r[3] * r_prev[3] < 0.0:
        return (-q2[0], -q2[1], -q2[2], -q2[3]), (-r[0], -r[1], -r[2], -r[3])
    return q2, r


@jit
def ects_block(q1, q2, a_w):  # type: ignore[no-untyped-def]
    """``(M, psi)``: the exact angular block ``omega_aE = (I - M) w1 + M w2`` and ``psi``.

    ``M = b J_l(b psi) J_l(psi)^-1`` with ``b = 1 - a_w``; with ``J_l(u) = I + c1(u) S +
    c2(u) S^2`` and ``J_l(psi)^-1 = I - S/2 + d S^2`` (``S = S(psi)``, ``S^3 = -t^2 S``) the
    product is ``b ((1 - k2 t^2) I + k1 S + k2 psi psi^T)``. ``M`` is a row-major 9-tuple.
    ``psi`` is the shortest path here; :func:`cts_block` takes it on the signs' branch.
    """
    return block_of(relative_rotvec_world(q1, q2), a_w)


@jit
def cts_block(q1, q2):  # type: ignore[no-untyped-def]
    """``(M, psi)`` of the CTS frame (``a_w = 1/2``) on the branch the signs of ``Q1``, ``Q2`` give.

    ``psi = Log_b(Q2 (x) Q1^-1)`` of angle in ``[0, 2 pi)`` (:func:`qlog_branch`), the
    rotation whose half :func:`cts_orientation` applies; ``J_l(psi)^-1`` is regular below
    ``2 pi``.
    """
    return block_of(qlog_branch(qmul(q2, qconj(q1))), 0.5)


@jit
def block_of(psi, a_w):  # type: ignore[no-untyped-def]
    """``(M, psi)`` of :func:`ects_block` for a given world-frame relative rotation ``psi``."""
    px, py, pz = psi
    t2 = px * px + py * py + pz * pz
    t = math.sqrt(t2)
    b = 1.0 - a_w
    cb, cc = jacobian_coefficients(abs(b) * t)
    c1 = b * cb  # J_l(b psi) = I + c1 S + c2 S^2 in powers of S(psi)
    c2 = b * b * cc
    d = inverse_jacobian_coefficient(t)
    k1 = b * (c1 - 0.5 - t2 * (c1 * d - 0.5 * c2))
    k2 = b * (c2 + d - 0.5 * c1 - t2 * c2 * d)
    diag = b - k2 * t2
    m = (
        diag + k2 * px * px, -k1 * pz + k2 * px * py, k1 * py + k2 * px * pz,
        k1 * pz + k2 * py * px, diag + k2 * py * py, -k1 * px + k2 * py * pz,
        -k1 * py + k2 * pz * px, k1 * px + k2 * pz * py, diag + k2 * pz * pz,
    )
    return m, psi


@jit
def ects_twist(  # type: ignore[no-untyped-def]
    p1, q1, p2, q2, v1, w1, v2, w2, a_p, a_w, a_p_dot, a_w_dot
):
    """Exact twist ``(p_aE_dot, omega_aE)`` of the ECTS frame, alpha rates included.

    ``p_aE_dot = a_p v1 + (1 - a_p) v2 + (p1 - p2) a_p_dot`` and
    ``omega_aE = (I - M) w1 + M w2 - psi a_w_dot = w1 + M (w2 - w1) - psi a_w_dot`` with
    ``(M, psi)`` of :func:`ects_block`; ``v_i``/``w_i`` are the linear/angular parts of the
    end-effector twists (world frame).
    """
    m, psi = ects_block(q1, q2, a_w)
    mw = matvec(m, (w2[0] - w1[0], w2[1] - w1[1], w2[2] - w1[2]))
    lin = (
        blend(v1[0], v2[0], a_p) + (p1[0] - p2[0]) * a_p_dot,
        blend(v1[1], v2[1], a_p) + (p1[1] - p2[1]) * a_p_dot,
        blend(v1[2], v2[2], a_p) + (p1[2] - p2[2]) * a_p_dot,
    )
    ang = (
        w1[0] + mw[0] - psi[0] * a_w_dot,
        w1[1] + mw[1] - psi[1] * a_w_dot,
        w1[2] + mw[2] - psi[2] * a_w_dot,
    )
    return lin, ang


@jit(inline="always")
def resolve_component(v_a, v_r, a):  # type: ignore[no-untyped-def]
    """One component of the resolution: ``(v_a - (1 - a) v_r, v_a + a v_r)``."""
    return v_a - (1.0 - a) * v_r, v_a + a * v_r


@jit(inline="always")
def resolve_exact(v_a, v_r, a, m):  # type: ignore[no-untyped-def]
    """Rotation resolution through the exact CTS map: ``omega_a = (a - 1/2) w_r + v_a`` exactly.

    ``w1 = v_a + (a - 1/2) w_r - M w_r``, ``w2 = w1 + w_r`` with ``M`` of :func:`cts_block`;
    then ``w1 + M (w2 - w1)``, the CTS frame's true angular velocity, is
    ``v_a + (a - 1/2) w_r``. With ``M = I/2`` (a relative rotation about a fixed axis) it is
    :func:`resolve_channel` (``docs/math.md#erratum-2``).
    """
    mv = matvec(m, v_r)
    t0 = v_a[0] + (a - 0.5) * v_r[0]
    t1 = v_a[1] + (a - 0.5) * v_r[1]
    t2 = v_a[2] + (a - 0.5) * v_r[2]
    w1 = (t0 - mv[0], t1 - mv[1], t2 - mv[2])
    return w1, (w1[0] + v_r[0], w1[1] + v_r[1], w1[2] + v_r[2])


@jit(inline="always")
def resolve_channel(v_a, v_r, a):  # type: ignore[no-untyped-def]
    """One channel of the resolution: ``(v_a - (1 - a) v_r, v_a + a v_r)``."""
    x1, x2 = resolve_component(v_a[0], v_r[0], a)
    y1, y2 = resolve_component(v_a[1], v_r[1], a)
    z1, z2 = resolve_component(v_a[2], v_r[2], a)
    return (x1, y1, z1), (x2, y2, z2)


@jit
def absolute_target_component(v_ad, v_rd, a):  # type: ignore[no-untyped-def]
    """One component of the symmetric absolute twist under a split: ``(a - 1/2) v_rd + v_ad``.

    (paper ``vr_disturbance``: ``v_a = (Lambda - I/2) v_r + v_aE``.)
    """
    return (a - 0.5) * v_rd + v_ad


@jit
def absolute_target_channel(v_ad, v_rd, a):  # type: ignore[no-untyped-def]
    """The symmetric absolute twist under an ECTS split: ``(a - 1/2) v_rd + v_ad``.

    (paper ``vr_disturbance``: ``v_a = (Lambda - I/2) v_r + v_aE``), one channel.
    """
    return (
        absolute_target_component(v_ad[0], v_rd[0], a),
        absolute_target_component(v_ad[1], v_rd[1], a),
        absolute_target_component(v_ad[2], v_rd[2], a),
    )


SMALL_ANGLE = SMALL


def shortest_branch_rows(x: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
    """The first-tick rule on closed-loop states ``(N, 16)``: ``x``, or a copy with flips.

    Flips ``q2`` (columns 10-13) where ``w`` of ``Q1^-1 (x) Q2``, which is ``q1 . q2``, is
    negative (in the ``rows`` where that mask is true, if given), so that every run starts on
    the shortest branch (:func:`carried_branch` from the identity); the integrators then
    carry that branch continuously. ``x`` itself is never changed.
    """
    flip = np.einsum("ij,ij->i", x[:, 3:7], x[:, 10:14]) < 0.0
    if rows is not None:
        flip &= rows
    if not np.any(flip):
        return x
    out = x.copy()
    out[flip, 10:14] *= -1.0
    return out
