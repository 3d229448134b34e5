"""Several views of one model in one image: a grid of panels sharing one camera.

One OpenGL context of the whole image size renders every panel into its own viewport
(``mjr_render`` with a sub-rectangle), then the image is read back once, with depth, and
the empty background is painted as sky (:func:`dualarm.render.stage.fill_sky`). Each panel
has its own ``MjData`` (its own joint positions) and its own decorations, drawn by a
callback between ``mjv_updateScene`` and ``mjr_render``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from dualarm.errors import InvalidInputError
from dualarm.render.camera import CameraView
from dualarm.render.offscreen import OffscreenSurface
from dualarm.render.overlay import Rect
from dualarm.render.stage import dress
from dualarm.robot.model import DualArmModel

Decorate = Callable[[int, mujoco.MjvScene, mujoco.MjData], None]
"""``decorate(panel, scene, data)``: append decoration geoms for ``panel`` to ``scene``."""


def grid_shape(n: int, width: int, height: int, aspect: float = 4.0 / 3.0) -> tuple[int, int]:
    """``(columns, rows)`` for ``n`` panels in ``width`` x ``height`` px.

    Chooses the grid whose panels are largest once weighted by how close their aspect ratio
    is to ``aspect`` (``area * min(r, 1/r)``, ``r = panel aspect / aspect``): 6 panels in
    1280x680 give 3x2, 4 give 2x2, 2 give 2x1.
    """
    if n < 1:
        raise InvalidInputError(f"need at least one panel, got {n}")
    best, best_score = (1, n), -1.0
    for cols in range(1, n + 1):
        rows = math.ceil(n / cols)
        if (cols - 1) * rows >= n:  # a whole empty column
            continue
        w, h = width / cols, height / rows
        r = (w / h) / aspect
        score = w * h * min(r, 1.0 / r)
        if score > best_score + 1e-9:
            best, best_score = (cols, rows), score
    return best


def grid_rects(n: int, width: int, height: int, top: int = 0) -> list[Rect]:
    """Pixel rectangles of ``n`` panels filling ``width`` x ``height`` below row ``top``.

    Row by row; a last, partly filled row is centred.
    """
    cols, rows = grid_shape(n, width, height)
    w, h = width // cols, height // rows
    rects = []
    for i in range(n):
        r, c = divmod(i, cols)
        in_row = min(cols, n - r * cols)
        x0 = (width - in_row * w) // 2
        rects.append(Rect(x0 + c * w, top + r * h, w, h))
    return rects


class GridRenderer(OffscreenSurface):
    """Offscreen renderer of ``len(panels)`` views of ``dm`` in one ``width`` x ``height`` image.

    Use as a context manager. The model is copied and dressed (:func:`dress`), never modified.

    Args:
        dm: The two-arm model (its joints are set per panel).
        width: Image width (px).
        height: Image height (px).
        panels: Panel rectangles (top-left origin), inside the image.
        view: The free camera shared by every panel.
        shadows: Let the model's lights cast shadows (slower).
        extra_geoms: Room in the scene for decorations, per panel.
        fovy: Vertical field of view (deg) of the free camera; ``None`` keeps the model's.

    Raises:
        RenderError: No OpenGL backend works.

    """

    def __init__(
        self, dm: DualArmModel, width: int, height: int, panels: Sequence[Rect],
        view: CameraView, shadows: bool = True, extra_geoms: int = 1500,
        fovy: float | None = None,
    ) -> None:
        if width <= 0 or height <= 0 or not panels:
            raise InvalidInputError(f"need a positive size and panels, got {width}x{height}, "
                                    f"{len(panels)} panels")
        for p in panels:
            if p.x < 0 or p.y < 0 or p.x + p.w > width or p.y + p.h > height or p.w < 1 or p.h < 1:
                raise InvalidInputError(f"panel {p} is not inside the {width}x{height} image")
        self.dm = dm
        self.width, self.height = int(width), int(height)
        self.panels = list(panels)
        self.model = dress(dm.model, self.width, self.height, shadows)
        if fovy is not None:
            self.model.vis.global_.fovy = float(fovy)
        self.datas = [mujoco.MjData(self.model) for _ in self.panels]
        for d in self.datas:
            d.qpos[:] = dm.qpos_home
        self.cam = mujoco.MjvCamera()
        view.apply(self.cam)
        self.view = view
        self.opt = mujoco.MjvOption()
        self.scene = mujoco.MjvScene(self.model, maxgeom=self.model.ngeom + extra_geoms)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(shadows)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        super().__init__(self.model, self.width, self.height)
        #: GL cameras of the last render, one per panel: the mean of the two eyes, as MuJoCo
        #: renders a mono image (for :func:`dualarm.render.camera.project`).
        self.gl_cameras: list[mujoco.MjvGLCamera] = [mujoco.MjvGLCamera() for _ in panels]

    def render(self, qs: Sequence[ArrayLike], decorate: Decorate | None = None
               ) -> NDArray[np.uint8]:
        """Render panel ``i`` at joint positions ``qs[i]``; return the ``(H, W, 3)`` image.

        ``qs[i]`` holds the controlled joints (``n``) or every coordinate (``nq``, e.g. with
        held parts' free joints).

        Pixels outside every panel and the empty background inside them are sky.
        """
        con = self._current()  # raises RenderError once closed
        if len(qs) != len(self.panels):
            raise InvalidInputError(f"need {len(self.panels)} joint vectors, got {len(qs)}")
        m = self.model
        mujoco.mjr_rectangle(self._full, 0.0, 0.0, 0.0, 1.0)
        for i, (rect, d, q) in enumerate(zip(self.panels, self.datas, qs, strict=True)):
            qa = np.asarray(q, dtype=np.float64)
            d.qpos[:] = qa if qa.shape == (m.nq,) else self.dm.qpos(qa)  # or every coordinate
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_camlight(m, d)
            mujoco.mjv_updateScene(m, d, self.opt, None, self.cam,
                                   mujoco.mjtCatBit.mjCAT_ALL, self.scene)
            if decorate is not None:
                decorate(i, self.scene, d)
            viewport = mujoco.MjrRect(rect.x, self.height - rect.y - rect.h, rect.w, rect.h)
            mujoco.mjr_render(viewport, self.scene, con)
            self.gl_cameras[i] = mujoco.mjv_averageCamera(self.scene.camera[0],
                                                          self.scene.camera[1])
        return self._read_image()


__all__ = ["GridRenderer", "grid_rects", "grid_shape"]
