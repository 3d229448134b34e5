"""Compiled kernels of :mod:`dualarm.robot.wrench`: one call measures a held-parts tick.

They read MuJoCo's ``MjData`` arrays as they are (``sensordata``, ``site_xpos``,
``site_xmat``, ``subtree_com``, ``xpos``, ``xquat``, ``xmat``) and the model's ``eq_data``;
the addresses come from :attr:`dualarm.robot.parts.HeldParts.ids` (layout :data:`IDS`). The
math is the one :mod:`dualarm.robot.wrench` documents.
"""

from __future__ import annotations

import numpy as np
from numba import njit

IDS = ("tool1", "tool2", "ft1", "ft2", "force1", "torque1", "force2", "torque2", "hand1",
       "hand2", "weld1", "weld2", "held1", "held2", "part1", "part2")
"""The entries of the ``ids`` array (MuJoCo ids and sensordata addresses; ``part2 = -1``
when one part is held by both hands)."""
OUT_SIZE = 12 + 4 + 14 + 7 + 2
"""Length of :func:`measure_tick`'s output: wrenches (2 x 6), grasp errors (2 x 2), part
poses (up to 2 x 7), the internal wrench and squeeze (7), the insertion (2)."""


@njit(cache=True, nogil=True)
def _cross(a0, a1, a2, b0, b1, b2):  # type: ignore[no-untyped-def]  # pragma: no cover
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True, nogil=True)
def wrist_kernel(sd, site_xpos, site_xmat, subtree_com, g, ids, mh, out):  # type: ignore[no-untyped-def]  # noqa: E501  # pragma: no cover
    """``out (2, 6)``: each hand's wrench on its part (world; torque about the tool)."""
    for arm in range(2):
        tool, ft = ids[arm], ids[2 + arm]
        fa, ta, body = ids[4 + 2 * arm], ids[5 + 2 * arm], ids[8 + arm]
        r = site_xmat[ft]
        f = np.empty(3)
        t = np.empty(3)
        for i in range(3):
            f[i] = r[3 * i] * sd[fa] + r[3 * i + 1] * sd[fa + 1] + r[3 * i + 2] * sd[fa + 2]
            t[i] = r[3 * i] * sd[ta] + r[3 * i + 1] * sd[ta + 1] + r[3 * i + 2] * sd[ta + 2]
        m = mh[arm]
        w0, w1, w2 = m * g[0], m * g[1], m * g[2]
        sp0 = site_xpos[ft, 0] - site_xpos[tool, 0]
        sp1 = site_xpos[ft, 1] - site_xpos[tool, 1]
        sp2 = site_xpos[ft, 2] - site_xpos[tool, 2]
        cp0 = subtree_com[body, 0] - site_xpos[tool, 0]
        cp1 = subtree_com[body, 1] - site_xpos[tool, 1]
        cp2 = subtree_com[body, 2] - site_xpos[tool, 2]
        a0, a1, a2 = _cross(sp0, sp1, sp2, f[0], f[1], f[2])
        b0, b1, b2 = _cross(cp0, cp1, cp2, w0, w1, w2)
        out[arm, 0] = f[0] + w0
        out[arm, 1] = f[1] + w1
        out[arm, 2] = f[2] + w2
        out[arm, 3] = t[0] + a0 + b0
        out[arm, 4] = t[1] + a1 + b1
        out[arm, 5] = t[2] + a2 + b2


@njit(cache=True, nogil=True)
def _qmul(a0, a1, a2, a3, b0, b1, b2, b3):  # type: ignore[no-untyped-def]  # pragma: no cover
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3, a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1, a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@njit(cache=True, nogil=True)
def grasp_kernel(eq_data, xpos, xquat, xmat, ids, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``out (2, 2)``: each grasp's violation, position (m) and rotation angle (rad)."""
    for arm in range(2):
        eq, hand, part = ids[10 + arm], ids[8 + arm], ids[12 + arm]
        r = xmat[hand]
        e = eq_data[eq]
        d2 = 0.0
        for i in range(3):
            want = xpos[hand, i] + r[3 * i] * e[3] + r[3 * i + 1] * e[4] + r[3 * i + 2] * e[5]
            d2 += (xpos[part, i] - want) ** 2
        out[arm, 0] = np.sqrt(d2)
        h = xquat[hand]
        w0, w1, w2, w3 = _qmul(h[0], h[1], h[2], h[3], e[6], e[7], e[8], e[9])
        p = xquat[part]
        q0, q1, q2, q3 = _qmul(w0, -w1, -w2, -w3, p[0], p[1], p[2], p[3])
        out[arm, 1] = 2.0 * np.arctan2(np.sqrt(q1 * q1 + q2 * q2 + q3 * q3), abs(q0))


@njit(cache=True, nogil=True)
def internal_kernel(w, g1, g2, c, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``out (7,)``: hand 1's internal wrench ``(I - G^+ G) w`` and the squeeze (N)."""
    G = np.zeros((6, 12))
    for i in range(3):
        G[i, i] = 1.0
        G[i, 6 + i] = 1.0
        G[3 + i, 3 + i] = 1.0
        G[3 + i, 9 + i] = 1.0
    r1 = g1 - c
    r2 = g2 - c
    for off, r in ((0, r1), (6, r2)):
        G[3, off + 1] = -r[2]
        G[3, off + 2] = r[1]
        G[4, off + 0] = r[2]
        G[4, off + 2] = -r[0]
        G[5, off + 0] = -r[1]
        G[5, off + 1] = r[0]
    ws = w.reshape(12)
    y = np.linalg.solve(G @ G.T, G @ ws)
    wi = ws - G.T @ y
    u = g2 - g1
    u = u / np.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
    for i in range(6):
        out[i] = wi[i]
    out[6] = wi[0] * u[0] + wi[1] * u[1] + wi[2] * u[2]


@njit(cache=True, nogil=True)
def insertion_kernel(xpos, xmat, peg, block, length, mouth, out):  # type: ignore[no-untyped-def]  # pragma: no cover  # noqa: E501
    """``out (2,)``: the peg tip's depth and its distance from the hole's axis (m).

    The depth is measured below the mouth along the hole's axis.
    """
    rp = xmat[peg]
    rb = xmat[block]
    d = np.empty(3)
    for i in range(3):
        tip = xpos[peg, i] + rp[3 * i + 2] * length
        m = xpos[block, i] + rb[3 * i] * mouth[0] + rb[3 * i + 1] * mouth[1] + rb[3 * i + 2] \
            * mouth[2]
        d[i] = tip - m
    local = np.zeros(3)
    for j in range(3):
        local[j] = rb[j] * d[0] + rb[3 + j] * d[1] + rb[6 + j] * d[2]
    out[0] = local[2]
    out[1] = np.sqrt(local[0] ** 2 + local[1] ** 2)


@njit(cache=True, nogil=True)
def measure_tick(sd, site_xpos, site_xmat, subtree_com, xpos, xquat, xmat, eq_data, g, ids,  # type: ignore[no-untyped-def]  # noqa: E501
                 mh, length, mouth, out):  # pragma: no cover
    """One tick's measurements into ``out`` (:data:`OUT_SIZE`).

    The layout is :func:`dualarm.robot.wrench.measure`'s; entries a scene does not have are
    NaN.
    """
    w = np.empty((2, 6))
    wrist_kernel(sd, site_xpos, site_xmat, subtree_com, g, ids, mh, w)
    ge = np.empty((2, 2))
    grasp_kernel(eq_data, xpos, xquat, xmat, ids, ge)
    out[:12] = w.reshape(12)
    out[12:16] = ge.reshape(4)
    out[16:] = np.nan
    p1, p2 = ids[14], ids[15]
    out[16:19] = xpos[p1]
    out[19:23] = xquat[p1]
    if p2 >= 0:
        out[23:26] = xpos[p2]
        out[26:30] = xquat[p2]
        ins = np.empty(2)
        insertion_kernel(xpos, xmat, p1, p2, length, mouth, ins)
        out[37:39] = ins
    else:
        wi = np.empty(7)
        internal_kernel(w, site_xpos[ids[0]], site_xpos[ids[1]], xpos[p1], wi)
        out[30:37] = wi




@njit(cache=True, nogil=True)
def payload_kernel(cdof, subtree_com, xipos, body_rootid, body_parentid, body_dofnum,  # type: ignore[no-untyped-def]  # noqa: E501  # pragma: no cover
                   body_dofadr, dof_parentid, body_mass, g, loads, out):
    """``out (nv,)``: ``-sum_k J_k(c_k)^T w_k``, the joint torques holding the parts' weight.

    ``loads (k, 3)``: per (part, holding hand) the part's body, the hand's body and the
    share of the weight it carries (1, or 1/2 for a part both hands hold); ``c_k`` the part's
    centre of mass, ``w_k = m g / n`` its share of the weight, ``J_k`` the translational
    Jacobian of the hand's body at ``c_k``: MuJoCo's ``mj_jac``, column ``j`` of the hand's
    dof chain ``cdof_lin_j + cdof_ang_j x (c_k - subtree_com[root])``.
    """
    out[:] = 0.0
    for k in range(loads.shape[0]):
        part, body, share = int(loads[k, 0]), int(loads[k, 1]), loads[k, 2]
        mass = body_mass[part]
        w0, w1, w2 = mass * g[0] * share, mass * g[1] * share, mass * g[2] * share
        root = body_rootid[body]
        o0 = xipos[part, 0] - subtree_com[root, 0]
        o1 = xipos[part, 1] - subtree_com[root, 1]
        o2 = xipos[part, 2] - subtree_com[root, 2]
        b = body
        while b > 0 and body_dofnum[b] == 0:  # a body without dofs moves with its parent
            b = body_parentid[b]
        if b == 0:
            continue
        da = body_dofadr[b] + body_dofnum[b] - 1
        while da >= 0:
            a0, a1, a2 = cdof[da, 0], cdof[da, 1], cdof[da, 2]
            jx = cdof[da, 3] + (a1 * o2 - a2 * o1)
            jy = cdof[da, 4] + (a2 * o0 - a0 * o2)
            jz = cdof[da, 5] + (a0 * o1 - a1 * o0)
            out[da] -= jx * w0 + jy * w1 + jz * w2
            da = dof_parentid[da]


__all__ = ["IDS", "OUT_SIZE", "grasp_kernel", "insertion_kernel", "internal_kernel",
           "measure_tick", "payload_kernel", "wrist_kernel"]
