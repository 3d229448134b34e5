"""Offscreen rendering and video of two-arm runs (MuJoCo's renderer, EGL or OSMesa).

* :mod:`dualarm.render.offscreen`: the OpenGL backend, :class:`FrameRenderer` (one view with
  frames drawn as axes) and :func:`render_video`;
* :mod:`dualarm.render.video`: the robot experiment's grid video (:func:`render_grid_video`,
  :func:`render_run_video`), drawn by :mod:`dualarm.render.grid_video` from the panels of
  :mod:`dualarm.render.panels`;
* helpers: :mod:`~dualarm.render.camera` (framing, projection), :mod:`~dualarm.render.overlay`
  (text, gauges, legend), :mod:`~dualarm.render.decor` (triads, paths), :mod:`~dualarm.render.stage`
  (light, sky, table), :mod:`~dualarm.render.grid` (panels in one image),
  :mod:`~dualarm.render.mp4` (atomic H.264 writing).

Rendering reads plants (:mod:`dualarm.robot`) and records; the controller never imports it.
"""

from dualarm.render.offscreen import FrameRenderer, gl_backend, render_video
from dualarm.render.video import render_grid_video, render_run_video

__all__ = ["FrameRenderer", "gl_backend", "render_grid_video", "render_run_video", "render_video"]
