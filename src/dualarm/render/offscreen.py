"""Offscreen rendering of two-arm motions to MP4, with cooperative frames drawn as RGB axes.

OpenGL backend: MuJoCo's Python package reads ``MUJOCO_GL`` when ``mujoco`` is imported, so
this module does not rely on it; it creates its own EGL or OSMesa context
(``mujoco.egl.GLContext`` / ``mujoco.osmesa.GLContext``) and renders with ``MjrContext``.

* ``MUJOCO_GL=egl`` or ``MUJOCO_GL=osmesa`` set in the environment: that backend is used.
* ``MUJOCO_GL`` unset: EGL, then OSMesa, are tried, each in a short subprocess (a failed
  attempt in-process would pin PyOpenGL's platform), once per process. The choice is then
  exported as ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) before the context is created.
* Neither works: :class:`~dualarm.errors.RenderError` says what to install
  (``libegl1`` for EGL with a GPU or Mesa, ``libosmesa6`` for software OSMesa on Debian).

Frames are drawn after ``mjv_updateScene`` by appending capsules to ``scene.geoms``
(``mjv_initGeom`` + ``mjv_connector``): x red, y green, z blue. Shadows, reflections and
multisampling are off for speed. The model is drawn dressed (:func:`dualarm.render.stage.dress`:
brighter light, floor shown) on a sky gradient. Positions in m, world frame; quaternions
``(w, x, y, z)``. The experiment's grid video is :mod:`dualarm.render.grid`.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from collections.abc import Callable, Generator, Sequence
from types import TracebackType
from typing import Any, TypeVar

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from dualarm.errors import InvalidInputError, ModelError, RenderError
from dualarm.frames import absolute_frame
from dualarm.render.mp4 import write_mp4
from dualarm.render.stage import dress, fill_sky, sky_image
from dualarm.robot.model import DualArmModel
from dualarm.rotations import quat_to_matrix

Array = NDArray[np.float64]
FrameFn = Callable[[int, Array], ArrayLike]
"""``frames_to_draw`` as a callable: ``(frame_index, q) -> (K, 7)`` rows ``[p (3), Q (4)]``."""

BACKENDS = ("egl", "osmesa")
_INSTALL_HINT = (
    "install an offscreen OpenGL backend: EGL (Debian/Ubuntu: apt-get install libegl1, plus "
    "a GPU driver or Mesa's libegl-mesa0) or OSMesa (apt-get install libosmesa6), then set "
    "MUJOCO_GL=egl or MUJOCO_GL=osmesa"
)
_PROBE = (
    "from mujoco.{b} import GLContext\n"
    "c = GLContext(16, 16)\n"
    "c.make_current()\n"
    "c.free()\n"
)
_chosen: str | None = None
_probe_errors: dict[str, str] = {}


def _probe(backend: str, timeout: float = 60.0) -> bool:
    env = dict(os.environ, MUJOCO_GL=backend)
    env.pop("PYOPENGL_PLATFORM", None)
    try:
        r = subprocess.run(
            [sys.executable, "-c", _PROBE.format(b=backend)],
            env=env, capture_output=True, text=True, timeout=timeout,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        _probe_errors[backend] = str(exc)
        return False
    if r.returncode != 0:
        lines = (r.stderr or r.stdout).strip().splitlines()
        _probe_errors[backend] = lines[-1] if lines else f"exit code {r.returncode}"
    return r.returncode == 0


def gl_backend() -> str:
    """The offscreen OpenGL backend to use: ``"egl"`` or ``"osmesa"`` (cached per process).

    Honours ``MUJOCO_GL`` if it names one of them; otherwise probes EGL then OSMesa in
    subprocesses and exports the first that works as ``MUJOCO_GL``.

    Raises:
        RenderError: ``MUJOCO_GL`` names an unsupported backend, or neither EGL nor OSMesa
            can create a context (the message says what to install).

    """
    global _chosen
    if _chosen is not None:
        return _chosen
    env = os.environ.get("MUJOCO_GL", "").strip().lower()
    if env:
        if env not in BACKENDS:
            raise RenderError(
                f"MUJOCO_GL={env!r} is not an offscreen backend; use one of {', '.join(BACKENDS)}"
            )
        _chosen = env
        return env
    for b in BACKENDS:
        if _probe(b):
            os.environ["MUJOCO_GL"] = b
            _chosen = b
            return b
    details = "; ".join(f"{b}: {e}" for b, e in _probe_errors.items())
    raise RenderError(f"no offscreen OpenGL backend works ({details}); {_INSTALL_HINT}")


def _gl_context(width: int, height: int) -> Any:
    backend = gl_backend()
    platform = os.environ.get("PYOPENGL_PLATFORM")
    if platform and platform.lower() != backend:
        raise RenderError(
            f"PYOPENGL_PLATFORM={platform!r} conflicts with the {backend!r} backend; unset it "
            f"or set MUJOCO_GL={platform.lower()} before starting Python"
        )
    try:
        module = importlib.import_module(f"mujoco.{backend}")
        ctx = module.GLContext(width, height)
        ctx.make_current()
    except Exception as exc:  # any GL failure becomes one clear error
        raise RenderError(
            f"could not create a {backend} OpenGL context ({type(exc).__name__}: {exc}); "
            f"{_INSTALL_HINT}"
        ) from exc
    return ctx


_Surface = TypeVar("_Surface", bound="OffscreenSurface")


class OffscreenSurface:
    """An offscreen OpenGL context of ``width`` x ``height`` px with a MuJoCo render context.

    The base of :class:`FrameRenderer` and :class:`dualarm.render.grid.GridRenderer`: it owns
    the two GL resources (freed by :meth:`close` or on leaving a ``with`` block) and the
    read-back of the whole image, whose empty background (depth at the far plane) is painted
    as sky (:func:`dualarm.render.stage.fill_sky`).

    Args:
        model: The (dressed) model whose meshes and textures are uploaded.
        width: Image width (px).
        height: Image height (px).

    Raises:
        RenderError: No OpenGL backend works.

    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int) -> None:
        self._ctx: Any = _gl_context(width, height)
        self._con: mujoco.MjrContext | None = None
        try:  # whatever fails after the GL context exists frees both contexts
            self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
            self._full = mujoco.MjrRect(0, 0, width, height)
            self._rgb = np.empty((height, width, 3), dtype=np.uint8)
            self._depth = np.empty((height, width), dtype=np.float32)
            self._sky = sky_image(height, width)
        except BaseException:
            self.close()
            raise

    def __enter__(self: _Surface) -> _Surface:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Free the OpenGL resources (idempotent)."""
        if self._con is not None:
            self._con.free()
            self._con = None
        if self._ctx is not None:
            self._ctx.free()
            self._ctx = None

    def _current(self) -> mujoco.MjrContext:
        """The render context, its GL context made current.

        Raises:
            RenderError: The surface is closed.

        """
        if self._con is None:
            raise RenderError(f"this {type(self).__name__} is closed")
        self._ctx.make_current()
        return self._con

    def _read_image(self) -> NDArray[np.uint8]:
        """The whole rendered image, ``(height, width, 3)`` uint8, top row first, sky behind."""
        mujoco.mjr_readPixels(self._rgb, self._depth, self._full, self._con)
        img = np.ascontiguousarray(self._rgb[::-1])
        fill_sky(img, self._depth[::-1], self._sky)
        return img


# ----------------------------------------------------------------------------- drawing


def _axes_rows(p: ArrayLike, q: ArrayLike) -> Array:
    row = np.empty(7)
    row[:3] = np.asarray(p, dtype=np.float64)
    row[3:] = np.asarray(q, dtype=np.float64)
    return row


def _default_frames(kin_data: mujoco.MjData, dm: DualArmModel) -> tuple[Array, Array, Array]:
    """Rows ``[p, Q]`` of tool 1, tool 2 and the CTS absolute frame, from ``kin_data``."""
    rows = []
    for sid in dm.site_ids:
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, kin_data.site_xmat[sid])
        rows.append(_axes_rows(kin_data.site_xpos[sid], quat))
    p_a, q_a = absolute_frame(rows[0][:3], rows[0][3:], rows[1][:3], rows[1][3:])
    return rows[0], rows[1], _axes_rows(p_a, q_a)


class FrameRenderer(OffscreenSurface):
    """Offscreen renderer of a :class:`DualArmModel` at given joint positions.

    Use as a context manager (or call :meth:`close`). The model is copied and dressed
    (offscreen buffer size, light, floor shown), never modified.

    Args:
        dm: The two-arm model.
        width: Image width (pixels).
        height: Image height (pixels).
        camera: Name of a model camera. The default ``"overview"`` falls back to a free
            camera looking at the model's centre if the model has no such camera; ``None``
            always uses the free camera.

    Raises:
        RenderError: No OpenGL backend works.
        ModelError: ``camera`` names a camera the model does not have (lists those it has).

    """

    def __init__(
        self, dm: DualArmModel, width: int = 640, height: int = 480,
        camera: str | None = "overview",
    ) -> None:
        if int(width) <= 0 or int(height) <= 0:
            raise InvalidInputError(f"width and height must be positive, got {width}x{height}")
        self.dm = dm
        self.width, self.height = int(width), int(height)
        m = dress(dm.model, self.width, self.height, shadows=False)  # a copy, lit, floor shown
        self._m = m
        self._d = mujoco.MjData(m)
        self._d.qpos[:] = dm.qpos_home
        self.cam = mujoco.MjvCamera()
        cam_id = -1 if camera is None else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam_id >= 0:
            self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self.cam.fixedcamid = cam_id
        elif camera is None or camera == "overview":
            mujoco.mjv_defaultFreeCamera(m, self.cam)
        else:
            names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(m.ncam)]
            raise ModelError(
                f"camera {camera!r} not found in model {dm.name!r}; its cameras are: "
                f"{', '.join(n for n in names if n) or '(none)'} (or pass camera=None)"
            )
        self.opt = mujoco.MjvOption()
        self.scene = mujoco.MjvScene(m, maxgeom=m.ngeom + 200)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        super().__init__(m, self.width, self.height)

    def _add_capsule(self, a: Array, b: Array, radius: float, rgba: Sequence[float]) -> None:
        s = self.scene
        if s.ngeom >= s.maxgeom:
            return
        g = s.geoms[s.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                            np.eye(3).ravel(), np.asarray(rgba, dtype=np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, a, b)
        g.category = mujoco.mjtCatBit.mjCAT_DECOR
        s.ngeom += 1

    def draw_axes(self, p: ArrayLike, q: ArrayLike, length: float = 0.1,
                  radius: float = 0.006) -> None:
        """Append RGB axes of the pose ``(p, Q)`` (m, ``(w, x, y, z)``) to the scene."""
        p = np.asarray(p, dtype=np.float64)
        r = quat_to_matrix(np.asarray(q, dtype=np.float64))
        for k, rgba in enumerate(((1, 0, 0, 1), (0, 0.8, 0, 1), (0, 0.3, 1, 1))):
            self._add_capsule(p, p + length * r[:, k], radius, rgba)

    def render(
        self, q: ArrayLike, frames: ArrayLike | None = None, axis_length: float = 0.1,
        out: NDArray[np.uint8] | None = None,
    ) -> NDArray[np.uint8]:
        """Render the model at joint positions ``q`` (``n``) and return an RGB image.

        Args:
            q: Controlled joint positions, arm 1 first.
            frames: ``(K, 7)`` rows ``[p, Q]`` of frames to draw as axes. ``None``: the two
                tool frames (short axes), the CTS absolute frame and a yellow segment
                ``p1 -> p2`` (the relative position ``p_r``).
            axis_length: Length (m) of the drawn absolute/user frame axes.
            out: Optional ``(height, width, 3)`` uint8 array to fill.

        Returns:
            ``(height, width, 3)`` uint8 image (top row first).

        """
        con = self._current()  # raises RenderError once closed
        m, d = self._m, self._d
        d.qpos[:] = self.dm.qpos(q)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_camlight(m, d)
        mujoco.mjv_updateScene(m, d, self.opt, None, self.cam, mujoco.mjtCatBit.mjCAT_ALL,
                               self.scene)
        if frames is None:
            t1, t2, ab = _default_frames(d, self.dm)
            self.draw_axes(t1[:3], t1[3:], 0.6 * axis_length, 0.004)
            self.draw_axes(t2[:3], t2[3:], 0.6 * axis_length, 0.004)
            self._add_capsule(t1[:3], t2[:3], 0.003, (1.0, 0.85, 0.1, 1.0))
            self.draw_axes(ab[:3], ab[3:], axis_length)
        else:
            rows = np.asarray(frames, dtype=np.float64).reshape(-1, 7)
            for row in rows:
                self.draw_axes(row[:3], row[3:], axis_length)
        mujoco.mjr_render(self._full, self.scene, con)
        img = self._read_image()
        if out is None:
            return img.copy()
        out[...] = img
        return out


def _frames_for(
    frames_to_draw: FrameFn | ArrayLike | None, t: int, q: Array
) -> ArrayLike | None:
    if frames_to_draw is None:
        return None
    if callable(frames_to_draw):
        return frames_to_draw(t, q)
    arr = np.asarray(frames_to_draw, dtype=np.float64)
    return arr[t]


def render_video(
    dm: DualArmModel,
    qs: ArrayLike,
    path: str | os.PathLike[str],
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    frames_to_draw: FrameFn | ArrayLike | None = None,
    camera: str | None = "overview",
    axis_length: float = 0.1,
) -> int:
    """Render joint trajectories to an MP4 (:func:`dualarm.render.mp4.write_mp4`), atomically.

    Args:
        dm: The two-arm model.
        qs: ``(T, n)`` joint positions, one row per video frame.
        path: Output ``.mp4`` path. Written to a temporary file in the same directory and
            moved into place with ``os.replace``: readers never see a partial file.
        fps: Frames per second of the video.
        width: Frame width (pixels); a multiple of 16 avoids rescaling by ffmpeg.
        height: Frame height (pixels).
        frames_to_draw: Frames drawn as RGB axes: ``None`` draws the tool frames, the CTS
            absolute frame and the segment ``p1 -> p2``; an array ``(T, K, 7)`` of rows
            ``[p, Q]`` per video frame (e.g. ECTS absolute and relative frames placed where
            you want them); or a callable ``(t, q) -> (K, 7)``. ``K = 0`` draws nothing.
        camera: See :class:`FrameRenderer`.
        axis_length: Axis length (m).

    Returns:
        The number of frames written (``T``).

    Raises:
        InvalidInputError: ``qs`` is not ``(T, n)`` and finite with ``T >= 1``, ``fps <= 0``,
            or ``frames_to_draw`` has the wrong length.
        RenderError: No OpenGL backend works, or the video cannot be written.

    """
    q_arr = np.asarray(qs, dtype=np.float64)
    n = dm.n_joints
    if q_arr.ndim != 2 or q_arr.shape[1] != n or q_arr.shape[0] < 1:
        raise InvalidInputError(f"qs must have shape (T, {n}) with T >= 1, got {q_arr.shape}")
    if not np.all(np.isfinite(q_arr)):
        raise InvalidInputError("qs must be finite")
    if not fps > 0:
        raise InvalidInputError(f"fps must be positive, got {fps}")
    count = q_arr.shape[0]
    if frames_to_draw is not None and not callable(frames_to_draw):
        f_arr = np.asarray(frames_to_draw, dtype=np.float64)
        if f_arr.ndim != 3 or f_arr.shape[0] != count or f_arr.shape[2] != 7:
            raise InvalidInputError(
                f"frames_to_draw must be a callable or an array (T={count}, K, 7) of [p, Q] "
                f"rows, got shape {f_arr.shape}"
            )
        frames_to_draw = f_arr

    def frames() -> Generator[NDArray[np.uint8], None, None]:
        """The video's frames; the renderer (GL context) lives while they are drawn."""
        with FrameRenderer(dm, width, height, camera) as fr:
            buf = np.empty((fr.height, fr.width, 3), dtype=np.uint8)
            for t in range(count):
                yield fr.render(q_arr[t], _frames_for(frames_to_draw, t, q_arr[t]),
                                axis_length, out=buf)

    gen = frames()
    try:
        return write_mp4(path, gen, fps, quality=7)
    finally:
        gen.close()  # frees the GL context at once, also when writing failed
