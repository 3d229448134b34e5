"""Tool poses, arm Jacobians and exact cooperative Jacobians of a :class:`DualArmModel`.

Conventions (as in :mod:`dualarm.frames`): positions in m, world frame; quaternions
``(w, x, y, z)``; twists ``v = [p_dot; omega]`` (m/s, rad/s), both in the **world** frame,
``p_dot`` being the velocity of the tool-site origin. ``J1`` and ``J2`` are ``6 x n`` with one
column per controlled joint (arm 1 first, :attr:`DualArmModel.dof_idx`), so that
``v_i = J_i q_dot``; ``J1`` is zero in arm-2 columns whenever the tool site of arm 1 does not
move with arm-2 joints (the usual case) and vice versa.

Cooperative Jacobians (exact, erratum 2 of ``docs/math.md#erratum-2``):

* relative: ``v_r = v2 - v1 = J_r q_dot`` with ``J_r = J2 - J1``;
* ECTS absolute: ``v_aE = A1 v1 + A2 v2 = J_aE q_dot`` with ``J_aE = A1 J1 + A2 J2``, the
  blocks of :func:`dualarm.frames.extended_absolute_twist_matrices` for fixed alphas;
  ``alpha = 0.5`` gives the CTS absolute Jacobian ``J_a``.

The angular block used here is a closed form of the same map. With
``psi = R1 phi = Log(Q2 (x) Q1^-1)`` (the relative rotation vector in the world frame,
shortest path) and ``b = 1 - a_w``, ``M = b R1 J_l(b phi) J_r(phi)^-1 R2^T`` equals
``b J_l(b psi) J_l(psi)^-1`` (``J_r(phi)^-1 R2^T = J_l(phi)^-1 R1^T`` and
``R J_l(x) R^T = J_l(R x)``), a polynomial in ``S(psi)``:
``M = b ((1 - k2 t^2) I + k1 S(psi) + k2 psi psi^T)`` with ``t = |psi|``. It, the frames and
the tool quaternions (MuJoCo's ``mju_mat2Quat``) are the compiled core's
(:func:`dualarm.core.frames.ects_block`, :mod:`dualarm.core.quat`), called from small compiled
(numba) kernels that apply them to the Jacobian columns: much faster than the general
vectorised functions of :mod:`dualarm.frames` for a single state.

Kinematics use ``mj_kinematics``, ``mj_comPos`` and ``mj_jacSite`` only (no ``mj_forward``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from dualarm.core.frames import (
    blend,
    ects_block,
    ects_orientation,
    ects_position,
    relative_quat,
)
from dualarm.core.quat import from_matrix, matvec
from dualarm.errors import InvalidInputError
from dualarm.robot.model import DualArmModel

Array = NDArray[np.float64]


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
# The frames and the ECTS block are those of the compiled core (dualarm.core); these kernels
# only apply them to the Jacobian columns and gather MuJoCo's buffers.


@njit(cache=True, nogil=True)
def cooperative_jacobians_into(  # type: ignore[no-untyped-def]
    jac1, jac2, cols, a_p, m, j_r, j_a
):  # pragma: no cover - compiled
    """Relative and ECTS absolute Jacobians from the two tools' Jacobians, in place.

    ``jac1``, ``jac2``: ``6 x nv`` tool Jacobians ``[linear; angular]`` (world frame), of
    which the columns ``cols`` are used (``n`` of them); ``m``: the ECTS angular block of
    :func:`dualarm.core.frames.ects_block` (row-major 9-tuple). Writes the ``6 x n``
    ``j_r = J2 - J1`` and ``j_a = [a_p J1_v + (1 - a_p) J2_v; J1_w + M (J2_w - J1_w)]``.
    """
    for j in range(cols.shape[0]):
        c = cols[j]
        for r in range(6):
            j_r[r, j] = jac2[r, c] - jac1[r, c]
        for r in range(3):
            j_a[r, j] = blend(jac1[r, c], jac2[r, c], a_p)
        mw = matvec(m, (j_r[3, j], j_r[4, j], j_r[5, j]))
        for r in range(3):
            j_a[3 + r, j] = jac1[3 + r, c] + mw[r]


@njit(cache=True)
def _ects_block_matrix(q1, q2, a_w, m):  # type: ignore[no-untyped-def]
    """``M`` of :func:`dualarm.core.frames.ects_block` into the 3 x 3 ``m``."""
    blk, _ = ects_block((q1[0], q1[1], q1[2], q1[3]), (q2[0], q2[1], q2[2], q2[3]), a_w)
    for i in range(3):
        for j in range(3):
            m[i, j] = blk[3 * i + j]


@njit(cache=True)
def _ects_jacobian_kernel(q1, q2, j1, j2, a_p, a_w, j_r, j_a):  # type: ignore[no-untyped-def]
    """ECTS absolute and relative Jacobians of gathered ``6 x n`` arm Jacobians."""
    m, _ = ects_block((q1[0], q1[1], q1[2], q1[3]), (q2[0], q2[1], q2[2], q2[3]), a_w)
    cooperative_jacobians_into(j1, j2, np.arange(j1.shape[1]), a_p, m, j_r, j_a)


@njit(cache=True)
def _cooperative_kernel(  # type: ignore[no-untyped-def]
    p1, q1, p2, q2, j1, j2, a_p, a_w, p_a, q_a, p_r, q_r, psi, j_a, j_r
):
    """ECTS absolute frame ``(p_a, q_a)``, relative frame ``(p_r, q_r)``, ``psi``, Jacobians."""
    a = (p1[0], p1[1], p1[2])
    b = (p2[0], p2[1], p2[2])
    qa = (q1[0], q1[1], q1[2], q1[3])
    qb = (q2[0], q2[1], q2[2], q2[3])
    m, w = ects_block(qa, qb, a_w)
    cooperative_jacobians_into(j1, j2, np.arange(j1.shape[1]), a_p, m, j_r, j_a)
    pa = ects_position(a, b, a_p)
    qe = ects_orientation(qa, qb, a_w)
    qr = relative_quat(qa, qb)
    for i in range(3):
        p_a[i] = pa[i]
        p_r[i] = b[i] - a[i]
        psi[i] = w[i]
    for i in range(4):
        q_a[i] = qe[i]
        q_r[i] = qr[i]


@njit(cache=True)
def _collect_kernel(  # type: ignore[no-untyped-def]
    site_xpos, site_xmat, s1, s2, jacs, dof, p1, q1, p2, q2, jac
):
    """Tool poses and ``jac[k] = [jacp_k; jacr_k][:, dof]``.

    The quaternions are :func:`dualarm.core.quat.from_matrix` of ``site_xmat`` (MuJoCo's sign).
    """
    a = from_matrix(site_xmat[s1])
    b = from_matrix(site_xmat[s2])
    for i in range(3):
        p1[i] = site_xpos[s1, i]
        p2[i] = site_xpos[s2, i]
    for i in range(4):
        q1[i] = a[i]
        q2[i] = b[i]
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
    _ects_block_matrix(_quat(q1), _quat(q2), a_w, m)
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
    out = np.empty_like(ks.J1)
    _ects_jacobian_kernel(ks.q1, ks.q2, ks.J1, ks.J2, a_p, a_w, np.empty_like(ks.J1), out)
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
    cs = CooperativeState(np.empty(3), np.empty(4), np.empty(3), np.empty(4),
                          np.empty_like(ks.J1), np.empty_like(ks.J1), np.empty(3))
    _cooperative_kernel(ks.p1, ks.q1, ks.p2, ks.q2, ks.J1, ks.J2, a_p, a_w,
                        cs.p_a, cs.q_a, cs.p_r, cs.q_r, cs.psi, cs.J_a, cs.J_r)
    return cs


# --------------------------------------------------------------------- forward kinematics


def _contiguous(idx: NDArray[np.intp]) -> slice | None:
    if idx.size and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return None


class Kinematics:
    """Fast forward kinematics of a :class:`DualArmModel` with preallocated buffers.

    Holds its own ``MjData`` (uncontrolled coordinates stay at ``dm.qpos_home``) and calls
    ``mj_kinematics``, ``mj_comPos`` and ``mj_jacSite`` (twice) per :meth:`update`; the
    quaternion (:func:`dualarm.core.quat.from_matrix`, ``mju_mat2Quat``'s branches) and the
    Jacobian columns are gathered by a compiled kernel. Not thread-safe: use one instance per
    thread.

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
            self._qpos_view[...] = qa
        else:
            d.qpos[self.dm.qpos_idx] = qa
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        (jp1, jr1), (jp2, jr2) = self._jac_parts
        mujoco.mj_jacSite(m, d, jp1, jr1, self._s1)
        mujoco.mj_jacSite(m, d, jp2, jr2, self._s2)
        jac = np.empty((2, 6, self._n))
        ks = KinState(np.empty(3), np.empty(4), np.empty(3), np.empty(4), jac[0], jac[1])
        _collect_kernel(self._site_xpos, self._site_xmat, self._s1, self._s2, self._jacs,
                        self._dof, ks.p1, ks.q1, ks.p2, ks.q2, jac)
        return ks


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
