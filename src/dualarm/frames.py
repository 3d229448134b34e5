"""Cooperative task space (CTS) and its extension with a cooperation parameter (ECTS).

All quantities are in the **world** frame; twists are ``v = [p_dot; omega]`` (m/s, rad/s),
quaternions ``(w, x, y, z)``. Functions broadcast over leading axes.

* relative frame: ``p_r = p2 - p1``, ``R_r = R1^T R2`` (``Q_r = Q1^-1 (x) Q2``);
  relative twist ``v_r = v2 - v1``;
* CTS absolute frame: ``p_a = (p1 + p2)/2``, ``R_a = R1 Exp(1/2 Log(R1^T R2))``;
* ECTS absolute frame: ``p_aE = a_p p1 + (1 - a_p) p2``, ``R_aE = R1 Exp((1 - a_w) phi)``
  with ``phi = Log(R1^T R2)``; ``a = 1`` gives frame 1, ``a = 0`` frame 2, ``a = 0.5`` CTS;
* ``Lambda(a_p, a_w) = diag(a_p I3, a_w I3)`` and the resolution (paper ``two_alphas_res``)
  ``v1d = v_ad - (I - Lambda) v_rd``, ``v2d = v_ad + Lambda v_rd``;
* disturbance (paper ``vr_disturbance``): ``(v1 + v2)/2 = (Lambda - I/2) v_r + v_aE``.

The CTS average ``omega_a = (omega1 + omega2)/2`` is exact only when the relative rotation
axis is constant (erratum 2 in ``MATH.md``). The exact angular velocity of ``R_aE`` is
``omega_aE = omega1 + R1 J_l(b phi) (b phi_dot + b_dot phi)`` with ``b = 1 - a_w`` and
``phi_dot = J_r(phi)^-1 R2^T (omega2 - omega1)``; :func:`extended_absolute_twist_matrices`
returns it as two 6x6 blocks, the basis of the exact robot Jacobians.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from dualarm.rotations import (
    Array,
    left_jacobian,
    quat_conj,
    quat_from_rotvec,
    quat_mul,
    quat_to_matrix,
    quat_to_rotvec,
    right_jacobian_inv,
)


def _f(x: ArrayLike) -> Array:
    return np.asarray(x, dtype=np.float64)


def relative_rotvec(q1: ArrayLike, q2: ArrayLike) -> Array:
    """``phi = Log(R1^T R2)``: the shortest relative rotation vector, in frame 1 (rad)."""
    return quat_to_rotvec(quat_mul(quat_conj(q1), q2))


def relative_frame(
    p1: ArrayLike, q1: ArrayLike, p2: ArrayLike, q2: ArrayLike
) -> tuple[Array, Array]:
    """Relative frame ``(p_r, Q_r) = (p2 - p1, Q1^-1 (x) Q2)`` (paper ``relative_frame``)."""
    return _f(p2) - _f(p1), quat_mul(quat_conj(q1), q2)


def extended_absolute_frame(
    p1: ArrayLike,
    q1: ArrayLike,
    p2: ArrayLike,
    q2: ArrayLike,
    alpha_p: ArrayLike,
    alpha_w: ArrayLike | None = None,
) -> tuple[Array, Array]:
    """ECTS absolute frame (paper ``extended_absolute_frame``).

    ``p_aE = a_p p1 + (1 - a_p) p2`` and ``Q_aE = Q1 (x) Exp((1 - a_w) Log(Q1^-1 (x) Q2))``.
    ``alpha_w`` defaults to ``alpha_p``. Returns ``(p_aE, Q_aE)``.
    """
    a_p = _f(alpha_p)
    a_w = a_p if alpha_w is None else _f(alpha_w)
    p = a_p[..., None] * _f(p1) + (1.0 - a_p[..., None]) * _f(p2)
    phi = relative_rotvec(q1, q2)
    q = quat_mul(q1, quat_from_rotvec((1.0 - a_w)[..., None] * phi))
    return p, q


def absolute_frame(
    p1: ArrayLike, q1: ArrayLike, p2: ArrayLike, q2: ArrayLike
) -> tuple[Array, Array]:
    """CTS absolute frame: ``p_a = (p1 + p2)/2``, ``Q_a = Q1 (x) Exp(Log(Q1^-1 (x) Q2)/2)``."""
    return extended_absolute_frame(p1, q1, p2, q2, 0.5, 0.5)


def cooperation_matrix(alpha_p: ArrayLike, alpha_w: ArrayLike) -> Array:
    """``Lambda(a_p, a_w) = diag(a_p I3, a_w I3)``; shape ``(..., 6, 6)``."""
    a_p = _f(alpha_p)
    a_w = _f(alpha_w)
    d = np.concatenate(
        [np.repeat(a_p[..., None], 3, -1), np.repeat(a_w[..., None], 3, -1)], -1
    )
    return d[..., None] * np.eye(6)


def _lambda_vec(alpha_p: ArrayLike, alpha_w: ArrayLike, n: int) -> Array:
    """Diagonal of Lambda for twists of length ``n`` (6: pose, otherwise points: a_p only)."""
    a_p = _f(alpha_p)[..., None]
    if n == 6:
        a_w = _f(alpha_w)[..., None]
        return np.concatenate([np.repeat(a_p, 3, -1), np.repeat(a_w, 3, -1)], -1)
    return np.repeat(a_p, n, -1)


def resolve(
    v_ad: ArrayLike, v_rd: ArrayLike, alpha_p: ArrayLike, alpha_w: ArrayLike | None = None
) -> tuple[Array, Array]:
    """Resolve cooperative twists into end-effector twists (paper ``two_alphas_res``).

    ``v1d = v_ad - (I - Lambda) v_rd``, ``v2d = v_ad + Lambda v_rd``. For 6-vectors Lambda is
    ``diag(a_p I3, a_w I3)``; for n-D point velocities (n != 6) it is ``a_p I_n``.
    """
    v_ad = _f(v_ad)
    v_rd = _f(v_rd)
    lam = _lambda_vec(alpha_p, alpha_p if alpha_w is None else alpha_w, v_rd.shape[-1])
    return v_ad - (1.0 - lam) * v_rd, v_ad + lam * v_rd


def cts_twists(v1: ArrayLike, v2: ArrayLike) -> tuple[Array, Array]:
    """CTS twist map (paper ``cts_relationship``): ``v_a = (v1 + v2)/2``, ``v_r = v2 - v1``."""
    v1 = _f(v1)
    v2 = _f(v2)
    return 0.5 * (v1 + v2), v2 - v1


def cts_inverse(v_a: ArrayLike, v_r: ArrayLike) -> tuple[Array, Array]:
    """Inverse CTS map (paper ``cts_inv``): ``v1 = v_a - v_r/2``, ``v2 = v_a + v_r/2``."""
    return resolve(v_a, v_r, 0.5, 0.5)


def ects_twists(
    v1: ArrayLike, v2: ArrayLike, alpha_p: ArrayLike, alpha_w: ArrayLike | None = None
) -> tuple[Array, Array]:
    """ECTS twist map: ``v_aE = Lambda v1 + (I - Lambda) v2``, ``v_r = v2 - v1``."""
    v1 = _f(v1)
    v2 = _f(v2)
    lam = _lambda_vec(alpha_p, alpha_p if alpha_w is None else alpha_w, v1.shape[-1])
    return lam * v1 + (1.0 - lam) * v2, v2 - v1


def disturbance(
    v_r: ArrayLike, v_ae: ArrayLike, alpha_p: ArrayLike, alpha_w: ArrayLike | None = None
) -> Array:
    """The symmetric absolute twist seen under an ECTS split (paper ``vr_disturbance``).

    ``v_a = (Lambda - I/2) v_r + v_aE``.
    """
    v_r = _f(v_r)
    lam = _lambda_vec(alpha_p, alpha_p if alpha_w is None else alpha_w, v_r.shape[-1])
    return (lam - 0.5) * v_r + _f(v_ae)


def extended_absolute_twist_matrices(
    q1: ArrayLike, q2: ArrayLike, alpha_p: ArrayLike, alpha_w: ArrayLike | None = None
) -> tuple[Array, Array]:
    """Exact ECTS twist map as blocks ``(A1, A2)``: ``v_aE = A1 v1 + A2 v2`` for fixed alphas.

    Linear part: ``a_p I3`` and ``(1 - a_p) I3``. Angular part, with ``b = 1 - a_w``,
    ``phi = Log(R1^T R2)`` and ``M = b R1 J_l(b phi) J_r(phi)^-1 R2^T``:
    ``omega_aE = (I - M) omega1 + M omega2``. Shapes ``(..., 6, 6)``.
    """
    a_p = _f(alpha_p)
    a_w = a_p if alpha_w is None else _f(alpha_w)
    b = 1.0 - a_w
    phi = relative_rotvec(q1, q2)
    r1 = quat_to_matrix(q1)
    r2 = quat_to_matrix(q2)
    m = b[..., None, None] * (
        r1 @ left_jacobian(b[..., None] * phi) @ right_jacobian_inv(phi)
        @ np.swapaxes(r2, -1, -2)
    )
    shape = m.shape[:-2]
    a1 = np.zeros(shape + (6, 6))
    a2 = np.zeros(shape + (6, 6))
    eye = np.eye(3)
    a1[..., :3, :3] = a_p[..., None, None] * eye
    a2[..., :3, :3] = (1.0 - a_p)[..., None, None] * eye
    a1[..., 3:, 3:] = eye - m
    a2[..., 3:, 3:] = m
    return a1, a2


def absolute_twist_matrices(q1: ArrayLike, q2: ArrayLike) -> tuple[Array, Array]:
    """Exact CTS twist map ``v_a = A1 v1 + A2 v2`` (erratum 2); see the ECTS version."""
    return extended_absolute_twist_matrices(q1, q2, 0.5, 0.5)


def extended_absolute_alpha_rates(
    p1: ArrayLike, q1: ArrayLike, p2: ArrayLike, q2: ArrayLike
) -> tuple[Array, Array]:
    """Partial rates of the ECTS frame with respect to the cooperation parameters.

    Returns ``(d p_aE / d a_p, omega per unit a_w_dot) = (p1 - p2, -R1 phi)``: the full ECTS
    twist is ``A1 v1 + A2 v2 + [ (p1 - p2) a_p_dot ; -R1 phi a_w_dot ]``.
    """
    phi = relative_rotvec(q1, q2)
    return _f(p1) - _f(p2), -np.einsum("...ij,...j->...i", quat_to_matrix(q1), phi)


def extended_absolute_twist(
    p1: ArrayLike,
    q1: ArrayLike,
    p2: ArrayLike,
    q2: ArrayLike,
    v1: ArrayLike,
    v2: ArrayLike,
    alpha_p: ArrayLike,
    alpha_w: ArrayLike | None = None,
    alpha_p_dot: ArrayLike = 0.0,
    alpha_w_dot: ArrayLike = 0.0,
) -> Array:
    """Exact twist ``[p_aE_dot; omega_aE]`` of the ECTS frame, including the alpha-rate terms."""
    a1, a2 = extended_absolute_twist_matrices(q1, q2, alpha_p, alpha_w)
    dp, dw = extended_absolute_alpha_rates(p1, q1, p2, q2)
    v = np.einsum("...ij,...j->...i", a1, _f(v1)) + np.einsum("...ij,...j->...i", a2, _f(v2))
    return v + np.concatenate(
        [dp * _f(alpha_p_dot)[..., None], dw * _f(alpha_w_dot)[..., None]], -1
    )


def absolute_twist(
    p1: ArrayLike, q1: ArrayLike, p2: ArrayLike, q2: ArrayLike, v1: ArrayLike, v2: ArrayLike
) -> Array:
    """Exact twist ``[p_a_dot; omega_a]`` of the CTS absolute frame (erratum 2)."""
    return extended_absolute_twist(p1, q1, p2, q2, v1, v2, 0.5, 0.5)
