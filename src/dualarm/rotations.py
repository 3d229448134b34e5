"""Unit quaternions and SO(3), vectorised over leading axes.

Conventions (used throughout dualarm):

* quaternions are ``(w, x, y, z)`` arrays of shape ``(..., 4)``, Hamilton product,
  ``Q = {eta, eps}`` with ``eta = w`` and ``eps = (x, y, z)``;
* rotation vectors ``phi = theta * axis`` (rad) have shape ``(..., 3)``;
* rotation matrices have shape ``(..., 3, 3)``;
* angular velocities are in the **world** frame: ``Q_dot = 1/2 [0, omega] (x) Q`` and
  ``R_dot = S(omega) R``.

``Log`` always returns the shortest rotation (angle in ``[0, pi]``): the quaternion is first
flipped so that ``w >= 0`` (``Q`` and ``-Q`` are the same rotation). At exactly ``w = 0`` the
flip keeps ``Q`` as given, so the returned angle is ``pi``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dualarm.errors import InvalidInputError

Array = NDArray[np.float64]

_SMALL = 1e-4  # angle below which Taylor series replace the closed forms


def _as(x: ArrayLike, last: int, name: str) -> Array:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != last:
        raise InvalidInputError(f"{name} must have last axis of length {last}, got shape {a.shape}")
    return a


def skew(v: ArrayLike) -> Array:
    """Skew-symmetric matrix ``S(v)`` with ``S(v) w = v x w``; shape ``(..., 3, 3)``."""
    v = _as(v, 3, "v")
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def quat_mul(a: ArrayLike, b: ArrayLike) -> Array:
    """Hamilton product ``a (x) b`` of quaternions ``(w, x, y, z)``."""
    a = _as(a, 4, "a")
    b = _as(b, 4, "b")
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )


def quat_conj(q: ArrayLike) -> Array:
    """Conjugate ``{eta, -eps}``; the inverse of a unit quaternion."""
    q = _as(q, 4, "q")
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q: ArrayLike, name: str = "quaternion") -> Array:
    """Return ``q / |q|``; raise :class:`InvalidInputError` for a zero or non-finite ``q``."""
    q = _as(q, 4, name)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(q)) or np.any(n < 1e-12):
        raise InvalidInputError(
            f"{name} must be a finite, non-zero quaternion (w, x, y, z); got {q.tolist()}"
        )
    return q / n


def quat_positive(q: ArrayLike) -> Array:
    """Flip ``q`` to ``-q`` where ``w < 0`` (same rotation, shortest-path representative)."""
    q = _as(q, 4, "q")
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_from_rotvec(phi: ArrayLike) -> Array:
    """``Exp``: rotation vector (rad) to unit quaternion ``{cos(t/2), sin(t/2) axis}``."""
    phi = _as(phi, 3, "phi")
    t = np.linalg.norm(phi, axis=-1)
    small = t < _SMALL
    ts = np.where(small, 1.0, t)
    # sin(t/2)/t with its Taylor series near 0
    k = np.where(small, 0.5 - t * t / 48.0, np.sin(0.5 * ts) / ts)
    return np.concatenate([np.cos(0.5 * t)[..., None], k[..., None] * phi], -1)


def quat_to_rotvec(q: ArrayLike) -> Array:
    """``Log``: unit quaternion to the shortest rotation vector (angle in ``[0, pi]``)."""
    q = quat_positive(q)
    w = q[..., 0]
    e = q[..., 1:]
    n = np.linalg.norm(e, axis=-1)
    small = n < _SMALL
    ns = np.where(small, 1.0, n)
    ws = np.where(w == 0.0, 1.0, w)
    # 2 atan2(n, w) / n, with 2/w (1 - n^2/(3 w^2)) near n = 0
    k = np.where(small, 2.0 / ws * (1.0 - n * n / (3.0 * ws * ws)), 2.0 * np.arctan2(n, w) / ns)
    return k[..., None] * e


def quat_pow(q: ArrayLike, t: ArrayLike) -> Array:
    """Shortest-path power ``q^t = Exp(t Log(q))`` for scalar or broadcastable ``t``."""
    t = np.asarray(t, dtype=np.float64)
    return quat_from_rotvec(t[..., None] * quat_to_rotvec(q))


def quat_rotate(q: ArrayLike, v: ArrayLike) -> Array:
    """Rotate vectors ``v`` by unit quaternions ``q``: ``R(q) v``."""
    q = _as(q, 4, "q")
    v = _as(v, 3, "v")
    w = q[..., :1]
    e = q[..., 1:]
    t = 2.0 * np.cross(e, v)
    return v + w * t + np.cross(e, t)


def quat_to_matrix(q: ArrayLike) -> Array:
    """Rotation matrix of unit quaternion ``q``; shape ``(..., 3, 3)``."""
    q = _as(q, 4, "q")
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def matrix_to_quat(r: ArrayLike) -> Array:
    """Unit quaternion (``w >= 0``) of rotation matrices ``r`` (Shepperd's method)."""
    r = np.asarray(r, dtype=np.float64)
    if r.shape[-2:] != (3, 3):
        raise InvalidInputError(f"rotation matrices must have shape (..., 3, 3), got {r.shape}")
    flat = r.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for i, m in enumerate(flat):
        tr = m[0, 0] + m[1, 1] + m[2, 2]
        if tr > 0:
            s = 2.0 * np.sqrt(tr + 1.0)
            out[i] = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s,
                      (m[1, 0] - m[0, 1]) / s]
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            out[i] = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s,
                      (m[0, 2] + m[2, 0]) / s]
        elif m[1, 1] > m[2, 2]:
            s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
            out[i] = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s,
                      (m[1, 2] + m[2, 1]) / s]
        else:
            s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
            out[i] = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s,
                      (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    out = quat_positive(out / np.linalg.norm(out, axis=-1, keepdims=True))
    return out.reshape(r.shape[:-2] + (4,))


def so3_exp(phi: ArrayLike) -> Array:
    """Rotation matrix ``Exp(phi)`` of a rotation vector (Rodrigues)."""
    return quat_to_matrix(quat_from_rotvec(phi))


def so3_log(r: ArrayLike) -> Array:
    """Shortest rotation vector ``Log(R)``."""
    return quat_to_rotvec(matrix_to_quat(r))


def _jacobian_coefficients(phi: Array) -> tuple[Array, Array, Array]:
    """Return ``theta``, ``(1 - cos t)/t^2`` and ``(t - sin t)/t^3`` with series near 0."""
    t = np.linalg.norm(phi, axis=-1)
    small = t < _SMALL
    ts = np.where(small, 1.0, t)
    t2 = t * t
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(ts)) / (ts * ts))
    c = np.where(small, 1.0 / 6.0 - t2 / 120.0, (ts - np.sin(ts)) / (ts**3))
    return t, b, c


def left_jacobian(phi: ArrayLike) -> Array:
    """Left Jacobian of SO(3): ``d/dt Exp(phi) = S(J_l(phi) phi_dot) Exp(phi)``.

    ``J_l = I + (1 - cos t)/t^2 S + (t - sin t)/t^3 S^2`` with ``t = |phi|``.
    """
    phi = _as(phi, 3, "phi")
    _, b, c = _jacobian_coefficients(phi)
    s = skew(phi)
    return np.eye(3) + b[..., None, None] * s + c[..., None, None] * (s @ s)


def right_jacobian(phi: ArrayLike) -> Array:
    """Right Jacobian of SO(3): ``d/dt Exp(phi) = Exp(phi) S(J_r(phi) phi_dot)``; ``J_l(-phi)``."""
    return left_jacobian(-np.asarray(phi, dtype=np.float64))


def left_jacobian_inv(phi: ArrayLike) -> Array:
    """Inverse of :func:`left_jacobian`: ``I - S/2 + (1/t^2 - (1 + cos t)/(2 t sin t)) S^2``.

    Valid for ``|phi| < 2 pi``; shortest rotation vectors have ``|phi| <= pi``.
    """
    phi = _as(phi, 3, "phi")
    t = np.linalg.norm(phi, axis=-1)
    small = t < _SMALL
    ts = np.where(small, 1.0, t)
    d = np.where(
        small,
        1.0 / 12.0 + t * t / 720.0,
        1.0 / (ts * ts) - (1.0 + np.cos(ts)) / (2.0 * ts * np.sin(ts)),
    )
    s = skew(phi)
    return np.eye(3) - 0.5 * s + d[..., None, None] * (s @ s)


def right_jacobian_inv(phi: ArrayLike) -> Array:
    """Inverse of :func:`right_jacobian`; equals ``left_jacobian_inv(-phi)``."""
    return left_jacobian_inv(-np.asarray(phi, dtype=np.float64))
