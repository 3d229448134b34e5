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

Every formula is the compiled core (:mod:`dualarm.core.control`, :mod:`dualarm.core.quat`)
broadcast over leading axes by ``numba.vectorize``/``guvectorize``. Two definitions stay
numpy: ``e_p = p_d - p_a`` (any dimension, points included) and, for a full-matrix gain, the
product ``K e`` that the core's per-component command then takes with a unit gain.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from dualarm.core import control as _cc
from dualarm.core.quat import qangle
from dualarm.errors import InvalidInputError
from dualarm.ufuncs import Array, last_axis, lazy_gufunc, lazy_ufunc, put4, vec3, vec4


# ------------------------------------------------------------------------- kernels
@lazy_gufunc(["void(float64[:], float64[:], float64[:])"], "(n),(n)->(n)")
def _orientation_error(q_d, q_a, out):  # type: ignore[no-untyped-def]
    put4(out, _cc.orientation_error(vec4(q_d), vec4(q_a)))


@lazy_gufunc(["void(float64[:], float64[:], float64[:])"], "(n),(m)->(n)")
def _error_rate(q_e, omega_a, out):  # type: ignore[no-untyped-def]
    put4(out, _cc.orientation_error_rate(vec4(q_e), vec3(omega_a)))


@lazy_gufunc(["void(float64[:], float64[:], float64[:])"], "(n),(m)->(n)")
def _error_rate_printed(q_e, omega_a, out):  # type: ignore[no-untyped-def]
    put4(out, _cc.orientation_error_rate_printed(vec4(q_e), vec3(omega_a)))


@lazy_gufunc(["void(float64[:], float64[:])"], "(n)->()")
def _angle(q, out):  # type: ignore[no-untyped-def]
    out[0] = qangle(vec4(q))


@lazy_ufunc(["float64(float64, float64, float64, float64, boolean)"])
def _command(error, gain, alpha, v_rd, compensate):  # type: ignore[no-untyped-def]
    return _cc.command_component(error, gain, alpha, v_rd, compensate)


# -------------------------------------------------------------------- public faces
def position_error(p_d: ArrayLike, p_a: ArrayLike) -> Array:
    """``e_p = p_d - p_a`` (m)."""
    return np.asarray(p_d, dtype=np.float64) - np.asarray(p_a, dtype=np.float64)


def orientation_error(q_d: ArrayLike, q_a: ArrayLike) -> Array:
    """``Q_e = Q_d (x) Q_a^-1`` with ``eta_e >= 0``."""
    return _orientation_error(last_axis(q_d, 4, "q_d"), last_axis(q_a, 4, "q_a"))


def orientation_error_rate(q_e: ArrayLike, omega_a: ArrayLike) -> Array:
    """Corrected propagation of ``Q_e`` (erratum 1): ``-1/2 Q_e (x) [0, omega_a]``."""
    return _error_rate(last_axis(q_e, 4, "q_e"), last_axis(omega_a, 3, "omega_a"))


def orientation_error_rate_printed(q_e: ArrayLike, omega_a: ArrayLike) -> Array:
    """The propagation as printed in the paper (``abs_ori_prop``), kept to show the erratum.

    ``eta_dot = -1/2 eps^T omega``, ``eps_dot = 1/2 (eta I - S(eps)) omega``.
    """
    return _error_rate_printed(last_axis(q_e, 4, "q_e"), last_axis(omega_a, 3, "omega_a"))


def orientation_angle(q_e: ArrayLike) -> Array:
    """Angle (rad) of the error rotation: ``2 atan2(|eps_e|, |eta_e|)``."""
    return _angle(last_axis(q_e, 4, "q_e"))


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
    if k.ndim > 1:  # full gain: the product K e, then the core's term with a unit gain
        e = np.einsum("ij,...j->...i", k, e)
        k = np.ones(())
    if not compensate:
        return _command(e, k, 0.5, 0.0, False)
    if v_rd is None:
        raise InvalidInputError("the compensated command needs v_rd")
    a = np.asarray(alpha, dtype=np.float64)[..., None]
    return _command(e, k, a, np.asarray(v_rd, dtype=np.float64), True)
