"""The grid video's frames: all variants side by side, drawn with one camera at one time.

:class:`GridVideo` prepares what every frame needs (the panels' tracks, the camera framed on
the task, the table, the decorations and the legend) and renders frame ``i`` on demand;
:func:`~dualarm.render.video.render_grid_video` writes them to an MP4. What is
drawn is described in :mod:`dualarm.render.video`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from types import TracebackType
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import NDArray

from dualarm import style
from dualarm.errors import InvalidInputError
from dualarm.render import decor
from dualarm.render.camera import project
from dualarm.render.grid import GridRenderer, grid_rects
from dualarm.render.overlay import Gauge, LegendItem, Rect, annotate, draw_legend, draw_panel_text
from dualarm.render.panels import (
    ABSOLUTE_RGBA,
    FOVY,
    GOAL_RGBA,
    TOOL_RGBA,
    PanelTrack,
    panel_track,
    task_camera,
    task_points,
)
from dualarm.render.stage import meshed_stand_in, table_under
from dualarm.robot.model import DualArmModel
from dualarm.rotations import Array

if TYPE_CHECKING:  # pragma: no cover
    from dualarm.control.record import Record
    from dualarm.render.panels import VideoTask

CONTEXT_JOINTS = 4
"""The camera keeps the links of each arm's last joints in view (4 of 7: elbow to hand)."""
ALPHA_P_RGB = (255, 150, 40)
"""Colours (RGB 0-255) of the alpha gauges."""
ALPHA_W_RGB = (80, 200, 220)


def _rgb255(c: Sequence[float]) -> tuple[int, int, int]:
    return (int(255 * c[0]), int(255 * c[1]), int(255 * c[2]))


LEGEND = (
    LegendItem("ball", _rgb255(TOOL_RGBA), "tool frames (small)"),
    LegendItem("ball", _rgb255(ABSOLUTE_RGBA), "absolute frame (large)"),
    LegendItem("line", _rgb255(ABSOLUTE_RGBA), "its path"),
    LegendItem("ring", (190, 120, 240), "goal (translucent; a moving goal's path in purple)"),
    LegendItem("triad", (0, 0, 0), "x y z = red green blue"),
)


def _arm_bodies(dm: DualArmModel, data: mujoco.MjData, last: int | None = None) -> Array:
    """World positions (m) of the bodies moved by the controlled joints.

    With ``last``, only those of each arm's last ``last`` joints (e.g. forearm and wrist).
    """
    m = dm.model
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
           for arm in dm.joint_names for j in (arm if last is None else arm[-last:])]
    return np.array([data.xpos[m.jnt_bodyid[j]] for j in ids])


def _bare_tools(dm: DualArmModel) -> list[tuple[int, int]]:
    """``(arm, body)`` of the tool sites whose body has no geometry (no hand is drawn).

    Only sites more than 2 cm from their body count; a schematic gripper is drawn there.
    """
    m = dm.model
    bare = []
    for arm, sid in enumerate(dm.site_ids):
        b = int(m.site_bodyid[sid])
        if not np.any(m.geom_bodyid == b) and float(np.linalg.norm(m.site_pos[sid])) > 0.02:
            bare.append((arm, b))
    return bare


def _rgba(color: str) -> tuple[float, float, float, float]:
    c = color.lstrip("#")
    return (int(c[0:2], 16) / 255, int(c[2:4], 16) / 255, int(c[4:6], 16) / 255, 1.0)


WRIST_RGBA = _rgba(style.WRIST_FORCE_COLOR)
"""A hand's force on its part (:data:`dualarm.style.WRIST_FORCE_COLOR`)."""
CONTACT_RGBA = _rgba(style.CONTACT_FORCE_COLOR)
"""The contact force between the parts."""


LEGEND_FORCES = (
    LegendItem("arrow", _rgb255(WRIST_RGBA),
               f"each hand's force on its part ({100 * style.FORCE_SCALE:g} cm per N, "
               f"at most {100 * style.FORCE_MAX_LENGTH:g} cm)"),
    LegendItem("arrow", _rgb255(CONTACT_RGBA), "contact force between the parts"),
)
"""The second legend row of a video whose runs hold parts (their force arrows)."""


class GridVideo:
    """Frames of the grid video of ``records`` (see ``render_grid_video`` for the arguments).

    Use as a context manager (it holds an OpenGL context). Attributes: ``tracks`` (one
    :class:`PanelTrack` per panel), ``rects`` (panel rectangles, px), ``view`` (the shared
    camera), ``look`` (the model drawn: ``setup.dm`` or its meshed stand-in), ``count``
    (frames), ``table`` (a decoration table, if the model has none under the hands).
    """

    def __init__(
        self, setup: VideoTask, records: Mapping[str, Record],
        variants: Sequence[str] | None = None,
        fps: float = 30.0, width: int = 1280, height: int = 720, shadows: bool = False,
        meshes: bool = True,
    ) -> None:
        names = list(records) if variants is None else list(variants)
        missing = [v for v in names if v not in records]
        if not names or missing:
            raise InvalidInputError(f"variants {missing or names!r} have no run; runs: "
                                    f"{', '.join(records) or '(none)'}")
        if int(width) < 320 or int(height) < 240:
            raise InvalidInputError(f"video size must be at least 320x240, got "
                                    f"{width}x{height}")
        self.setup = setup
        self.width, self.height = int(width), int(height)
        self.tracks: list[PanelTrack] = [panel_track(setup, v, records[v], fps) for v in names]
        self.count = len(self.tracks[0].t)
        if any(len(tr.t) != self.count for tr in self.tracks):
            raise InvalidInputError("the variants' runs differ in length; render them "
                                    "separately")
        row = max(24, self.height // 18)
        # held parts: a second row for the force arrows (the first row is full at 1280 px)
        self.legend_rows: tuple[tuple[LegendItem, ...], ...] = (LEGEND,) + (
            (LEGEND_FORCES,) if any(tr.forces is not None for tr in self.tracks) else ())
        self.legend_h = row * len(self.legend_rows)
        self.rects = grid_rects(len(names), self.width, self.height - self.legend_h)
        self.look: DualArmModel = (meshed_stand_in(setup.dm) if meshes else None) or setup.dm
        look = self.look
        data = mujoco.MjData(look.model)
        data.qpos[:] = look.qpos(self.tracks[0].q[0])
        mujoco.mj_kinematics(look.model, data)
        pts = task_points(setup, self.tracks)
        self.support_z, self.table = table_under(look.model, data, pts)
        support = np.array([self.tracks[0].absolute[0, :3], setup.p_d])
        support[:, 2] = self.support_z
        arms = _arm_bodies(look, data, CONTEXT_JOINTS)
        support = np.vstack([support, arms])
        self.view = task_camera(pts, support, self.rects[0].w / self.rects[0].h, FOVY)
        self._bare = _bare_tools(look)
        self._goal = np.concatenate([setup.p_d, setup.q_d])
        self._i = 0
        drawn = "" if look is setup.dm else f", {look.name} meshes"
        self.note = f"model {setup.dm.name}{drawn}; one camera, one clock"
        self.renderer = GridRenderer(look, self.width, self.height, self.rects, self.view,
                                     shadows=shadows, fovy=FOVY)

    def __enter__(self) -> GridVideo:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """Free the renderer (idempotent)."""
        self.renderer.close()

    def _decorate(self, panel: int, scene: mujoco.MjvScene, d: mujoco.MjData) -> None:
        tr, i = self.tracks[panel], self._i
        geom = mujoco.mjtGeom
        if self.table is not None:
            decor.add_geom(scene, geom.mjGEOM_BOX, self.table.half, self.table.pos, None,
                           (0.62, 0.5, 0.38, 1.0))
        for arm, b in self._bare:
            decor.add_gripper(scene, d.xpos[b], tr.tools[i, arm, :3], tr.tools[i, arm, 3:])
        shadow_z = self.support_z + 0.002
        path = tr.absolute[: i + 1, :3]
        decor.add_path(scene, path, 0.0035, ABSOLUTE_RGBA)
        flat = path.copy()
        flat[:, 2] = shadow_z
        decor.add_path(scene, flat, 0.0025, (0.25, 0.15, 0.05, 0.35))
        goal = self._goal if tr.goal is None else tr.goal[i]
        if tr.path is not None:  # the reference path, and its shadow
            decor.add_path(scene, tr.path, 0.002, (0.55, 0.25, 0.75, 0.45))
        decor.add_sphere(scene, goal[:3], 0.026, GOAL_RGBA)
        decor.add_triad(scene, goal[:3], goal[3:], 0.11, 0.0065, alpha=0.35)
        decor.add_geom(scene, geom.mjGEOM_ELLIPSOID, (0.024, 0.024, 0.001),
                       (goal[0], goal[1], shadow_z), None, (0.45, 0.15, 0.6, 0.35))
        ab = tr.absolute[i]
        decor.add_triad(scene, ab[:3], ab[3:], 0.09, 0.0055)
        decor.add_sphere(scene, ab[:3], 0.013, ABSOLUTE_RGBA)
        for k in range(2):
            tool = tr.tools[i, k]
            decor.add_triad(scene, tool[:3], tool[3:], 0.05, 0.0028)
            decor.add_sphere(scene, tool[:3], 0.008, TOOL_RGBA)
        if tr.forces is not None:  # held parts: the hands' forces and the parts' contact
            for k, row in enumerate(tr.forces[i]):
                tip = style.force_arrow(row[:3], row[3:])
                if tip is None:
                    continue
                decor.add_segment(scene, row[:3], tip, 0.004,
                                  CONTACT_RGBA if k == 2 else WRIST_RGBA,
                                  mujoco.mjtGeom.mjGEOM_ARROW)

    def scene_image(self, i: int) -> NDArray[np.uint8]:
        """Frame ``i`` without the text: the 3-D panels and the sky."""
        if not 0 <= i < self.count:
            raise InvalidInputError(f"frame {i} out of range 0..{self.count - 1}")
        self._i = i
        return self.renderer.render([tr.q[i] if tr.qpos is None else tr.qpos[i]
                                     for tr in self.tracks], self._decorate)

    def frame(self, i: int) -> NDArray[np.uint8]:
        """Frame ``i``: the panels with their text, and the legend."""
        pil, draw = annotate(self.scene_image(i))
        for tr, r in zip(self.tracks, self.rects, strict=True):
            draw_panel_text(
                draw, r, tr.variant, tr.title,
                [f"t = {tr.t[i]:4.2f} s",
                 f"|p_a \u2212 p_d| = {1000 * tr.error_p[i]:5.1f} mm",
                 f"\u2220(Q_a, Q_d) = {math.degrees(tr.angle[i]):5.1f}\u00b0"],
                [Gauge(f"\u03b1_p = {tr.alpha_p[i]:.2f}", float(tr.alpha_p[i]), ALPHA_P_RGB),
                 Gauge(f"\u03b1_w = {tr.alpha_w[i]:.2f}", float(tr.alpha_w[i]), ALPHA_W_RGB)])
        row = self.legend_h // len(self.legend_rows)
        for k, items in enumerate(self.legend_rows):
            draw_legend(draw, Rect(0, self.height - self.legend_h + k * row, self.width, row),
                        items, self.note if k == len(self.legend_rows) - 1 else "")
        return np.asarray(pil)

    def tool_pixels(self, i: int) -> Array:
        """Pixel coordinates ``(panels, 2, 2)`` of the two tool points of frame ``i``.

        Column and row in the whole image, projected with the cameras of the last render.
        """
        out = np.empty((len(self.tracks), 2, 2))
        for k, (tr, r) in enumerate(zip(self.tracks, self.rects, strict=True)):
            px = project(self.renderer.gl_cameras[k], tr.tools[i, :, :3], r.w, r.h)
            out[k] = px + np.array([r.x, r.y])
        return out


__all__ = ["LEGEND", "LEGEND_FORCES", "GridVideo"]
