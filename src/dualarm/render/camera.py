"""A free camera framed on a set of points, and the pinhole projection MuJoCo renders with.

MuJoCo's free camera (``mjCAMERA_FREE``) looks at ``lookat`` from ``distance`` (m) along

    forward = (cos(el) cos(az), cos(el) sin(az), sin(el)),   up = (-sin(el) cos(az),
    -sin(el) sin(az), cos(el)),

(azimuth ``az`` and elevation ``el`` in degrees, ``el < 0`` looks down), so the eye is at
``lookat - distance * forward``. Its vertical field of view is the model's
``vis.global_.fovy`` and the horizontal one follows from the viewport's aspect ratio.

:func:`frame_points` chooses ``lookat`` and ``distance`` so that every point projects inside
a fraction ``fill`` of the image's half width and half height. :func:`project` maps world
points to pixels with the ``mjvGLCamera`` that ``mjv_updateScene`` actually computed, so tests
can check the framing against what is rendered rather than against this module's own maths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from dualarm.errors import InvalidInputError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class CameraView:
    """A free camera: ``lookat`` (m, world), ``distance`` (m), ``azimuth``/``elevation`` (deg)."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float

    def basis(self) -> tuple[Array, Array, Array]:
        """``(forward, up, right)`` unit vectors (world frame)."""
        return _basis(self.azimuth, self.elevation)

    def eye(self) -> Array:
        """Camera position (m, world)."""
        fwd, _, _ = self.basis()
        return np.asarray(self.lookat) - self.distance * fwd

    def apply(self, cam: mujoco.MjvCamera) -> None:
        """Set ``cam`` to this free camera."""
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self.lookat
        cam.distance = self.distance
        cam.azimuth = self.azimuth
        cam.elevation = self.elevation


def _basis(azimuth: float, elevation: float) -> tuple[Array, Array, Array]:
    az, el = math.radians(azimuth), math.radians(elevation)
    fwd = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    return fwd, up, np.cross(fwd, up)


def frame_points(
    points: ArrayLike, aspect: float, fovy: float = 45.0, azimuth: float = 205.0,
    elevation: float = -25.0, fill: float = 0.8, min_distance: float = 0.3,
    centre: tuple[float, float] = (0.0, 0.0), anchor: ArrayLike | None = None,
) -> CameraView:
    """The free camera at ``azimuth``/``elevation`` (deg) that frames ``points`` (``(N, 3)``, m).

    In normalised image coordinates (``-1..1`` from left to right and bottom to top, for an
    image of ``aspect`` = width / height and vertical field of view ``fovy`` in deg), the
    points' projected extent is centred on ``centre`` and the camera is as close as it can
    be while every point lies within ``fill`` of that centre (``|u - cu| <= fill``,
    ``|v - cv| <= fill``). Keep ``fill + |c| <= 1`` to stay inside the image.

    With an ``anchor`` point (m) instead, the anchor projects to ``centre`` and every point
    lies within ``fill`` of the image centre (``|u|, |v| <= fill``): the view is centred on
    the anchor (the task) while showing all the points (e.g. the whole arms).

    Raises:
        InvalidInputError: no finite points, or ``aspect``, ``fovy`` or ``fill`` out of range.

    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        raise InvalidInputError("frame_points needs at least one finite point")
    if not (aspect > 0 and 0 < fovy < 180 and 0 < fill <= 1):
        raise InvalidInputError(f"need aspect > 0, 0 < fovy < 180 deg and 0 < fill <= 1, got "
                                f"aspect={aspect}, fovy={fovy}, fill={fill}")
    fwd, up, right = _basis(azimuth, elevation)
    ty = fill * math.tan(math.radians(fovy) / 2)
    tx = ty * aspect
    lookat = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    anchor_pt = None if anchor is None else np.asarray(anchor, dtype=np.float64).reshape(3)
    window = centre if anchor_pt is None else (0.0, 0.0)
    distance = min_distance
    for _ in range(6):  # distance for the current centre, then re-centre on the extent
        r = pts - lookat
        a, b, c = r @ right, r @ up, r @ fwd
        distance = _distance(a, b, c, tx, ty, window, fill, min_distance)
        z = distance + c
        u, v = a / z, b / z
        if anchor_pt is None:
            du = 0.5 * (u.max() + u.min()) - centre[0] * tx / fill
            dv = 0.5 * (v.max() + v.min()) - centre[1] * ty / fill
        else:
            ra = anchor_pt - lookat
            za = distance + ra @ fwd
            du = (ra @ right) / za - centre[0] * tx / fill
            dv = (ra @ up) / za - centre[1] * ty / fill
        lookat = lookat + distance * (du * right + dv * up)
    r = pts - lookat
    a, b, c = r @ right, r @ up, r @ fwd
    distance = _distance(a, b, c, tx, ty, window, fill, min_distance)
    return CameraView((float(lookat[0]), float(lookat[1]), float(lookat[2])), distance,
                      float(azimuth), float(elevation))


def _distance(a: Array, b: Array, c: Array, tx: float, ty: float,
              centre: tuple[float, float], fill: float, min_distance: float) -> float:
    """Smallest camera distance (m) that puts every point inside the window.

    ``(a, b, c)`` are the points' right, up and forward offsets (m) from the look-at point,
    which projects to the image centre; the window is ``[c - fill, c + fill]`` in
    normalised image units around ``centre``.
    """
    sx, sy = tx / fill, ty / fill  # tan of the half field of view
    d = min_distance
    for coord, s, cen in ((a, sx, centre[0]), (b, sy, centre[1])):
        lo, hi = (cen - fill) * s, (cen + fill) * s
        # coord / (D + c) <= hi  and  >= lo, for D + c > 0
        with np.errstate(divide="ignore"):
            need_hi = np.where(coord > 0, coord / hi - c, -np.inf) if hi > 0 else np.full_like(
                coord, np.inf)
            need_lo = np.where(coord < 0, coord / lo - c, -np.inf) if lo < 0 else np.full_like(
                coord, np.inf)
        d = max(d, float(np.max(need_hi)), float(np.max(need_lo)))
    return d


def project(gl_camera: mujoco.MjvGLCamera, points: ArrayLike, width: int, height: int) -> Array:
    """Pixel coordinates ``(N, 2)`` (column, row from the top) of world ``points`` (m).

    Uses the camera of a rendered scene (after ``mjv_updateScene``, the mean of its two eyes
    ``mjv_averageCamera(scene.camera[0], scene.camera[1])``, as a mono image is drawn) and
    MuJoCo's rule for the frustum: its half width is ``aspect (top - bottom) / 2`` at the near
    plane, centred on ``frustum_center``. Points behind the camera get NaN.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pos = np.asarray(gl_camera.pos, dtype=np.float64)
    fwd = np.asarray(gl_camera.forward, dtype=np.float64)
    up = np.asarray(gl_camera.up, dtype=np.float64)
    right = np.cross(fwd, up)
    near = float(gl_camera.frustum_near)
    top, bottom = float(gl_camera.frustum_top), float(gl_camera.frustum_bottom)
    half_w = 0.5 * width / height * (top - bottom)
    centre = float(gl_camera.frustum_center)
    r = pts - pos
    z = r @ fwd
    with np.errstate(divide="ignore", invalid="ignore"):
        xn = near * (r @ right) / z
        yn = near * (r @ up) / z
    col = (xn - (centre - half_w)) / (2 * half_w) * width
    row = (top - yn) / (top - bottom) * height
    out = np.stack([col, row], axis=1)
    out[z <= 0] = np.nan
    return out


__all__ = ["CameraView", "frame_points", "project"]
