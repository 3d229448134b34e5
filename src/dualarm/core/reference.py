"""Compiled reference trajectories: a pose displacement and its twist at time ``t``.

A :data:`REFERENCE` record describes a motion ``(P(t), Q_m(t))`` with its world-frame twist
``(v(t), omega(t))``; the controller's goal is the base pose ``(p_d, Q_d)`` displaced by it,

    ``p_d(t) = p_d + P(t)``,  ``Q_d(t) = Q_m(t) (x) Q_d``,

so ``p_d_dot = v`` and the goal turns at ``omega`` (m, rad, s; world frame; a left factor
does not change the world-frame rate). The relative task uses the same records in frame 1.

Kinds (``kind``):

* :data:`FIXED`: ``P = 0``, ``Q_m = 1``, zero twist (the regulation of the paper);
* :data:`SEGMENTS`: knots ``t_0 = 0 < ... < t_N`` with positions ``P_k`` and orientations
  ``Q_k``; on segment ``k`` (``tau = (t - t_k)/T_k``, ``T_k = t_{k+1} - t_k``)

  - minimum jerk (``blend`` :data:`MINIMUM_JERK`): ``P = P_k + (P_{k+1} - P_k) s(tau)``,
    ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, and ``Q_m = Exp(s(tau) r_k) (x) Q_k`` with
    ``r_k = Log(Q_{k+1} (x) Q_k^-1)`` (the geodesic);
  - cubic Hermite (``blend`` :data:`HERMITE`): ``P = h00 P_k + h10 T m_k + h01 P_{k+1} +
    h11 T m_{k+1}`` with knot velocities ``m`` (those of a C2 cubic spline with zero end
    velocities), and ``Q_m = Exp(phi(tau)) (x) Q_k`` with ``phi`` the Hermite curve from
    0 to ``r_k`` with end rates ``n0_k``, ``n1_k`` (chosen so the angular velocity is
    continuous at the knots);

  the angular velocity is ``omega = J_l(phi) phi_dot`` (:func:`dualarm.core.quat.
  left_jacobian`). After ``t_N`` the pose holds and the twist is zero;
* :data:`PERIODIC_PATH`: ``P = A_p sin(2 pi f t + phi_p)`` per component, ``Q_m = Exp(A_r
  sin(2 pi f t + phi_r))`` (per component of the rotation vector), ``omega = J_l(phi)
  phi_dot``.
"""

from __future__ import annotations

import math

import numpy as np

from dualarm.core.jit import jit
from dualarm.core.quat import left_jacobian, matvec, qexp, qmul

FIXED, SEGMENTS, PERIODIC_PATH = 0, 1, 2
MINIMUM_JERK, HERMITE = 0, 1

MAX_SEGMENTS = 16
"""Segments one :data:`SEGMENTS` record holds (17 knots)."""

REFERENCE = np.dtype(
    [
        ("kind", np.int64),                              # FIXED, SEGMENTS or PERIODIC_PATH
        ("blend", np.int64),                             # MINIMUM_JERK or HERMITE
        ("count", np.int64),                             # segments in use (>= 1)
        ("t", np.float64, MAX_SEGMENTS + 1),             # knot times (s), t[0] = 0
        ("p", np.float64, (MAX_SEGMENTS + 1, 3)),        # knot positions P_k (m)
        ("m", np.float64, (MAX_SEGMENTS + 1, 3)),        # knot velocities (Hermite) (m/s)
        ("q", np.float64, (MAX_SEGMENTS + 1, 4)),        # knot orientations Q_k (unit)
        ("r", np.float64, (MAX_SEGMENTS, 3)),            # Log(Q_{k+1} Q_k^-1) (rad)
        ("n0", np.float64, (MAX_SEGMENTS, 3)),           # phi_dot at a segment's start (rad/s)
        ("n1", np.float64, (MAX_SEGMENTS, 3)),           # phi_dot at its end (rad/s)
        ("amplitude", np.float64, 6),                    # periodic: A_p (m), A_r (rad)
        ("frequency", np.float64),                       # periodic (Hz)
        ("phase", np.float64, 6),                        # periodic (rad)
    ],
    align=True,
)
"""A reference trajectory (see the module docstring)."""


@jit(inline="always")
def _blend(blend, tau, T, a, b, m0, m1):  # type: ignore[no-untyped-def]
    """Value and time derivative of one coordinate of a segment at ``tau`` in [0, 1]."""
    t2 = tau * tau
    t3 = t2 * tau
    if blend == MINIMUM_JERK:
        s = t3 * (10.0 + tau * (-15.0 + 6.0 * tau))
        ds = 30.0 * t2 * (1.0 + tau * (-2.0 + tau)) / T
        return a + (b - a) * s, (b - a) * ds
    h00 = 2.0 * t3 - 3.0 * t2 + 1.0
    h10 = t3 - 2.0 * t2 + tau
    h01 = -2.0 * t3 + 3.0 * t2
    h11 = t3 - t2
    d00 = (6.0 * t2 - 6.0 * tau) / T
    d10 = 3.0 * t2 - 4.0 * tau + 1.0
    d01 = (-6.0 * t2 + 6.0 * tau) / T
    d11 = 3.0 * t2 - 2.0 * tau
    return (h00 * a + h10 * T * m0 + h01 * b + h11 * T * m1,
            d00 * a + d10 * m0 + d01 * b + d11 * m1)


@jit(inline="always")
def _rotation_twist(phi, dphi):  # type: ignore[no-untyped-def]
    """``(Exp(phi), J_l(phi) phi_dot)``."""
    return qexp(phi), matvec(left_jacobian(phi), dphi)


@jit
def reference_at(ref, t):  # type: ignore[no-untyped-def]
    """``(P, Q_m, v, omega)`` of the record ``ref`` at time ``t`` (s), as tuples."""
    zero = (0.0, 0.0, 0.0)
    if ref.kind == FIXED:
        return zero, (1.0, 0.0, 0.0, 0.0), zero, zero
    if ref.kind == PERIODIC_PATH:
        w = 2.0 * math.pi * ref.frequency
        a = ref.amplitude
        ph = ref.phase
        s0 = math.sin(w * t + ph[0])
        s1 = math.sin(w * t + ph[1])
        s2 = math.sin(w * t + ph[2])
        c0 = math.cos(w * t + ph[0])
        c1 = math.cos(w * t + ph[1])
        c2 = math.cos(w * t + ph[2])
        p = (a[0] * s0, a[1] * s1, a[2] * s2)
        v = (a[0] * w * c0, a[1] * w * c1, a[2] * w * c2)
        phi = (a[3] * math.sin(w * t + ph[3]), a[4] * math.sin(w * t + ph[4]),
               a[5] * math.sin(w * t + ph[5]))
        dphi = (a[3] * w * math.cos(w * t + ph[3]), a[4] * w * math.cos(w * t + ph[4]),
                a[5] * w * math.cos(w * t + ph[5]))
        q, om = _rotation_twist(phi, dphi)
        return p, q, v, om
    n = ref.count
    kt = ref.t
    if t >= kt[n]:
        last = ref.p[n]
        lq = ref.q[n]
        return (last[0], last[1], last[2]), (lq[0], lq[1], lq[2], lq[3]), zero, zero
    k = 0
    while k < n - 1 and t >= kt[k + 1]:
        k += 1
    T = kt[k + 1] - kt[k]
    tau = max(0.0, (t - kt[k]) / T)
    pa = ref.p[k]
    pb = ref.p[k + 1]
    ma = ref.m[k]
    mb = ref.m[k + 1]
    x0, v0 = _blend(ref.blend, tau, T, pa[0], pb[0], ma[0], mb[0])
    x1, v1 = _blend(ref.blend, tau, T, pa[1], pb[1], ma[1], mb[1])
    x2, v2 = _blend(ref.blend, tau, T, pa[2], pb[2], ma[2], mb[2])
    r = ref.r[k]
    n0 = ref.n0[k]
    n1 = ref.n1[k]
    f0, g0 = _blend(ref.blend, tau, T, 0.0, r[0], n0[0], n1[0])
    f1, g1 = _blend(ref.blend, tau, T, 0.0, r[1], n0[1], n1[1])
    f2, g2 = _blend(ref.blend, tau, T, 0.0, r[2], n0[2], n1[2])
    e, om = _rotation_twist((f0, f1, f2), (g0, g1, g2))
    qk = ref.q[k]
    q = qmul(e, (qk[0], qk[1], qk[2], qk[3]))
    return (x0, x1, x2), q, (v0, v1, v2), om


@jit
def goal_at(ref, t, p_d, q_d):  # type: ignore[no-untyped-def]
    """The displaced goal ``(p_d + P, Q_m (x) Q_d, v, omega)`` at ``t`` (module docstring)."""
    p, q, v, w = reference_at(ref, t)
    return ((p_d[0] + p[0], p_d[1] + p[1], p_d[2] + p[2]),
            qmul(q, (q_d[0], q_d[1], q_d[2], q_d[3])), v, w)


@jit
def goal_into(refs, index, t, p_d, q_d, out):  # type: ignore[no-untyped-def]
    """:func:`goal_at` of ``refs[index]`` into ``out[0:13]`` = ``[p (3), Q (4), v (3), w (3)]``."""
    p, q, v, w = goal_at(refs[index], t, p_d, q_d)
    for i in range(3):
        out[i] = p[i]
        out[7 + i] = v[i]
        out[10 + i] = w[i]
    for i in range(4):
        out[3 + i] = q[i]


@jit
def goals_along(ref, ts, p_d, q_d, out):  # type: ignore[no-untyped-def]
    """:func:`goal_at` at each time ``ts[j]`` into the rows of ``out`` (``len(ts) x 13``)."""
    for j in range(ts.shape[0]):
        p, q, v, w = goal_at(ref, ts[j], p_d, q_d)
        for i in range(3):
            out[j, i] = p[i]
            out[j, 7 + i] = v[i]
            out[j, 10 + i] = w[i]
        for i in range(4):
            out[j, 3 + i] = q[i]
