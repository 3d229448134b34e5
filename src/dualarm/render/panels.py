"""What the robot video shows in each panel: the tracks, the colours, the camera framing.

A panel is one run (one variant) drawn over time. :func:`panel_track` computes, for the
video frames (:func:`video_indices`), the tool frames, the CTS absolute frame
``(p_a, Q_a)`` and its errors against the goal ``(p_d, Q_d)``; :func:`task_camera` frames
every panel's hands and goal with one free camera. :mod:`dualarm.render.grid_video` draws
the panels; :mod:`dualarm.render.video` writes them to an MP4. The task is anything shaped
like :class:`VideoTask` (the robot experiment's ``Setup`` is one), so rendering does not
depend on the experiments. Positions in m, world frame; quaternions ``(w, x, y, z)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from dualarm.errors import InvalidInputError
from dualarm.frames import carried_absolute_frame
from dualarm.robot.kinematics import Kinematics
from dualarm.rotations import Array, quat_conj, quat_mul, quat_rotate

if TYPE_CHECKING:  # pragma: no cover
    from dualarm.control.record import Record
    from dualarm.render.camera import CameraView
    from dualarm.robot.model import DualArmModel


class RelativeGoal(Protocol):
    """The relative task as a video needs it: an offset (m, in frame 1) and ``q_rd``."""

    @property
    def offset(self) -> Sequence[float] | None: ...  # noqa: D102

    @property
    def q_rd(self) -> Sequence[float]: ...  # noqa: D102


class VideoTask(Protocol):
    """A run's task as the video draws it: the model, the absolute goal, the relative goal.

    Attributes:
        dm: the two-arm model.
        p_d: absolute goal position (m), shape (3,).
        q_d: absolute goal orientation (w, x, y, z).
        relative: the relative goal (offset in frame 1 and relative rotation).
    """

    @property
    def dm(self) -> DualArmModel: ...  # noqa: D102

    @property
    def p_d(self) -> Array: ...  # noqa: D102

    @property
    def q_d(self) -> Array: ...  # noqa: D102

    @property
    def relative(self) -> RelativeGoal: ...  # noqa: D102


LAW_TITLES = {
    "symmetric": "CTS, \u03b1 = 1/2 fixed",
    "constant": "master-slave, \u03b1 = 1 fixed",
    "asymmetric": "adaptive \u03b1, laws 1 + 3",
    "barrier": "adaptive \u03b1 with barrier, laws 2 + 4",
    "qp": "\u03b1 chosen by the QP each tick",
    "manipulability": "\u03b1 = manipulability ratio",
}
"""What each variant's cooperation law is, for the panel titles."""
TOOL_RGBA = (0.2, 0.8, 1.0, 1.0)
"""Colours (RGBA 0-1) of the drawn frames; the legend uses the same."""
ABSOLUTE_RGBA = (1.0, 0.55, 0.05, 1.0)
GOAL_RGBA = (0.7, 0.25, 0.95, 0.45)
FOVY = 30.0
"""Vertical field of view (deg) of the video camera: narrow, to look from farther away."""
Progress = Callable[[int, int], None]
"""Progress callback: ``(frames done, frames in total)``."""


def video_indices(rec: Record, fps: float = 30.0) -> NDArray[np.intp]:
    """Ticks shown in a video at ``fps``: frame ``i`` is tick ``round(i rate / fps)``.

    Index ``len(rec.t)`` stands for the final configuration ``rec.q_final`` (at ``t = T``),
    so a run of ``T`` s gives ``floor(T fps) + 1`` frames, both ends included.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise InvalidInputError(f"fps must be > 0, got {fps!r}")
    n = len(rec.t)
    count = int(math.floor(n * fps / rec.rate_hz + 1e-9)) + 1
    return np.minimum(np.rint(np.arange(count) * rec.rate_hz / fps), n).astype(np.intp)


def _video_q(rec: Record) -> Array:
    return np.vstack([rec.q, rec.q_final[None, :]])


def _carried(poses: Sequence[Any]) -> tuple[Array, Array]:
    """The CTS absolute frame along the poses, on the branch the controller carries."""
    return carried_absolute_frame(
        np.array([k.p1 for k in poses]), np.array([k.q1 for k in poses]),
        np.array([k.p2 for k in poses]), np.array([k.q2 for k in poses]))


def goal_rows(setup: VideoTask, rec: Record, idx: NDArray[np.intp]) -> Array:
    """The goal ``[p_d, Q_d]`` at the ticks ``idx``, ``(T, 7)``: the recorded one if it moved.

    A run whose goal moves (a reference or a stream) records it at every tick
    (``Record.p_d``, ``Record.q_d``); an index past the last tick takes the last one.
    """
    if rec.p_d is None or rec.q_d is None:
        return np.tile(np.concatenate([setup.p_d, setup.q_d]), (len(idx), 1))
    k = np.minimum(idx, len(rec.t) - 1)
    return np.hstack([rec.p_d[k], rec.q_d[k]])


def video_frames(setup: VideoTask, rec: Record, indices: Sequence[int] | NDArray[np.intp]) -> Array:
    """Frames drawn in the video, ``(T, 4, 7)`` rows ``[p (m), Q (w, x, y, z)]``.

    Per video frame (``indices`` as in :func:`video_indices`): the CTS absolute frame, the
    absolute goal ``(p_d, Q_d)``, the relative frame (tool 2, whose pose relative to tool 1
    the mating task controls) and the mating target ``(p1 + R1 o, Q1 Q_rd)``.
    """
    kin = Kinematics(setup.dm)
    qs = _video_q(rec)
    off = np.asarray(setup.relative.offset or (0.0, 0.0, 0.0))
    q_rd = np.asarray(setup.relative.q_rd)
    idx = np.asarray(indices)
    goals = goal_rows(setup, rec, idx)
    traj = getattr(setup.relative, "trajectory", None)
    rel = None
    if traj is not None:  # the relative pose moves: its value at each frame's tick
        ts = rec.t[np.minimum(idx, len(rec.t) - 1)]
        rel = traj.sample(ts, off, q_rd)
    out = np.empty((len(indices), 4, 7))
    poses = [kin.update(qs[k]) for k in indices]
    _, q_as = _carried(poses)
    for i, ks in enumerate(poses):
        o, r = (off, q_rd) if rel is None else (rel[i, :3], rel[i, 3:7])
        out[i, 0] = np.concatenate([0.5 * (ks.p1 + ks.p2), q_as[i]])
        out[i, 1] = goals[i]
        out[i, 2] = np.concatenate([ks.p2, ks.q2])
        out[i, 3] = np.concatenate([ks.p1 + quat_rotate(ks.q1, o), quat_mul(ks.q1, r)])
    return out


@dataclass(frozen=True)
class PanelTrack:
    """What one panel shows, per video frame: joints, frames, alpha and the errors.

    Attributes:
        variant: variant name; ``title`` its law (:data:`LAW_TITLES`).
        t: time (s) of each video frame, ``(T,)``.
        q: joint positions (rad), ``(T, n)``.
        tools: ``(T, 2, 7)`` rows ``[p (m), Q (w, x, y, z)]`` of tool 1 and tool 2.
        absolute: ``(T, 7)`` the CTS absolute frame.
        alpha_p, alpha_w: cooperation parameters, ``(T,)`` (the last tick's at ``t = T``).
        error_p: ``|p_a - p_d|`` (m), ``(T,)``; angle: rotation angle of ``Q_d^-1 Q_a`` (rad).
        goal: ``(T, 7)`` the goal ``[p_d, Q_d]`` at each frame (it moves along a reference).
        path: ``(M, 3)`` the goal's positions over the whole run when it moves (the reference
            path the video draws), else ``None``.
        qpos: ``(T, nq)`` every coordinate (held parts' poses too) when the run recorded them.
        forces: ``(T, k, 6)`` arrows ``[point (m), force (N)]``: each hand's force on its
            part at its tool point and the contact force between the parts (held parts).

    """

    variant: str
    title: str
    t: Array
    q: Array
    tools: Array
    absolute: Array
    alpha_p: Array
    alpha_w: Array
    error_p: Array
    angle: Array
    goal: Array | None = None
    path: Array | None = None
    qpos: Array | None = None
    forces: Array | None = None


def panel_track(setup: VideoTask, variant: str, rec: Record, fps: float = 30.0) -> PanelTrack:
    """The :class:`PanelTrack` of ``rec`` at ``fps`` (frames of :func:`video_indices`)."""
    idx = video_indices(rec, fps)
    qs = _video_q(rec)[idx]
    kin = Kinematics(setup.dm)
    tools = np.empty((len(idx), 2, 7))
    ab = np.empty((len(idx), 7))
    err = np.empty(len(idx))
    ang = np.empty(len(idx))
    goals = goal_rows(setup, rec, idx)
    poses = [kin.update(q) for q in qs]
    _, q_as = _carried(poses)
    for i, ks in enumerate(poses):
        q_d_conj = quat_conj(goals[i, 3:])
        tools[i, 0, :3], tools[i, 0, 3:] = ks.p1, ks.q1
        tools[i, 1, :3], tools[i, 1, 3:] = ks.p2, ks.q2
        p_a, q_a = 0.5 * (ks.p1 + ks.p2), q_as[i]
        ab[i, :3], ab[i, 3:] = p_a, q_a
        err[i] = float(np.linalg.norm(p_a - goals[i, :3]))
        q_e = quat_mul(q_d_conj, q_a)
        ang[i] = 2.0 * math.atan2(float(np.linalg.norm(q_e[1:])), abs(float(q_e[0])))
    last = len(rec.t) - 1
    k = np.minimum(idx, last)
    t = np.where(idx > last, len(rec.t) / rec.rate_hz, rec.t[k])
    path = None
    if rec.p_d is not None:
        path = rec.p_d[:: max(1, len(rec.t) // 400)]
    qpos = forces = None
    if rec.qpos is not None and rec.wrench is not None:
        qpos = rec.qpos[k]
        forces = np.zeros((len(idx), 3, 6))
        forces[:, :2, :3] = tools[:, :, :3]
        forces[:, :2, 3:] = rec.wrench[k, :, :3]
        if rec.contact_point is not None:
            forces[:, 2] = rec.contact_point[k]
    return PanelTrack(variant, LAW_TITLES.get(variant, variant), t, qs, tools, ab,
                      rec.alpha_p[k], rec.alpha_w[k], err, ang, goals, path, qpos, forces)


def task_points(setup: VideoTask, tracks: Sequence[PanelTrack]) -> Array:
    """The points the camera frames: both hands over every run, the goal and the start."""
    hands = np.concatenate([tr.tools[:, :, :3].reshape(-1, 3) for tr in tracks])
    paths = [tr.path for tr in tracks if tr.path is not None]
    return np.vstack([hands, setup.p_d[None, :], *paths])


def task_camera(
    points: Array, context: Array, aspect: float, fovy: float = 30.0,
    azimuth: float = 210.0, elevation: float = -35.0, fill: float = 0.88,
    centre: tuple[float, float] = (0.0, -0.12),
) -> CameraView:
    """A free camera centred on the task ``points`` (``(N, 3)``, m), showing ``context`` too.

    ``context`` holds the points that must be in view as well (the table under the task,
    the arms); the view is from ``azimuth`` and ``elevation`` (deg).

    The middle of the task's bounding box projects to ``centre`` (normalised image
    coordinates, a little below the middle, away from the panel's text) and every point lies
    within ``fill`` of the image centre. ``fovy`` (deg) is the vertical field of view the
    renderer must use (:data:`FOVY`).
    """
    from dualarm.render.camera import frame_points

    anchor = 0.5 * (points.min(axis=0) + points.max(axis=0))
    return frame_points(np.vstack([points, context]), aspect, fovy, azimuth, elevation, fill,
                        centre=centre, anchor=anchor)


__all__ = [
    "ABSOLUTE_RGBA", "FOVY", "GOAL_RGBA", "LAW_TITLES", "TOOL_RGBA", "PanelTrack", "Progress",
    "VideoTask", "panel_track", "task_camera", "task_points", "video_frames", "video_indices",
]
