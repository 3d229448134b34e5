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

from dualarm.core.jit import jit
from dualarm.core.quat import (
    SMALL,
    inverse_jacobian_coefficient,
    jacobian_coefficients,
    matvec,
    qconj,
    qexp,
    qlog,
    qmul,
    qsqrt,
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
    """CTS absolute orientation ``Q1 (x) sqrt(Q1^-1 (x) Q2)``."""
    return qmul(q1, qsqrt(relative_quat(q1, q2)))


@jit
def ects_block(q1, q2, a_w):  # type: ignore[no-untyped-def]
    """``(M, psi)``: the exact angular block ``omega_aE = (I - M) w1 + M w2`` and ``psi``.

    ``M = b J_l(b psi) J_l(psi)^-1`` with ``b = 1 - a_w``; with ``J_l(u) = I + c1(u) S +
    c2(u) S^2`` and ``J_l(psi)^-1 = I - S/2 + d S^2`` (``S = S(psi)``, ``S^3 = -t^2 S``) the
    product is ``b ((1 - k2 t^2) I + k1 S + k2 psi psi^T)``. ``M`` is a row-major 9-tuple.
    """
    psi = relative_rotvec_world(q1, q2)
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
