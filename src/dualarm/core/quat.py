"""Compiled unit-quaternion and SO(3) primitives on tuples: the only implementation.

Conventions (all of dualarm): quaternions ``(w, x, y, z)`` as 4-tuples, Hamilton product,
``Q = {eta, eps}``; rotation vectors ``phi = theta * axis`` (rad) as 3-tuples; 3x3
matrices as row-major 9-tuples; angular velocities in the **world** frame,
``Q_dot = 1/2 [0, omega] (x) Q``.

``qlog`` returns the shortest rotation (angle in ``[0, pi]``): ``Q`` is flipped to ``-Q``
when ``w < 0``; at exactly ``w = 0`` it is kept as given (angle ``pi``). Below an angle of
``SMALL`` rad Taylor series replace the closed forms (their truncation error is below 1e-17).

The public, vectorised functions of :mod:`dualarm.rotations` are these, broadcast over
leading axes by ``numba.guvectorize``.
"""

from __future__ import annotations

import math

from dualarm.core.elementary import fma
from dualarm.core.jit import jit

SMALL = 1e-4  # rad; below it, series replace the closed forms


@jit(inline="always")
def qmul(a, b):  # type: ignore[no-untyped-def]
    """Hamilton product ``a (x) b``."""
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    # each component a sum of four products: one product and three fused multiply-adds
    return (
        fma(a0, b0, fma(-a1, b1, fma(-a2, b2, -(a3 * b3)))),
        fma(a0, b1, fma(a1, b0, fma(a2, b3, -(a3 * b2)))),
        fma(a0, b2, fma(-a1, b3, fma(a2, b0, a3 * b1))),
        fma(a0, b3, fma(a1, b2, fma(-a2, b1, a3 * b0))),
    )


@jit(inline="always")
def qconj(q):  # type: ignore[no-untyped-def]
    """Conjugate ``{eta, -eps}``: the inverse of a unit quaternion."""
    return (q[0], -q[1], -q[2], -q[3])


@jit(inline="always")
def qnorm(q):  # type: ignore[no-untyped-def]
    """Euclidean norm ``|q|``."""
    return math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])


@jit(inline="always")
def qnormalize(q):  # type: ignore[no-untyped-def]
    """``q / |q|`` (no check: callers validate non-zero input)."""
    r = 1.0 / qnorm(q)
    return (q[0] * r, q[1] * r, q[2] * r, q[3] * r)


@jit(inline="always")
def qpositive(q):  # type: ignore[no-untyped-def]
    """``-q`` where ``w < 0``: the same rotation, shortest-path representative."""
    if q[0] < 0.0:
        return (-q[0], -q[1], -q[2], -q[3])
    return q


@jit
def qrotate(q, v):  # type: ignore[no-untyped-def]
    """``R(q) v`` for a unit ``q``: ``v + 2 w (e x v) + 2 e x (e x v)``."""
    w, x, y, z = q
    t0 = 2.0 * (y * v[2] - z * v[1])
    t1 = 2.0 * (z * v[0] - x * v[2])
    t2 = 2.0 * (x * v[1] - y * v[0])
    return (
        v[0] + w * t0 + y * t2 - z * t1,
        v[1] + w * t1 + z * t0 - x * t2,
        v[2] + w * t2 + x * t1 - y * t0,
    )


@jit
def qexp(phi):  # type: ignore[no-untyped-def]
    """``Exp``: rotation vector (rad) to ``{cos(t/2), sin(t/2) phi / t}``."""
    t = math.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    k = 0.5 - t * t / 48.0 if t < SMALL else math.sin(0.5 * t) / t
    return (math.cos(0.5 * t), k * phi[0], k * phi[1], k * phi[2])


@jit
def qlog(q):  # type: ignore[no-untyped-def]
    """``Log``: unit quaternion to the shortest rotation vector (angle in ``[0, pi]``)."""
    w, x, y, z = qpositive(q)
    n = math.sqrt(x * x + y * y + z * z)
    if n < SMALL:  # 2 atan2(n, w) / n = 2/w (1 - n^2 / (3 w^2)) + O(n^4)
        ws = w if w != 0.0 else 1.0
        k = 2.0 / ws * (1.0 - n * n / (3.0 * ws * ws))
    else:
        k = 2.0 * math.atan2(n, w) / n
    return (k * x, k * y, k * z)


@jit(inline="always")
def qsqrt(q):  # type: ignore[no-untyped-def]
    """Shortest-path square root ``Exp(Log(q)/2)`` without trigonometry: ``(1 + q)/|1 + q|``.

    ``q`` is first flipped to ``w >= 0``, so ``1 + q`` never vanishes for a unit ``q``.
    """
    w, x, y, z = qpositive(q)
    w += 1.0
    r = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return (w * r, x * r, y * r, z * r)


@jit(inline="always")
def qsqrt_branch(q):  # type: ignore[no-untyped-def]
    """Square root of ``q`` on its own branch: ``Exp(Log_b(q)/2)``, ``Log_b`` of angle in [0, 2 pi).

    ``q`` is not flipped: for ``w >= 0`` this is :func:`qsqrt`; for ``w < 0`` (a rotation
    beyond pi on the branch ``q`` is on) the root has ``w' = |eps| / sqrt(2 (1 - w))``, the
    cancellation-free form of ``sqrt((1 + w)/2)``, and ``eps' = eps / (2 w')``. At ``q = -1``
    (a full turn on the branch) the axis of the root is undefined; ``(0, 1, 0, 0)`` is returned.
    """
    w, x, y, z = q
    if w >= 0.0:
        w += 1.0
        r = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        return (w * r, x * r, y * r, z * r)
    n = math.sqrt(x * x + y * y + z * z)
    if n == 0.0:
        return (0.0, 1.0, 0.0, 0.0)
    c = n / math.sqrt(2.0 * (1.0 - w))
    k = 0.5 / c
    return (c, k * x, k * y, k * z)


@jit
def qlog_branch(q):  # type: ignore[no-untyped-def]
    """``Log`` on the branch of ``q`` (not flipped): angle ``2 atan2(|eps|, w)`` in [0, 2 pi].

    Equal to :func:`qlog` for ``w >= 0``; beyond, the rotation vector keeps growing past pi
    instead of jumping to the other side. At ``q = -1`` the axis is undefined: ``(2 pi, 0, 0)``.
    """
    if q[0] >= 0.0:
        return qlog(q)
    w, x, y, z = q
    n = math.sqrt(x * x + y * y + z * z)
    if n == 0.0:
        return (2.0 * math.pi, 0.0, 0.0)
    k = 2.0 * math.atan2(n, w) / n
    return (k * x, k * y, k * z)


@jit
def qpow(q, s):  # type: ignore[no-untyped-def]
    """Shortest-path power ``q^s = Exp(s Log(q))``."""
    p = qlog(q)
    return qexp((s * p[0], s * p[1], s * p[2]))


@jit
def qangle(q):  # type: ignore[no-untyped-def]
    """Rotation angle (rad, in ``[0, pi]``): ``2 atan2(|eps|, |eta|)``."""
    n = math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return 2.0 * math.atan2(n, abs(q[0]))


@jit
def to_matrix(q):  # type: ignore[no-untyped-def]
    """Rotation matrix of a unit quaternion, row-major 9-tuple."""
    w, x, y, z = q
    return (
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
    )


@jit
def from_matrix(m):  # type: ignore[no-untyped-def]
    """Unit quaternion of a rotation matrix (row-major, indexable), normalised.

    The branch structure of MuJoCo's ``mju_mat2Quat``, so that a tool orientation read from
    ``site_xmat`` is the quaternion MuJoCo itself would report (sign included). Callers that
    want ``w >= 0`` apply :func:`qpositive`.
    """
    tr = m[0] + m[4] + m[8]
    if tr > 0.0:
        w = 0.5 * math.sqrt(1.0 + tr)
        x = 0.25 * (m[7] - m[5]) / w
        y = 0.25 * (m[2] - m[6]) / w
        z = 0.25 * (m[3] - m[1]) / w
    elif m[0] > m[4] and m[0] > m[8]:
        x = 0.5 * math.sqrt(1.0 + m[0] - m[4] - m[8])
        w = 0.25 * (m[7] - m[5]) / x
        y = 0.25 * (m[1] + m[3]) / x
        z = 0.25 * (m[2] + m[6]) / x
    elif m[4] > m[8]:
        y = 0.5 * math.sqrt(1.0 - m[0] + m[4] - m[8])
        w = 0.25 * (m[2] - m[6]) / y
        x = 0.25 * (m[1] + m[3]) / y
        z = 0.25 * (m[5] + m[7]) / y
    else:
        z = 0.5 * math.sqrt(1.0 - m[0] - m[4] + m[8])
        w = 0.25 * (m[3] - m[1]) / z
        x = 0.25 * (m[2] + m[6]) / z
        y = 0.25 * (m[5] + m[7]) / z
    return qnormalize((w, x, y, z))


# ------------------------------------------------------------------ SO(3) Jacobians
@jit
def skew(v):  # type: ignore[no-untyped-def]
    """``S(v)``, the cross-product matrix (``S(v) w = v x w``), as a row-major 9-tuple."""
    x, y, z = v
    return (
        0.0, -z, y,
        z, 0.0, -x,
        -y, x, 0.0,
    )


@jit
def jacobian_coefficients(t):  # type: ignore[no-untyped-def]
    """``((1 - cos t)/t^2, (t - sin t)/t^3)`` with their series below ``SMALL``."""
    if t < SMALL:
        t2 = t * t
        return 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
    return (1.0 - math.cos(t)) / (t * t), (t - math.sin(t)) / (t * t * t)


@jit
def inverse_jacobian_coefficient(t):  # type: ignore[no-untyped-def]
    """``1/t^2 - (1 + cos t)/(2 t sin t)``, the ``S^2`` coefficient of ``J_l^-1``."""
    if t < SMALL:
        return 1.0 / 12.0 + t * t / 720.0
    return 1.0 / (t * t) - 1.0 / (2.0 * t * math.tan(0.5 * t))


@jit
def skew_poly(phi, c0, c1, c2):  # type: ignore[no-untyped-def]
    """``c0 I + c1 S(phi) + c2 S(phi)^2`` as a row-major 9-tuple (``S^2 = phi phi^T - t^2 I``)."""
    x, y, z = phi
    t2 = x * x + y * y + z * z
    d = c0 - c2 * t2
    return (
        d + c2 * x * x, -c1 * z + c2 * x * y, c1 * y + c2 * x * z,
        c1 * z + c2 * y * x, d + c2 * y * y, -c1 * x + c2 * y * z,
        -c1 * y + c2 * z * x, c1 * x + c2 * z * y, d + c2 * z * z,
    )


@jit
def left_jacobian(phi):  # type: ignore[no-untyped-def]
    """``J_l(phi) = I + (1 - cos t)/t^2 S + (t - sin t)/t^3 S^2`` (``t = |phi|``).

    The world-frame (left) Jacobian: ``d Exp(phi) = S(J_l dphi) Exp(phi)``.
    """
    t = math.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    b, c = jacobian_coefficients(t)
    return skew_poly(phi, 1.0, b, c)


@jit
def left_jacobian_inv(phi):  # type: ignore[no-untyped-def]
    """``J_l(phi)^-1 = I - S/2 + (1/t^2 - (1 + cos t)/(2 t sin t)) S^2`` (``|phi| < 2 pi``)."""
    t = math.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    return skew_poly(phi, 1.0, -0.5, inverse_jacobian_coefficient(t))


@jit
def matvec(m, v):  # type: ignore[no-untyped-def]
    """Row-major 3x3 ``m`` times 3-vector ``v``."""
    return (
        m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
        m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
        m[6] * v[0] + m[7] * v[1] + m[8] * v[2],
    )
