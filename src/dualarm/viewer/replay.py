"""Replaying a recorded run through MuJoCo's forward kinematics.

For every tick ``k`` of a :class:`~dualarm.control.Record`, ``qpos = dm.qpos(q[k])`` (the
uncontrolled coordinates keep their home values) and ``mj_kinematics`` give the world poses of
the drawn geoms, of the two tool sites and of the CTS absolute frame
``p_a = (p1 + p2)/2``, ``Q_a = Q1 (x) Exp(Log(Q1^-1 (x) Q2)/2)``
(:func:`dualarm.frames.carried_absolute_frame`), the frame the absolute task drives to the goal.
Positions in m, quaternions ``(w, x, y, z)``, world frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import NDArray

from dualarm.frames import carried_absolute_frame
from dualarm.rotations import matrix_to_quat

if TYPE_CHECKING:  # pragma: no cover
    from dualarm.robot.model import DualArmModel

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Replay:
    """World poses along one run, one row per tick.

    Attributes:
        t: ``(N,)`` tick times (s).
        geom_pos: ``(N, G, 3)`` positions of the geoms passed to :func:`replay`.
        geom_quat: ``(N, G, 4)`` their orientations.
        tool_pos: ``(N, 2, 3)`` tool sites of arm 1 and arm 2.
        tool_quat: ``(N, 2, 4)``.
        abs_pos: ``(N, 3)`` CTS absolute frame.
        abs_quat: ``(N, 4)``.

    """

    t: Array
    geom_pos: Array
    geom_quat: Array
    tool_pos: Array
    tool_quat: Array
    abs_pos: Array
    abs_quat: Array

    def index(self, time: float) -> int:
        """The last tick at or before ``time`` (s), clipped to the run."""
        k = int(np.searchsorted(self.t, float(time), side="right")) - 1
        return min(max(k, 0), len(self.t) - 1)


def replay(dm: DualArmModel, t: Array, q: Array, geom_ids: Sequence[int],
           qpos: Array | None = None) -> Replay:
    """Forward kinematics of ``q`` (``(N, n)`` rad) at times ``t`` (``(N,)`` s).

    Args:
        dm: the :class:`~dualarm.robot.model.DualArmModel` the run used.
        t: tick times (s).
        q: controlled joint positions per tick, arm 1 first.
        geom_ids: the geoms whose poses are wanted.
        qpos: every coordinate per tick (``(N, nq)``), as a run with held parts records it
            (the parts' free joints); used instead of ``q`` when given.

    """
    model = dm.model
    data = mujoco.MjData(model)
    data.qpos[:] = dm.qpos_home
    gids = np.asarray(list(geom_ids), dtype=np.intp)
    sids = np.asarray(dm.site_ids, dtype=np.intp)
    qidx = np.asarray(dm.qpos_idx, dtype=np.intp)
    n = len(t)
    gpos = np.empty((n, len(gids), 3))
    gmat = np.empty((n, len(gids), 9))
    spos = np.empty((n, 2, 3))
    smat = np.empty((n, 2, 9))
    full = qpos is not None and np.shape(qpos) == (n, model.nq)
    for k in range(n):
        if full:
            assert qpos is not None
            data.qpos[:] = qpos[k]
        else:
            data.qpos[qidx] = q[k]
        mujoco.mj_kinematics(model, data)
        gpos[k] = data.geom_xpos[gids]
        gmat[k] = data.geom_xmat[gids]
        spos[k] = data.site_xpos[sids]
        smat[k] = data.site_xmat[sids]
    gquat = matrix_to_quat(gmat.reshape(n, len(gids), 3, 3)) if len(gids) else \
        np.empty((n, 0, 4))
    squat = matrix_to_quat(smat.reshape(n, 2, 3, 3))
    # the frame the controller used: the branch carried over the ticks (docs/math.md#branch)
    p_a, q_a = carried_absolute_frame(spos[:, 0], squat[:, 0], spos[:, 1], squat[:, 1])
    return Replay(np.asarray(t, dtype=np.float64), gpos, np.asarray(gquat), spos,
                  np.asarray(squat), np.asarray(p_a), np.asarray(q_a))


__all__ = ["Replay", "replay"]
