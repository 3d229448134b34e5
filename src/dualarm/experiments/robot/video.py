"""The robot experiment's video: which ticks are shown and which frames are drawn."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from dualarm.errors import InvalidInputError
from dualarm.frames import absolute_frame
from dualarm.robot.kinematics import Kinematics
from dualarm.rotations import Array, quat_mul, quat_rotate

if TYPE_CHECKING:  # pragma: no cover
    from dualarm.experiments.robot.setup import Setup
    from dualarm.robot.loop import Record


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


def video_frames(setup: Setup, rec: Record, indices: Sequence[int] | NDArray[np.intp]) -> Array:
    """Frames drawn in the video, ``(T, 4, 7)`` rows ``[p (m), Q (w, x, y, z)]``.

    Per video frame (``indices`` as in :func:`video_indices`): the CTS absolute frame, the
    absolute goal ``(p_d, Q_d)``, the relative frame (tool 2, whose pose relative to tool 1
    the mating task controls) and the mating target ``(p1 + R1 o, Q1 Q_rd)``.
    """
    kin = Kinematics(setup.dm)
    qs = _video_q(rec)
    off = np.asarray(setup.relative.offset or (0.0, 0.0, 0.0))
    q_rd = np.asarray(setup.relative.q_rd)
    goal = np.concatenate([setup.p_d, setup.q_d])
    out = np.empty((len(indices), 4, 7))
    for i, k in enumerate(indices):
        ks = kin.update(qs[k])
        p_a, q_a = absolute_frame(ks.p1, ks.q1, ks.p2, ks.q2)
        out[i, 0] = np.concatenate([p_a, q_a])
        out[i, 1] = goal
        out[i, 2] = np.concatenate([ks.p2, ks.q2])
        out[i, 3] = np.concatenate([ks.p1 + quat_rotate(ks.q1, off), quat_mul(ks.q1, q_rd)])
    return out


def render_run_video(
    setup: Setup, rec: Record, path: str | Path, fps: float = 30.0, width: int = 640,
    height: int = 480,
) -> int:
    """Render ``rec`` to an MP4 at ``fps`` (real time) with the frames of :func:`video_frames`.

    Returns:
        The number of video frames, ``len(video_indices(rec, fps))``.

    Raises:
        RenderError: no offscreen OpenGL backend (see :mod:`dualarm.robot.render`).

    """
    from dualarm.robot.render import render_video

    idx = video_indices(rec, fps)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return render_video(setup.dm, _video_q(rec)[idx], path, fps=fps, width=width,
                        height=height, frames_to_draw=video_frames(setup, rec, idx),
                        axis_length=0.08)


__all__ = ["render_run_video", "video_frames", "video_indices"]
