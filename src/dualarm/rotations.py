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

Every function here is the compiled core (:mod:`dualarm.core.quat`) broadcast over leading
axes by ``numba.guvectorize`` (built on first call, cached on disk); this module only
validates shapes and values. The small ``_v3``/``_v4``/``_m9``/``_put*`` helpers move
tuples in and out of the gufunc arrays (also used by :mod:`dualarm.frames` and
:mod:`dualarm.feedback`); the constant ``_D*`` arrays only give gufunc outputs their core
shape (numba needs every output dimension to appear among the inputs).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from dualarm.core import quat as _q
from dualarm.errors import InvalidInputError
from dualarm.ufuncs import (
    SHAPE3,
    SHAPE4,
    SHAPE33,
    Array,
    last_axis,
    lazy_gufunc,
    mat9,
    put3,
    put4,
    put9,
    vec3,
    vec4,
)

_V_M = ["void(float64[:], float64[:, :])"]
_V_V = ["void(float64[:], float64[:])"]
_VV_V = ["void(float64[:], float64[:], float64[:])"]


# ------------------------------------------------------------------------- kernels
@lazy_gufunc(_V_M, "(n)->(n,n)")
def _skew(v, out):  # type: ignore[no-untyped-def]
    put9(out, _q.skew(vec3(v)))


@lazy_gufunc(_VV_V, "(n),(n)->(n)")
def _mul(a, b, out):  # type: ignore[no-untyped-def]
    put4(out, _q.qmul(vec4(a), vec4(b)))


@lazy_gufunc(_V_V, "(n)->(n)")
def _conj(q, out):  # type: ignore[no-untyped-def]
    put4(out, _q.qconj(vec4(q)))


@lazy_gufunc(_VV_V, "(n)->(n),()")
def _normalize(q, out, norm):  # type: ignore[no-untyped-def]
    t = vec4(q)
    norm[0] = _q.qnorm(t)
    put4(out, _q.qnormalize(t))


@lazy_gufunc(_V_V, "(n)->(n)")
def _positive(q, out):  # type: ignore[no-untyped-def]
    put4(out, _q.qpositive(vec4(q)))


@lazy_gufunc(_VV_V, "(m),(n)->(n)")
def _exp(phi, shape4, out):  # type: ignore[no-untyped-def]
    put4(out, _q.qexp(vec3(phi)))


@lazy_gufunc(_VV_V, "(n),(m)->(m)")
def _log(q, shape3, out):  # type: ignore[no-untyped-def]
    put3(out, _q.qlog(vec4(q)))


@lazy_gufunc(["void(float64[:], float64, float64[:])"], "(n),()->(n)")
def _pow(q, s, out):  # type: ignore[no-untyped-def]
    put4(out, _q.qpow(vec4(q), s))


@lazy_gufunc(_VV_V, "(n),(m)->(m)")
def _rotate(q, v, out):  # type: ignore[no-untyped-def]
    put3(out, _q.qrotate(vec4(q), vec3(v)))


@lazy_gufunc(["void(float64[:], float64[:, :], float64[:, :])"], "(n),(m,m)->(m,m)")
def _to_matrix(q, shape33, out):  # type: ignore[no-untyped-def]
    put9(out, _q.to_matrix(vec4(q)))


@lazy_gufunc(["void(float64[:, :], float64[:], float64[:])"], "(n,n),(m)->(m)")
def _from_matrix(r, shape4, out):  # type: ignore[no-untyped-def]
    put4(out, _q.qpositive(_q.from_matrix(mat9(r))))


@lazy_gufunc(_V_M, "(n)->(n,n)")
def _so3_exp(phi, out):  # type: ignore[no-untyped-def]
    put9(out, _q.to_matrix(_q.qexp(vec3(phi))))


@lazy_gufunc(["void(float64[:, :], float64[:])"], "(n,n)->(n)")
def _so3_log(r, out):  # type: ignore[no-untyped-def]
    put3(out, _q.qlog(_q.qpositive(_q.from_matrix(mat9(r)))))


@lazy_gufunc(_V_M, "(n)->(n,n)")
def _left_jacobian(phi, out):  # type: ignore[no-untyped-def]
    put9(out, _q.left_jacobian(vec3(phi)))


@lazy_gufunc(_V_M, "(n)->(n,n)")
def _left_jacobian_inv(phi, out):  # type: ignore[no-untyped-def]
    put9(out, _q.left_jacobian_inv(vec3(phi)))


# -------------------------------------------------------------------- public faces
def skew(v: ArrayLike) -> Array:
    """Skew-symmetric matrix ``S(v)`` with ``S(v) w = v x w``; shape ``(..., 3, 3)``."""
    return _skew(last_axis(v, 3, "v"))


def quat_mul(a: ArrayLike, b: ArrayLike) -> Array:
    """Hamilton product ``a (x) b`` of quaternions ``(w, x, y, z)``."""
    return _mul(last_axis(a, 4, "a"), last_axis(b, 4, "b"))


def quat_conj(q: ArrayLike) -> Array:
    """Conjugate ``{eta, -eps}``; the inverse of a unit quaternion."""
    return _conj(last_axis(q, 4, "q"))


def quat_normalize(q: ArrayLike, name: str = "quaternion") -> Array:
    """Return ``q / |q|``; raise :class:`InvalidInputError` for a zero or non-finite ``q``."""
    q = last_axis(q, 4, name)
    if np.all(np.isfinite(q)):
        with np.errstate(divide="ignore", invalid="ignore"):  # a zero q raises below
            out, n = _normalize(q)
        if not np.any(n < 1e-12):
            return out
    raise InvalidInputError(
        f"{name} must be a finite, non-zero quaternion (w, x, y, z); got {q.tolist()}"
    )


def quat_positive(q: ArrayLike) -> Array:
    """Flip ``q`` to ``-q`` where ``w < 0`` (same rotation, shortest-path representative)."""
    return _positive(last_axis(q, 4, "q"))


def quat_from_rotvec(phi: ArrayLike) -> Array:
    """``Exp``: rotation vector (rad) to unit quaternion ``{cos(t/2), sin(t/2) axis}``."""
    return _exp(last_axis(phi, 3, "phi"), SHAPE4)


def quat_to_rotvec(q: ArrayLike) -> Array:
    """``Log``: unit quaternion to the shortest rotation vector (angle in ``[0, pi]``)."""
    return _log(last_axis(q, 4, "q"), SHAPE3)


def quat_pow(q: ArrayLike, t: ArrayLike) -> Array:
    """Shortest-path power ``q^t = Exp(t Log(q))`` for scalar or broadcastable ``t``."""
    q = last_axis(q, 4, "q")
    return _pow(q, np.asarray(t, dtype=np.float64))


def quat_rotate(q: ArrayLike, v: ArrayLike) -> Array:
    """Rotate vectors ``v`` by unit quaternions ``q``: ``R(q) v``."""
    return _rotate(last_axis(q, 4, "q"), last_axis(v, 3, "v"))


def quat_to_matrix(q: ArrayLike) -> Array:
    """Rotation matrix of unit quaternion ``q``; shape ``(..., 3, 3)``."""
    return _to_matrix(last_axis(q, 4, "q"), SHAPE33)


def _as_matrix(r: ArrayLike) -> Array:
    a = np.asarray(r, dtype=np.float64)
    if a.shape[-2:] != (3, 3):
        raise InvalidInputError(f"rotation matrices must have shape (..., 3, 3), got {a.shape}")
    return a


def matrix_to_quat(r: ArrayLike) -> Array:
    """Unit quaternion (``w >= 0``) of rotation matrices ``r`` (Shepperd's method)."""
    return _from_matrix(_as_matrix(r), SHAPE4)


def so3_exp(phi: ArrayLike) -> Array:
    """Rotation matrix ``Exp(phi)`` of a rotation vector (Rodrigues)."""
    return _so3_exp(last_axis(phi, 3, "phi"))


def so3_log(r: ArrayLike) -> Array:
    """Shortest rotation vector ``Log(R)``."""
    return _so3_log(_as_matrix(r))


def left_jacobian(phi: ArrayLike) -> Array:
    """Left Jacobian of SO(3): ``d/dt Exp(phi) = S(J_l(phi) phi_dot) Exp(phi)``.

    ``J_l = I + (1 - cos t)/t^2 S + (t - sin t)/t^3 S^2`` with ``t = |phi|``.
    """
    return _left_jacobian(last_axis(phi, 3, "phi"))


def right_jacobian(phi: ArrayLike) -> Array:
    """Right Jacobian of SO(3): ``d/dt Exp(phi) = Exp(phi) S(J_r(phi) phi_dot)``; ``J_l(-phi)``."""
    return left_jacobian(-np.asarray(phi, dtype=np.float64))


def left_jacobian_inv(phi: ArrayLike) -> Array:
    """Inverse of :func:`left_jacobian`: ``I - S/2 + (1/t^2 - (1 + cos t)/(2 t sin t)) S^2``.

    Valid for ``|phi| < 2 pi``; shortest rotation vectors have ``|phi| <= pi``.
    """
    return _left_jacobian_inv(last_axis(phi, 3, "phi"))


def right_jacobian_inv(phi: ArrayLike) -> Array:
    """Inverse of :func:`right_jacobian`; equals ``left_jacobian_inv(-phi)``."""
    return left_jacobian_inv(-np.asarray(phi, dtype=np.float64))
