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
axis is constant (erratum 2, ``docs/math.md#erratum-2``). The exact angular velocity of
``R_aE`` is
``omega_aE = omega1 + R1 J_l(b phi) (b phi_dot + b_dot phi)`` with ``b = 1 - a_w`` and
``phi_dot = J_r(phi)^-1 R2^T (omega2 - omega1)``; for fixed alphas it is
``(I - M) omega1 + M omega2`` with ``M = b J_l(b psi) J_l(psi)^-1``, ``psi = R1 phi``
(:func:`dualarm.core.frames.ects_block`); :func:`extended_absolute_twist_matrices` returns it
as two 6x6 blocks, the basis of the exact robot Jacobians.

Every formula is the compiled core (:mod:`dualarm.core.frames`) broadcast over leading axes
by ``numba.vectorize``/``guvectorize``; this module validates shapes, builds the diagonal of
``Lambda`` and stacks blocks.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from dualarm.core import frames as _cf
from dualarm.core.quat import qlog
from dualarm.errors import InvalidInputError
from dualarm.ufuncs import (
    SHAPE3,
    SHAPE66,
    Array,
    last_axis,
    lazy_gufunc,
    lazy_ufunc,
    put3,
    put4,
    vec3,
    vec4,
)

_F3 = ["float64(float64, float64, float64)"]
_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


# ------------------------------------------------------------------------- kernels
@lazy_ufunc(_F3)
def _blend(x1, x2, a):  # type: ignore[no-untyped-def]
    return _cf.blend(x1, x2, a)


@lazy_ufunc(_F3)
def _absolute_target(v_ad, v_rd, a):  # type: ignore[no-untyped-def]
    return _cf.absolute_target_component(v_ad, v_rd, a)


@lazy_gufunc(["void(float64, float64, float64, float64[:], float64[:])"], "(),(),()->(),()")
def _resolve(v_a, v_r, a, v1, v2):  # type: ignore[no-untyped-def]
    v1[0], v2[0] = _cf.resolve_component(v_a, v_r, a)


@lazy_gufunc(["void(float64[:], float64[:], float64[:])"], "(n),(n)->(n)")
def _relative_quat(q1, q2, out):  # type: ignore[no-untyped-def]
    put4(out, _cf.relative_quat(vec4(q1), vec4(q2)))


@lazy_gufunc(["void(float64[:], float64[:], float64[:], float64[:])"], "(n),(n),(m)->(m)")
def _relative_rotvec(q1, q2, shape3, out):  # type: ignore[no-untyped-def]
    put3(out, qlog(_cf.relative_quat(vec4(q1), vec4(q2))))


@lazy_gufunc(["void(float64[:], float64[:], float64[:], float64[:])"], "(n),(n),(m)->(m)")
def _relative_rotvec_world(q1, q2, shape3, out):  # type: ignore[no-untyped-def]
    put3(out, _cf.relative_rotvec_world(vec4(q1), vec4(q2)))


@lazy_gufunc(["void(float64[:], float64[:], float64, float64[:])"], "(n),(n),()->(n)")
def _ects_orientation(q1, q2, a_w, out):  # type: ignore[no-untyped-def]
    put4(out, _cf.ects_orientation(vec4(q1), vec4(q2), a_w))


@lazy_gufunc(["void(float64[:], float64[:], float64[:])"], "(n),(n)->(n)")
def _cts_orientation_branch(q1, q2, out):  # type: ignore[no-untyped-def]
    put4(out, _cf.cts_orientation(vec4(q1), vec4(q2)))


@lazy_gufunc(
    ["void(float64[:], float64[:], float64, float64, float64[:, :], float64[:, :], "
     "float64[:, :])"],
    "(n),(n),(),(),(k,k)->(k,k),(k,k)",
)
def _ects_matrices(q1, q2, a_p, a_w, shape66, a1, a2):  # type: ignore[no-untyped-def]
    m, _ = _cf.ects_block(vec4(q1), vec4(q2), a_w)
    a1[:, :] = 0.0
    a2[:, :] = 0.0
    for i in range(3):
        a1[i, i] = a_p  # Lambda and I - Lambda, linear part
        a2[i, i] = 1.0 - a_p
        for j in range(3):
            a1[3 + i, 3 + j] = -m[3 * i + j]  # I - M, M
            a2[3 + i, 3 + j] = m[3 * i + j]
        a1[3 + i, 3 + i] += 1.0


@lazy_gufunc(
    ["void(float64[:], float64[:], float64[:], float64[:], float64[:], float64[:], "
     "float64, float64, float64, float64, float64[:])"],
    "(n),(m),(n),(m),(k),(k),(),(),(),()->(k)",
)
def _ects_twist(  # type: ignore[no-untyped-def]
    p1, q1, p2, q2, v1, v2, a_p, a_w, a_p_dot, a_w_dot, out
):
    lin, ang = _cf.ects_twist(
        vec3(p1), vec4(q1), vec3(p2), vec4(q2), (v1[0], v1[1], v1[2]), (v1[3], v1[4], v1[5]),
        (v2[0], v2[1], v2[2]), (v2[3], v2[4], v2[5]), a_p, a_w, a_p_dot, a_w_dot,
    )
    out[0], out[1], out[2] = lin
    out[3], out[4], out[5] = ang


# -------------------------------------------------------------------- public faces
def _f(x: ArrayLike) -> Array:
    return np.asarray(x, dtype=np.float64)


def relative_rotvec(q1: ArrayLike, q2: ArrayLike) -> Array:
    """``phi = Log(R1^T R2)``: the shortest relative rotation vector, in frame 1 (rad)."""
    return _relative_rotvec(last_axis(q1, 4, "q1"), last_axis(q2, 4, "q2"), SHAPE3)


def relative_frame(
    p1: ArrayLike, q1: ArrayLike, p2: ArrayLike, q2: ArrayLike
) -> tuple[Array, Array]:
    """Relative frame ``(p_r, Q_r) = (p2 - p1, Q1^-1 (x) Q2)`` (paper ``relative_frame``)."""
    return _f(p2) - _f(p1), _relative_quat(last_axis(q1, 4, "q1"), last_axis(q2, 4, "q2"))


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
    p = _blend(_f(p1), _f(p2), a_p[..., None])
    q = _ects_orientation(last_axis(q1, 4, "q1"), last_axis(q2, 4, "q2"), a_w)
    return p, q


def absolute_frame(
    p1: ArrayLike, q1: ArrayLike, p2: ArrayLike, q2: ArrayLike
) -> tuple[Array, Array]:
    """CTS absolute frame: ``p_a = (p1 + p2)/2``, ``Q_a = Q1 (x) Exp(Log(Q1^-1 (x) Q2)/2)``."""
    return extended_absolute_frame(p1, q1, p2, q2, 0.5, 0.5)


def carry_branch(q1: ArrayLike, q2: ArrayLike, previous: ArrayLike | None = None) -> Array:
    """``q2`` along a motion, each sign chosen to carry the branch of ``Q1^-1 (x) Q2``.

    ``q1``, ``q2``: ``(N, 4)`` tool orientations in time order (or one pair, ``(4,)``);
    ``previous``: the relative quaternion of the sample before the first (``None``: the
    identity, so the first sample takes the shortest path). Flips ``q2[k]`` where its relative
    quaternion would point away from the previous sample's (``r_k . r_{k-1} < 0``), as the loops do
    (``docs/math.md#branch``); the samples must be close enough that the relative rotation
    turns by less than pi between two of them. Returns the sign-corrected ``q2``.
    """
    a = np.array(q1, dtype=np.float64, ndmin=2)
    b = np.array(q2, dtype=np.float64, ndmin=2)
    if a.shape != b.shape or a.shape[-1] != 4:
        raise InvalidInputError(f"q1 and q2 must both have shape (N, 4), got {a.shape}, "
                                f"{b.shape}")
    r = np.asarray(relative_frame(np.zeros(3), a, np.zeros(3), b)[1])
    before = np.vstack([_IDENTITY if previous is None else
                        np.asarray(previous, dtype=np.float64), r[:-1]])
    signs = np.cumprod(np.where(np.einsum("ij,ij->i", r, before) < 0.0, -1.0, 1.0))
    out = b * signs[:, None]
    return out if np.ndim(q2) > 1 else out[0]


def carried_absolute_frame(p1: ArrayLike, q1: ArrayLike, p2: ArrayLike, q2: ArrayLike,
                           previous: ArrayLike | None = None) -> tuple[Array, Array]:
    """The CTS absolute frame along a motion, continuous through a relative rotation of pi.

    :func:`absolute_frame` takes the shortest path at each sample, and flips by pi where the
    relative rotation passes pi; this carries the branch over the samples instead
    (:func:`carry_branch`) and takes the square root on it, the frame the controller uses.
    Arrays ``(N, 3)``/``(N, 4)`` in time order.
    """
    a = np.asarray(q1, dtype=np.float64)
    q_a = _cts_orientation_branch(a, carry_branch(a, q2, previous))
    p_a = 0.5 * (np.asarray(p1, dtype=np.float64) + np.asarray(p2, dtype=np.float64))
    return p_a, q_a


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
    v1, v2 = _resolve(v_ad, v_rd, lam)
    return v1, v2


def cts_twists(v1: ArrayLike, v2: ArrayLike) -> tuple[Array, Array]:
    """CTS twist map (paper ``cts_relationship``): ``v_a = (v1 + v2)/2``, ``v_r = v2 - v1``."""
    return ects_twists(v1, v2, 0.5, 0.5)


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
    return _blend(v1, v2, lam), v2 - v1


def disturbance(
    v_r: ArrayLike, v_ae: ArrayLike, alpha_p: ArrayLike, alpha_w: ArrayLike | None = None
) -> Array:
    """The symmetric absolute twist seen under an ECTS split (paper ``vr_disturbance``).

    ``v_a = (Lambda - I/2) v_r + v_aE``.
    """
    v_r = _f(v_r)
    lam = _lambda_vec(alpha_p, alpha_p if alpha_w is None else alpha_w, v_r.shape[-1])
    return _absolute_target(_f(v_ae), v_r, lam)


def extended_absolute_twist_matrices(
    q1: ArrayLike, q2: ArrayLike, alpha_p: ArrayLike, alpha_w: ArrayLike | None = None
) -> tuple[Array, Array]:
    """Exact ECTS twist map as blocks ``(A1, A2)``: ``v_aE = A1 v1 + A2 v2`` for fixed alphas.

    Linear part: ``a_p I3`` and ``(1 - a_p) I3``. Angular part, with ``b = 1 - a_w``,
    ``phi = Log(R1^T R2)`` and ``M = b R1 J_l(b phi) J_r(phi)^-1 R2^T`` (equal to
    ``b J_l(b psi) J_l(psi)^-1``, ``psi = R1 phi``): ``omega_aE = (I - M) omega1 + M omega2``.
    Shapes ``(..., 6, 6)``.
    """
    a_p = _f(alpha_p)
    a_w = a_p if alpha_w is None else _f(alpha_w)
    a1, a2 = _ects_matrices(last_axis(q1, 4, "q1"), last_axis(q2, 4, "q2"), a_p, a_w, SHAPE66)
    return a1, a2


def absolute_twist_matrices(q1: ArrayLike, q2: ArrayLike) -> tuple[Array, Array]:
    """Exact CTS twist map ``v_a = A1 v1 + A2 v2`` (erratum 2); see the ECTS version."""
    return extended_absolute_twist_matrices(q1, q2, 0.5, 0.5)


def extended_absolute_alpha_rates(
    p1: ArrayLike, q1: ArrayLike, p2: ArrayLike, q2: ArrayLike
) -> tuple[Array, Array]:
    """Partial rates of the ECTS frame with respect to the cooperation parameters.

    Returns ``(d p_aE / d a_p, omega per unit a_w_dot) = (p1 - p2, -R1 phi)``: the full ECTS
    twist is ``A1 v1 + A2 v2 + [ (p1 - p2) a_p_dot ; -R1 phi a_w_dot ]``. ``R1 phi = psi =
    Log(Q2 (x) Q1^-1)``, the relative rotation vector in the world frame.
    """
    psi = _relative_rotvec_world(last_axis(q1, 4, "q1"), last_axis(q2, 4, "q2"), SHAPE3)
    return _f(p1) - _f(p2), -psi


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
    a_p = _f(alpha_p)
    a_w = a_p if alpha_w is None else _f(alpha_w)
    return _ects_twist(
        last_axis(p1, 3, "p1"), last_axis(q1, 4, "q1"), last_axis(p2, 3, "p2"),
        last_axis(q2, 4, "q2"), last_axis(v1, 6, "v1"), last_axis(v2, 6, "v2"), a_p, a_w,
        _f(alpha_p_dot), _f(alpha_w_dot),
    )


def absolute_twist(
    p1: ArrayLike, q1: ArrayLike, p2: ArrayLike, q2: ArrayLike, v1: ArrayLike, v2: ArrayLike
) -> Array:
    """Exact twist ``[p_a_dot; omega_a]`` of the CTS absolute frame (erratum 2)."""
    return extended_absolute_twist(p1, q1, p2, q2, v1, v2, 0.5, 0.5)
