"""Tool poses, arm Jacobians and exact cooperative Jacobians of a :class:`DualArmModel`.

Conventions (as in :mod:`dualarm.frames`): positions in m, world frame; quaternions
``(w, x, y, z)``; twists ``v = [p_dot; omega]`` (m/s, rad/s), both in the **world** frame,
``p_dot`` being the velocity of the tool-site origin. ``J1`` and ``J2`` are ``6 x n`` with one
column per controlled joint (arm 1 first, :attr:`DualArmModel.dof_idx`), so that
``v_i = J_i q_dot``; ``J1`` is zero in arm-2 columns whenever the tool site of arm 1 does not
move with arm-2 joints (the usual case) and vice versa.

Cooperative Jacobians (exact, erratum 2 of ``MATH.md``):

* relative: ``v_r = v2 - v1 = J_r q_dot`` with ``J_r = J2 - J1``;
* ECTS absolute: ``v_aE = A1 v1 + A2 v2 = J_aE q_dot`` with ``J_aE = A1 J1 + A2 J2``, the
  blocks of :func:`dualarm.frames.extended_absolute_twist_matrices` for fixed alphas;
  ``alpha = 0.5`` gives the CTS absolute Jacobian ``J_a``.

The angular block used here is a closed form of the same map. With
``psi = R1 phi = Log(Q2 (x) Q1^-1)`` (the relative rotation vector in the world frame,
shortest path) and ``b = 1 - a_w``, ``M = b R1 J_l(b phi) J_r(phi)^-1 R2^T`` equals
``b J_l(b psi) J_l(psi)^-1`` (``J_r(phi)^-1 R2^T = J_l(phi)^-1 R1^T`` and
``R J_l(x) R^T = J_l(R x)``), a polynomial in ``S(psi)``:
``M = b ((1 - k2 t^2) I + k1 S(psi) + k2 psi psi^T)`` with ``t = |psi|``. It is evaluated
by compiled (numba, ``cache=True``) scalar kernels, much faster than the general vectorised
functions of :mod:`dualarm.frames` for a single state.

Kinematics use ``mj_kinematics``, ``mj_comPos`` and ``mj_jacSite`` only (no ``mj_forward``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from dualarm.errors import InvalidInputError
from dualarm.robot.model import DualArmModel

Array = NDArray[np.float64]

_SMALL = 1e-4  # angle (rad) below which Taylor series replace closed forms


class KinState(NamedTuple):
    """Tool poses and arm Jacobians at one configuration (world frame).

    Attributes:
        p1: Position of tool site 1 (m), shape ``(3,)``.
        q1: Orientation of tool site 1, unit quaternion ``(w, x, y, z)``.
        p2: Position of tool site 2 (m).
        q2: Orientation of tool site 2.
        J1: ``6 x n`` Jacobian of tool 1, rows ``[linear; angular]``.
        J2: ``6 x n`` Jacobian of tool 2.

    """

    p1: Array
    q1: Array
    p2: Array
    q2: Array
    J1: Array
    J2: Array


class CooperativeState(NamedTuple):
    """Cooperative task-space pose and exact Jacobians (world frame).

    Attributes:
        p_a: ECTS absolute position ``a_p p1 + (1 - a_p) p2`` (m).
        q_a: ECTS absolute orientation ``Q1 (x) Exp((1 - a_w) phi)`` ``(w, x, y, z)``,
            identical to :func:`dualarm.frames.extended_absolute_frame`.
        p_r: Relative position ``p2 - p1`` (m, world frame).
        q_r: Relative orientation ``Q1^-1 (x) Q2`` (as :func:`dualarm.frames.relative_frame`).
        J_a: Exact ``6 x n`` ECTS absolute Jacobian ``A1 J1 + A2 J2``.
        J_r: ``6 x n`` relative Jacobian ``J2 - J1``.
        psi: ``R1 Log(R1^T R2)`` (rad), the relative rotation vector in the world frame. The
            alpha-rate terms of the ECTS twist are ``[-p_r a_p_dot; -psi a_w_dot]``.

    """

    p_a: Array
    q_a: Array
    p_r: Array
    q_r: Array
    J_a: Array
    J_r: Array
    psi: Array


# --------------------------------------------------------------------- compiled kernels


@njit(cache=True)
def _ects_block(q1: Array, q2: Array, a_w: float, m: Array) -> tuple[float, float, float]:
    """Write ``M`` (``omega_aE = (I - M) omega1 + M omega2``) into ``m``; return ``psi``.

    ``psi = Log(Q2 (x) Q1^-1)`` (shortest path, ``w >= 0``), ``b = 1 - a_w``,
    ``M = b J_l(b psi) J_l(psi)^-1 = b ((1 - k2 t^2) I + k1 S(psi) + k2 psi psi^T)``.
    """
    aw, ax, ay, az = q2[0], q2[1], q2[2], q2[3]
    bw, bx, by, bz = q1[0], -q1[1], -q1[2], -q1[3]
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    if n < _SMALL:
        ws = w if w != 0.0 else 1.0
        k = 2.0 / ws * (1.0 - n * n / (3.0 * ws * ws))
    else:
        k = 2.0 * math.atan2(n, w) / n
    px, py, pz = k * x, k * y, k * z
    t2 = px * px + py * py + pz * pz
    t = math.sqrt(t2)
    b = 1.0 - a_w
    bt = b * t
    if abs(bt) < _SMALL:  # (1 - cos u)/u^2 and (u - sin u)/u^3, u = b t
        cb = 0.5 - bt * bt / 24.0
        cc = 1.0 / 6.0 - bt * bt / 120.0
    else:
        cb = (1.0 - math.cos(bt)) / (bt * bt)
        cc = (bt - math.sin(bt)) / (bt * bt * bt)
    c1 = b * cb
    c2 = b * b * cc
    if t < _SMALL:  # J_l^-1 = I - S/2 + d S^2
        d = 1.0 / 12.0 + t2 / 720.0
    else:
        d = 1.0 / t2 - 1.0 / (2.0 * t * math.tan(0.5 * t))
    k1 = b * (c1 - 0.5 - t2 * (c1 * d - 0.5 * c2))
    k2 = b * (c2 + d - 0.5 * c1 - t2 * c2 * d)
    diag = b - k2 * t2
    m[0, 0] = diag + k2 * px * px
    m[0, 1] = -k1 * pz + k2 * px * py
    m[0, 2] = k1 * py + k2 * px * pz
    m[1, 0] = k1 * pz + k2 * py * px
    m[1, 1] = diag + k2 * py * py
    m[1, 2] = -k1 * px + k2 * py * pz
    m[2, 0] = -k1 * py + k2 * pz * px
    m[2, 1] = k1 * px + k2 * pz * py
    m[2, 2] = diag + k2 * pz * pz
    return px, py, pz


@njit(cache=True)
def _ects_jacobian_into(
    j1: Array, j2: Array, a_p: float, m: Array, out: Array
) -> None:
    """``out = [a_p J1_v + (1 - a_p) J2_v; J1_w + M (J2_w - J1_w)]``."""
    ncol = j1.shape[1]
    for c in range(ncol):
        for i in range(3):
            out[i, c] = a_p * j1[i, c] + (1.0 - a_p) * j2[i, c]
        d0 = j2[3, c] - j1[3, c]
        d1 = j2[4, c] - j1[4, c]
        d2 = j2[5, c] - j1[5, c]
        for i in range(3):
            out[3 + i, c] = j1[3 + i, c] + m[i, 0] * d0 + m[i, 1] * d1 + m[i, 2] * d2


@njit(cache=True)
def _cooperative_kernel(
    p1: Array, q1: Array, p2: Array, q2: Array, j1: Array, j2: Array, a_p: float, a_w: float,
    vec: Array, jac: Array,
) -> None:
    """Fill ``vec = [p_a, q_a, p_r, q_r, psi]`` (17) and ``jac = [J_a, J_r]`` (2, 6, n)."""
    m = np.empty((3, 3))
    px, py, pz = _ects_block(q1, q2, a_w, m)
    _ects_jacobian_into(j1, j2, a_p, m, jac[0])
    for i in range(6):
        for c in range(j1.shape[1]):
            jac[1, i, c] = j2[i, c] - j1[i, c]
    for i in range(3):
        vec[i] = a_p * p1[i] + (1.0 - a_p) * p2[i]
        vec[7 + i] = p2[i] - p1[i]
    # Q_aE = Exp(b psi) (x) Q1
    b = 1.0 - a_w
    ux, uy, uz = b * px, b * py, b * pz
    t = math.sqrt(ux * ux + uy * uy + uz * uz)
    k = 0.5 - t * t / 48.0 if t < _SMALL else math.sin(0.5 * t) / t
    ew, ex, ey, ez = math.cos(0.5 * t), k * ux, k * uy, k * uz
    bw, bx, by, bz = q1[0], q1[1], q1[2], q1[3]
    vec[3] = ew * bw - ex * bx - ey * by - ez * bz
    vec[4] = ew * bx + ex * bw + ey * bz - ez * by
    vec[5] = ew * by - ex * bz + ey * bw + ez * bx
    vec[6] = ew * bz + ex * by - ey * bx + ez * bw
    # Q_r = Q1^-1 (x) Q2
    cw, cx, cy, cz = q1[0], -q1[1], -q1[2], -q1[3]
    dw, dx, dy, dz = q2[0], q2[1], q2[2], q2[3]
    vec[10] = cw * dw - cx * dx - cy * dy - cz * dz
    vec[11] = cw * dx + cx * dw + cy * dz - cz * dy
    vec[12] = cw * dy - cx * dz + cy * dw + cz * dx
    vec[13] = cw * dz + cx * dy - cy * dx + cz * dw
    vec[14] = px
    vec[15] = py
    vec[16] = pz


@njit(cache=True)
def _mat2quat(mat: Array, quat: Array) -> None:
    """Port of MuJoCo's ``mju_mat2Quat`` (row-major 3x3 in ``mat[0:9]``)."""
    tr = mat[0] + mat[4] + mat[8]
    if tr > 0.0:
        quat[0] = 0.5 * math.sqrt(1.0 + tr)
        quat[1] = 0.25 * (mat[7] - mat[5]) / quat[0]
        quat[2] = 0.25 * (mat[2] - mat[6]) / quat[0]
        quat[3] = 0.25 * (mat[3] - mat[1]) / quat[0]
    elif mat[0] > mat[4] and mat[0] > mat[8]:
        quat[1] = 0.5 * math.sqrt(1.0 + mat[0] - mat[4] - mat[8])
        quat[0] = 0.25 * (mat[7] - mat[5]) / quat[1]
        quat[2] = 0.25 * (mat[1] + mat[3]) / quat[1]
        quat[3] = 0.25 * (mat[2] + mat[6]) / quat[1]
    elif mat[4] > mat[8]:
        quat[2] = 0.5 * math.sqrt(1.0 - mat[0] + mat[4] - mat[8])
        quat[0] = 0.25 * (mat[2] - mat[6]) / quat[2]
        quat[1] = 0.25 * (mat[1] + mat[3]) / quat[2]
        quat[3] = 0.25 * (mat[5] + mat[7]) / quat[2]
    else:
        quat[3] = 0.5 * math.sqrt(1.0 - mat[0] - mat[4] + mat[8])
        quat[0] = 0.25 * (mat[3] - mat[1]) / quat[3]
        quat[1] = 0.25 * (mat[2] + mat[6]) / quat[3]
        quat[2] = 0.25 * (mat[5] + mat[7]) / quat[3]
    nrm = math.sqrt(quat[0] ** 2 + quat[1] ** 2 + quat[2] ** 2 + quat[3] ** 2)
    for i in range(4):
        quat[i] /= nrm


@njit(cache=True)
def _collect_kernel(
    site_xpos: Array, site_xmat: Array, s1: int, s2: int, jacs: Array, dof: NDArray[np.intp],
    vec: Array, jac: Array,
) -> None:
    """Fill ``vec = [p1, q1, p2, q2]`` (14) and ``jac[k] = [jacp_k; jacr_k][:, dof]``."""
    for i in range(3):
        vec[i] = site_xpos[s1, i]
        vec[7 + i] = site_xpos[s2, i]
    _mat2quat(site_xmat[s1], vec[3:7])
    _mat2quat(site_xmat[s2], vec[10:14])
    for k in range(2):
        for r in range(6):
            for c in range(dof.shape[0]):
                jac[k, r, c] = jacs[k, r, dof[c]]


# --------------------------------------------------------------------- public functions


def _check_alpha(a: float, name: str) -> float:
    v = float(a)
    if not math.isfinite(v):
        raise InvalidInputError(f"{name} must be finite, got {a!r}")
    return v


def _quat(q: ArrayLike) -> Array:
    a = np.ascontiguousarray(q, dtype=np.float64)
    if a.shape != (4,):
        raise InvalidInputError(f"quaternion must have shape (4,), got {a.shape}")
    return a


def twist_matrices_fast(
    q1: ArrayLike, q2: ArrayLike, alpha_p: float = 0.5, alpha_w: float | None = None
) -> tuple[Array, Array]:
    """Exact ECTS twist blocks ``(A1, A2)``, ``v_aE = A1 v1 + A2 v2``, for one state.

    Same result as :func:`dualarm.frames.extended_absolute_twist_matrices` (and, with the
    default alphas, :func:`dualarm.frames.absolute_twist_matrices`), computed in the closed
    form of the module docstring by a compiled scalar kernel. ``q1``, ``q2``: unit
    quaternions ``(w, x, y, z)`` of the two tools (world frame); ``alpha_w`` defaults to
    ``alpha_p``. Returns two ``6 x 6`` arrays.
    """
    a_p = _check_alpha(alpha_p, "alpha_p")
    a_w = a_p if alpha_w is None else _check_alpha(alpha_w, "alpha_w")
    m = np.empty((3, 3))
    _ects_block(_quat(q1), _quat(q2), a_w, m)
    a1 = np.zeros((6, 6))
    a2 = np.zeros((6, 6))
    for i in range(3):
        a1[i, i] = a_p
        a2[i, i] = 1.0 - a_p
    a1[3:, 3:] = np.eye(3) - m
    a2[3:, 3:] = m
    return a1, a2


def relative_jacobian(ks: KinState) -> Array:
    """``J_r = J2 - J1`` (6 x n): ``v_r = v2 - v1`` (world frame) ``= J_r q_dot``."""
    return ks.J2 - ks.J1


def extended_absolute_jacobian(
    ks: KinState, alpha_p: float, alpha_w: float | None = None
) -> Array:
    """Exact ECTS absolute Jacobian ``J_aE = A1 J1 + A2 J2`` (6 x n) for fixed alphas.

    Linear rows ``a_p J1_v + (1 - a_p) J2_v``; angular rows ``J1_w + M (J2_w - J1_w)`` with
    ``M`` the exact block of erratum 2 (see the module docstring). ``alpha_w`` defaults to
    ``alpha_p``. The rates of the alphas add ``[-p_r a_p_dot; -psi a_w_dot]`` to the twist.
    """
    a_p = _check_alpha(alpha_p, "alpha_p")
    a_w = a_p if alpha_w is None else _check_alpha(alpha_w, "alpha_w")
    m = np.empty((3, 3))
    _ects_block(ks.q1, ks.q2, a_w, m)
    out = np.empty_like(ks.J1)
    _ects_jacobian_into(ks.J1, ks.J2, a_p, m, out)
    return out


def absolute_jacobian(ks: KinState) -> Array:
    """Exact CTS absolute Jacobian ``J_a = A1 J1 + A2 J2`` (6 x n) (erratum 2).

    ``A1, A2`` are :func:`dualarm.frames.absolute_twist_matrices`; the angular rows differ
    from the naive average ``(J1_w + J2_w)/2`` unless the relative rotation axis is constant.
    """
    return extended_absolute_jacobian(ks, 0.5, 0.5)


def cooperative_state(
    ks: KinState, alpha_p: float = 0.5, alpha_w: float | None = None
) -> CooperativeState:
    """ECTS absolute and relative frames with their exact Jacobians, in one compiled pass.

    ``alpha_p = alpha_w = 0.5`` is the CTS; ``1`` gives frame 1 and ``0`` frame 2.
    ``alpha_w`` defaults to ``alpha_p``. See :class:`CooperativeState`.
    """
    a_p = _check_alpha(alpha_p, "alpha_p")
    a_w = a_p if alpha_w is None else _check_alpha(alpha_w, "alpha_w")
    vec = np.empty(17)
    jac = np.empty((2,) + ks.J1.shape)
    _cooperative_kernel(ks.p1, ks.q1, ks.p2, ks.q2, ks.J1, ks.J2, a_p, a_w, vec, jac)
    return CooperativeState(
        vec[0:3], vec[3:7], vec[7:10], vec[10:14], jac[0], jac[1], vec[14:17]
    )


# --------------------------------------------------------------------- forward kinematics


def _contiguous(idx: NDArray[np.intp]) -> slice | None:
    if idx.size and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return None


class Kinematics:
    """Fast forward kinematics of a :class:`DualArmModel` with preallocated buffers.

    Holds its own ``MjData`` (uncontrolled coordinates stay at ``dm.qpos_home``) and calls
    ``mj_kinematics``, ``mj_comPos`` and ``mj_jacSite`` (twice) per :meth:`update`; the
    quaternion and the Jacobian columns are gathered by a compiled kernel (a port of
    ``mju_mat2Quat``). Not thread-safe: use one instance per thread.

    Example:
        >>> kin = Kinematics(load_default())
        >>> ks = kin.update(kin.dm.q_home)
        >>> J_r = relative_jacobian(ks)

    """

    def __init__(self, dm: DualArmModel) -> None:
        self.dm = dm
        self._m = dm.model
        self.data = mujoco.MjData(dm.model)
        self.data.qpos[:] = dm.qpos_home
        nv = dm.model.nv
        self._jacs = np.zeros((2, 6, nv))
        self._jac_parts = (
            (self._jacs[0, :3], self._jacs[0, 3:]),
            (self._jacs[1, :3], self._jacs[1, 3:]),
        )
        sl = _contiguous(dm.qpos_idx)
        # views into MjData's fixed buffers, cached to skip attribute look-ups per tick
        self._qpos_view = self.data.qpos[sl] if sl is not None else None
        self._site_xpos = self.data.site_xpos
        self._site_xmat = self.data.site_xmat
        self._dof = np.ascontiguousarray(dm.dof_idx, dtype=np.intp)
        self._s1, self._s2 = dm.site_ids
        self._n = dm.n_joints

    def update(self, q: ArrayLike) -> KinState:
        """Tool poses and arm Jacobians at joint positions ``q`` (``n``, rad or m).

        Args:
            q: Controlled joint positions, arm 1 first. Not modified.

        Returns:
            A :class:`KinState` of fresh arrays (safe to keep; not overwritten later).

        Raises:
            InvalidInputError: ``q`` has the wrong shape (finiteness is not checked on this
                fast path; use :meth:`DualArmModel.check_q` on untrusted input).

        """
        qa = np.asarray(q, dtype=np.float64)
        if qa.shape != (self._n,):
            raise InvalidInputError(
                f"q must have shape ({self._n},) for model {self.dm.name!r}, got {qa.shape}"
            )
        m, d = self._m, self.data
        if self._qpos_view is not None:
            self._qpos_view[:] = qa
        else:
            d.qpos[self.dm.qpos_idx] = qa
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        (jp1, jr1), (jp2, jr2) = self._jac_parts
        mujoco.mj_jacSite(m, d, jp1, jr1, self._s1)
        mujoco.mj_jacSite(m, d, jp2, jr2, self._s2)
        vec = np.empty(14)
        jac = np.empty((2, 6, self._n))
        _collect_kernel(self._site_xpos, self._site_xmat, self._s1, self._s2, self._jacs, self._dof,
                        vec, jac)
        return KinState(vec[0:3], vec[3:7], vec[7:10], vec[10:14], jac[0], jac[1])


def compute_state(dm: DualArmModel, data: mujoco.MjData, q: ArrayLike) -> KinState:
    """Tool poses and arm Jacobians at ``q`` using the caller's ``MjData``.

    Writes ``q`` into ``data.qpos`` at :attr:`DualArmModel.qpos_idx` (the other coordinates
    of ``data`` are used as they are) and runs ``mj_kinematics``, ``mj_comPos`` and
    ``mj_jacSite``; ``data`` is scratch space and is modified. For repeated calls prefer
    :class:`Kinematics`.

    Raises:
        InvalidInputError: ``q`` has the wrong shape or is not finite.

    """
    qa = dm.check_q(q)
    m = dm.model
    data.qpos[dm.qpos_idx] = qa
    mujoco.mj_kinematics(m, data)
    mujoco.mj_comPos(m, data)
    res = []
    for sid in dm.site_ids:
        jacp = np.zeros((3, m.nv))
        jacr = np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, data, jacp, jacr, sid)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, data.site_xmat[sid])
        j = np.vstack([jacp[:, dm.dof_idx], jacr[:, dm.dof_idx]])
        res.append((data.site_xpos[sid].copy(), quat, j))
    (p1, q1, j1), (p2, q2, j2) = res
    return KinState(p1, q1, p2, q2, j1, j2)
