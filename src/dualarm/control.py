"""Absolute-task errors and feedback (paper ``pa_law``, ``angular_control``, ``trivial``).

World frame throughout; quaternions ``(w, x, y, z)``.

* position error ``e_p = p_d - p_a`` (m);
* orientation error ``Q_e = Q_d (x) Q_a^-1 = {eta_e, eps_e}``, flipped so that
  ``eta_e >= 0`` (shortest path; at ``eta_e = 0`` exactly the product is kept as computed);
* feedback ``v_ad = [Kp e_p; Kw eps_e]``; the compensated law adds ``-(alpha - 1/2) v_rd``.

Erratum 1: for constant ``Q_d`` and world-frame ``omega_a`` the error propagates as
``Q_e_dot = -1/2 Q_e (x) [0, omega_a]``, i.e. ``eta_e_dot = +1/2 eps_e . omega_a`` and
``eps_e_dot = -1/2 (eta_e I + S(eps_e)) omega_a`` (:func:`orientation_error_rate`); the
paper prints the opposite sign (:func:`orientation_error_rate_printed`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from dualarm.errors import InvalidInputError
from dualarm.rotations import Array, quat_conj, quat_mul, quat_positive


def position_error(p_d: ArrayLike, p_a: ArrayLike) -> Array:
    """``e_p = p_d - p_a`` (m)."""
    return np.asarray(p_d, dtype=np.float64) - np.asarray(p_a, dtype=np.float64)


def orientation_error(q_d: ArrayLike, q_a: ArrayLike) -> Array:
    """``Q_e = Q_d (x) Q_a^-1`` with ``eta_e >= 0``."""
    return quat_positive(quat_mul(q_d, quat_conj(q_a)))


def orientation_error_rate(q_e: ArrayLike, omega_a: ArrayLike) -> Array:
    """Corrected propagation of ``Q_e`` (erratum 1): ``-1/2 Q_e (x) [0, omega_a]``."""
    w = np.asarray(omega_a, dtype=np.float64)
    zero = np.zeros(w.shape[:-1] + (1,))
    return -0.5 * quat_mul(q_e, np.concatenate([zero, w], -1))


def orientation_error_rate_printed(q_e: ArrayLike, omega_a: ArrayLike) -> Array:
    """The propagation as printed in the paper (``abs_ori_prop``), kept to show the erratum.

    ``eta_dot = -1/2 eps^T omega``, ``eps_dot = 1/2 (eta I - S(eps)) omega``.
    """
    q = np.asarray(q_e, dtype=np.float64)
    w = np.asarray(omega_a, dtype=np.float64)
    eta = q[..., :1]
    eps = q[..., 1:]
    eta_dot = -0.5 * np.sum(eps * w, -1, keepdims=True)
    eps_dot = 0.5 * (eta * w - np.cross(eps, w))
    return np.concatenate([eta_dot, eps_dot], -1)


def orientation_angle(q_e: ArrayLike) -> Array:
    """Angle (rad) of the error rotation: ``2 atan2(|eps_e|, |eta_e|)``."""
    q = np.asarray(q_e, dtype=np.float64)
    return 2.0 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(q[..., 0]))


def absolute_command(
    error: ArrayLike,
    gain: ArrayLike,
    alpha: ArrayLike = 0.5,
    v_rd: ArrayLike | None = None,
    compensate: bool = False,
) -> Array:
    """One channel of the absolute feedback: ``K e`` (``- (alpha - 1/2) v_rd`` if compensated).

    Args:
        error: ``e_p`` (m) or ``eps_e`` (dimensionless), shape ``(..., n)``.
        gain: scalar, diagonal ``(n,)`` or ``(n, n)`` positive-definite gain (1/s).
        alpha: the channel's cooperation parameter.
        v_rd: the channel's desired relative velocity (needed if ``compensate``).
        compensate: add the paper's ``trivial`` cancellation term.

    """
    e = np.asarray(error, dtype=np.float64)
    k = np.asarray(gain, dtype=np.float64)
    out = k * e if k.ndim <= 1 else np.einsum("ij,...j->...i", k, e)
    if compensate:
        if v_rd is None:
            raise InvalidInputError("the compensated command needs v_rd")
        out = out - (np.asarray(alpha)[..., None] - 0.5) * np.asarray(v_rd)
    return out
