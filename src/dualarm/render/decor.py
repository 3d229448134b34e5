"""Decorations appended to a MuJoCo scene after ``mjv_updateScene``: triads, balls, paths.

Every function appends ``mjvGeom`` entries (category ``mjCAT_DECOR``) to ``scene.geoms`` and
silently stops when the scene is full (``scene.ngeom == scene.maxgeom``), so a long path can
never overflow the scene. Positions in m, world frame; quaternions ``(w, x, y, z)``; colours
RGBA in ``[0, 1]``. Nothing here touches the model or the simulation data.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from dualarm.rotations import quat_to_matrix

Array = NDArray[np.float64]
RGBA = Sequence[float]

AXIS_RGB = ((0.92, 0.16, 0.12), (0.12, 0.75, 0.2), (0.15, 0.35, 1.0))
"""Axis colours of a triad: x red, y green, z blue."""


def _free(scene: mujoco.MjvScene) -> mujoco.MjvGeom | None:
    if scene.ngeom >= scene.maxgeom:
        return None
    return scene.geoms[scene.ngeom]


def add_geom(
    scene: mujoco.MjvScene, kind: mujoco.mjtGeom, size: ArrayLike, pos: ArrayLike,
    mat: ArrayLike | None, rgba: RGBA,
) -> bool:
    """Append one geom of type ``kind`` (``size`` as in MJCF, half sizes, m) at ``pos``.

    ``mat`` is the 3x3 orientation (world from geom), identity if ``None``. Returns ``False``
    if the scene was full and nothing was added.
    """
    g = _free(scene)
    if g is None:
        return False
    r = np.eye(3) if mat is None else np.asarray(mat, dtype=np.float64).reshape(3, 3)
    mujoco.mjv_initGeom(g, kind, np.asarray(size, dtype=np.float64),
                        np.asarray(pos, dtype=np.float64), r.ravel(),
                        np.asarray(rgba, dtype=np.float32))
    g.category = mujoco.mjtCatBit.mjCAT_DECOR
    scene.ngeom += 1
    return True


def add_segment(
    scene: mujoco.MjvScene, a: ArrayLike, b: ArrayLike, radius: float, rgba: RGBA,
    kind: mujoco.mjtGeom = mujoco.mjtGeom.mjGEOM_CAPSULE,
) -> bool:
    """Append a capsule (or cylinder, arrow, ...) of ``radius`` (m) from ``a`` to ``b``."""
    g = _free(scene)
    if g is None:
        return False
    mujoco.mjv_initGeom(g, kind, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                        np.asarray(rgba, dtype=np.float32))
    mujoco.mjv_connector(g, kind, radius, np.asarray(a, dtype=np.float64),
                         np.asarray(b, dtype=np.float64))
    g.category = mujoco.mjtCatBit.mjCAT_DECOR
    scene.ngeom += 1
    return True


def add_sphere(scene: mujoco.MjvScene, p: ArrayLike, radius: float, rgba: RGBA) -> bool:
    """Append a ball of ``radius`` (m) centred at ``p``."""
    return add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, (radius, radius, radius), p, None,
                    rgba)


def add_triad(
    scene: mujoco.MjvScene, p: ArrayLike, q: ArrayLike, length: float, radius: float,
    alpha: float = 1.0,
) -> None:
    """Append the axes of the pose ``(p, Q)``: capsules of ``length`` (m), x red, y green, z blue.

    ``alpha`` < 1 draws them translucent (the goal, for instance).
    """
    p = np.asarray(p, dtype=np.float64)
    r = quat_to_matrix(np.asarray(q, dtype=np.float64))
    for k, rgb in enumerate(AXIS_RGB):
        add_segment(scene, p, p + length * r[:, k], radius, (*rgb, alpha))


def add_path(
    scene: mujoco.MjvScene, points: ArrayLike, radius: float, rgba: RGBA,
    min_step: float = 0.004,
) -> int:
    """Append a polyline through ``points`` (``(N, 3)``, m) as thin capsules.

    Points closer than ``min_step`` (m) to the last drawn one are skipped, so a slow part of
    the path costs few geoms. Returns the number of segments added.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) < 2:
        return 0
    added = 0
    last = pts[0]
    for p in pts[1:]:
        if float(np.linalg.norm(p - last)) < min_step:
            continue
        if not add_segment(scene, last, p, radius, rgba):
            break
        added += 1
        last = p
    if added and float(np.linalg.norm(pts[-1] - last)) > 0.0:
        add_segment(scene, last, pts[-1], radius, rgba)
    return added


def add_gripper(
    scene: mujoco.MjvScene, flange: ArrayLike, tcp: ArrayLike, q_tcp: ArrayLike,
    rgba: RGBA = (0.78, 0.79, 0.82, 1.0),
) -> None:
    """Append a schematic parallel gripper from ``flange`` to the tool point ``tcp``.

    For models whose tool site lies beyond a flange with no hand attached (the tool frame
    would otherwise float in the air): a palm box near the flange and two fingers along the
    site's y axis (the finger axis of the Panda and YuMi hands), ending at ``tcp``.
    """
    f = np.asarray(flange, dtype=np.float64)
    t = np.asarray(tcp, dtype=np.float64)
    axis = t - f
    length = float(np.linalg.norm(axis))
    if length < 1e-6:
        return
    z = axis / length
    r = quat_to_matrix(np.asarray(q_tcp, dtype=np.float64))
    y = r[:, 1] - z * float(r[:, 1] @ z)
    ny = float(np.linalg.norm(y))
    y = y / ny if ny > 1e-9 else np.cross(z, np.eye(3)[int(np.argmin(np.abs(z)))])
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    mat = np.stack([x, y, z], axis=1)
    palm_h = 0.2 * length
    add_segment(scene, f, f + 0.5 * palm_h * z, 0.03, rgba, mujoco.mjtGeom.mjGEOM_CYLINDER)
    add_geom(scene, mujoco.mjtGeom.mjGEOM_BOX, (0.018, 0.05, 0.5 * palm_h),
             f + palm_h * z, mat, rgba)
    dark = (0.3, 0.3, 0.33, 1.0)
    finger_len = 0.45 * length
    for side in (-1.0, 1.0):
        c = t - 0.5 * finger_len * z + side * 0.014 * y
        add_geom(scene, mujoco.mjtGeom.mjGEOM_BOX, (0.009, 0.006, 0.5 * finger_len), c, mat,
                 dark)


__all__ = ["AXIS_RGB", "add_geom", "add_gripper", "add_path", "add_segment", "add_sphere",
           "add_triad"]
