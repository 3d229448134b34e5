"""The browser viewer of a finished robot run: a viser server and its page.

:class:`Viewer` serves one run (:func:`~dualarm.viewer.data.load_run_dir`) on
``http://HOST:PORT``. The page (viser's own client, served from the installed ``viser``
package: nothing is fetched from elsewhere) shows:

* the robot of every variant, side by side in a grid on one floor (same time everywhere),
  or one variant alone (the ``show`` menu); the meshes of the model when it has them, else
  its capsules, cylinders and boxes (:mod:`~dualarm.viewer.geometry`), posed by
  ``mj_kinematics`` from the recorded ``q`` (:mod:`~dualarm.viewer.replay`);
* per variant: the two tool frames (short thin triads), the CTS absolute frame (long
  triad on a ball of the variant's colour), its path over the whole run (a line of that
  colour), its label above it (colour and label of :mod:`dualarm.style`, as in every
  figure) and the goal (a long thin triad in a translucent yellow ball); x red, y green,
  z blue;
* a time slider, a play/pause button, the playback speed and a loop switch;
* the shown variants' ``alpha_p``, ``alpha_w``, ``|e_p|`` and orientation error against
  time, with a cursor at the slider's time (:mod:`~dualarm.viewer.plot`), and their values
  at that time.

Security: viser's HTTP handler serves only the files of its built client (URL segments
``..`` are refused); the run's data reach the page only as the scene and plot messages
this module sends over the WebSocket. No file of the run folder is served by URL. A
request (WebSocket or HTTP) whose ``Origin`` is not the viewer's own address is refused
with HTTP 403 (:mod:`~dualarm.viewer.origin`), so another page open in the same browser
cannot connect and read the run.
"""

from __future__ import annotations

import contextlib
import io
import math
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from dualarm.style import force_arrow
from dualarm.viewer import origin
from dualarm.viewer.data import RunData
from dualarm.viewer.geometry import GeomMesh, geom_meshes
from dualarm.viewer.plot import TimePlot
from dualarm.viewer.replay import Replay, replay
from dualarm.viewer.style import (
    BRAND_RGB,
    CONTACT_FORCE_RGB,
    GOAL_RGB,
    WRIST_FORCE_RGB,
    hex_rgb,
    variant_styles,
)

ALL = "all, side by side"
"""Entry of the ``show`` menu that puts every variant side by side."""
SPEEDS = ("0.25x", "0.5x", "1x", "2x")
"""Playback speeds offered (simulated seconds per wall-clock second)."""
_FRAME_PERIOD = 1.0 / 20.0
"""Wall-clock period (s) of the playback thread."""
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
"""Local hosts: listening on anything else exposes the run to the network."""


@dataclass(frozen=True)
class _Layout:
    names: list[str]
    offsets: np.ndarray  # (k, 3) m, world frame
    centre: np.ndarray  # (3,) of the whole grid
    size: float  # m, the grid's larger horizontal extent


def _rgb(c: tuple[int, int, int]) -> tuple[int, int, int]:
    return (int(c[0]), int(c[1]), int(c[2]))


def check_host(host: str) -> None:
    """Raise :class:`~dualarm.errors.InvalidInputError` unless this machine can listen on ``host``.

    (viser would otherwise try 1000 ports on an address it cannot bind, then wait forever.)
    """
    from dualarm.errors import InvalidInputError

    try:
        infos = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise InvalidInputError(f"--host {host!r} is not a known host name or address ({exc}); "
                                "give an address of this machine, e.g. 127.0.0.1") from None
    family, _, _, _, addr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        try:
            s.bind(addr[:2] if family == socket.AF_INET else addr)
        except OSError as exc:
            raise InvalidInputError(f"cannot listen on --host {host!r} ({exc.strerror}); give "
                                    "an address of this machine, e.g. 127.0.0.1") from None


def _no_share(*args: object, **kwargs: object) -> None:
    """Refuse a share-URL request (a public tunnel through an external service)."""
    return None


class Viewer:
    """A running viewer of ``run`` (call :meth:`stop`, or use as a context manager).

    Args:
        run: the run (:func:`~dualarm.viewer.data.load_run_dir`).
        host: interface to listen on (``127.0.0.1``: this machine only).
        port: TCP port; if it is taken the next free one is used (see :attr:`port`), ``0``
            lets the system choose.

    """

    def __init__(self, run: RunData, host: str = "127.0.0.1", port: int = 8080) -> None:
        import viser

        check_host(host)
        self.run = run
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._playing = False
        self._syncing = False
        self._static_stale = True  # static geoms (table, bases) need placing
        self._time = 0.0
        dm = run.dm
        self._meshes: list[GeomMesh] = geom_meshes(dm.model)
        gids = [g.geom_id for g in self._meshes]
        self._replays: dict[str, Replay] = {
            v: replay(dm, np.asarray(r.t), np.asarray(r.q), gids, r.qpos)
            for v, r in run.records.items()}
        self._records: dict[str, Any] = dict(run.records)
        self._t_end = float(max(r.t[-1] for r in run.records.values()))
        rate = float(run.cfg.rate_hz)
        ticks = max(len(r.t) for r in run.records.values())
        self._step = math.ceil(ticks / 2000) / rate  # a whole number of ticks, <= 2000 stops
        self._extent = self._model_extent()
        self._plots: dict[str, TimePlot] = {}
        #: variant -> its colour, dash and label (dualarm.style), fixed for the whole run.
        self.styles = variant_styles(run.variants)
        #: variant -> its colour as RGB 0-255 (balls, paths, plot cursor).
        self.colours = {v: hex_rgb(st.color) for v, st in self.styles.items()}

        # Only the viewer's own page may connect (dualarm.viewer.origin): requests from
        # another web origin get HTTP 403 and one line on stderr.
        with (origin.guard_viser(host) as guard,
              contextlib.redirect_stdout(io.StringIO())):  # viser's banner: we print our own
            server = viser.ViserServer(host=host, port=port, verbose=False)
        try:
            guard.check()
        except origin.ViserHookError:
            with contextlib.redirect_stdout(io.StringIO()):
                server.stop()
            raise
        #: the origin rule's guard (its ``refused`` counts the refused requests).
        self.origin_guard = guard
        # A page could ask the server to open a public share tunnel (an external service):
        # never, whatever a client sends.
        server.request_share_url = _no_share  # type: ignore[method-assign]
        self.server = server
        self.host = host
        self.port = int(server.get_port())
        try:
            self._build_page()
        except BaseException:
            server.stop()
            raise
        self._thread = threading.Thread(target=self._play_loop, name="dualarm-view-play",
                                        daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ public

    @property
    def url(self) -> str:
        """The page's address."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def stop(self) -> None:
        """Stop playback and the server (idempotent; returns within about a second)."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=2.0)
        with contextlib.redirect_stdout(io.StringIO()):  # "(viser) Server stopped"
            self.server.stop()

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def show_time(self, t: float) -> None:
        """Pose every shown robot, frame and cursor at time ``t`` (s); move the slider there."""
        with self._lock:
            self._time = min(max(float(t), 0.0), self._t_end)
            self._update()
            snapped = self._snap(self._time)
            if not self._syncing and snapped != float(self._slider.value):
                self._syncing = True
                try:
                    self._slider.value = snapped  # type: ignore[misc]
                finally:
                    self._syncing = False

    # ------------------------------------------------------------------ layout

    def _model_extent(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounding box (m, world) of the drawn geoms' vertices.

        At the first variant's first and last tick; 0.2 % / 99.8 % quantiles, so that a
        stray vertex does not count.
        """
        from dualarm.rotations import quat_rotate

        rp = next(iter(self._replays.values()))
        pts = []
        for j, g in enumerate(self._meshes):
            v = g.vertices[:: max(1, len(g.vertices) // 500)].astype(np.float64)
            for k in (0, len(rp.t) - 1):
                pts.append(rp.geom_pos[k, j] + np.asarray(quat_rotate(rp.geom_quat[k, j], v)))
        if not pts:
            return np.array([-0.5, -0.5, 0.0]), np.array([0.5, 0.5, 1.0])
        allp = np.concatenate(pts)
        lo = np.quantile(allp, 0.002, axis=0)
        hi = np.quantile(allp, 0.998, axis=0)
        lo[2] = min(lo[2], 0.0)
        return lo, hi

    def _layout(self, names: list[str]) -> _Layout:
        lo, hi = self._extent
        span = hi - lo
        ncol = min(len(names), math.ceil(math.sqrt(len(names))))
        dx, dy = span[0] + 0.4, span[1] + 0.4
        offsets = np.zeros((len(names), 3))
        for i in range(len(names)):
            r, c = divmod(i, ncol)
            offsets[i] = (-r * dx, (c - (ncol - 1) / 2.0) * dy, 0.0)
        mid = (lo + hi) / 2.0
        centre = mid + offsets.mean(axis=0)
        nrow = (len(names) + ncol - 1) // ncol
        size = float(max(ncol * dy, nrow * dx))
        return _Layout(names, offsets, centre, size)

    # ------------------------------------------------------------------ page

    def _build_page(self) -> None:
        server = self.server
        run = self.run
        cfg = run.cfg
        server.scene.set_up_direction("+z")
        server.gui.configure_theme(control_width="large", show_logo=False,
                                   show_share_button=False, dark_mode=False,
                                   brand_color=BRAND_RGB)
        self._add_lights()
        self._layout_now = self._layout(run.variants)
        self._add_floor()
        self._add_robots()
        self._add_frames()

        gui = server.gui
        m = run.metrics
        gui.add_markdown(
            f"**{m.get('experiment', cfg.name)}** · model `{m.get('model', cfg.model.name)}` · "
            f"{cfg.mode} · {cfg.duration:g} s at {cfg.rate_hz:g} Hz")
        self._show = gui.add_dropdown("show", (ALL, *run.variants), initial_value=ALL)
        self._slider = gui.add_slider("time (s)", min=0.0,
                                      max=round(max(self._t_end, self._step), 6),
                                      step=self._step, initial_value=0.0)
        self._play = gui.add_button("play", icon=None)
        self._speed = gui.add_dropdown("speed", SPEEDS, initial_value="1x")
        self._loop = gui.add_checkbox("loop", initial_value=True)
        self._readout = gui.add_markdown("")
        self._plot_image = gui.add_image(self._plot_for(run.variants).image(0.0),
                                         label="alpha and errors (cursor: slider time)",
                                         format="png")
        with gui.add_folder("what is drawn", expand_by_default=False):
            gui.add_markdown(
                "Axes: x red, y green, z blue.  \n"
                "Short thin triads: the tool frames of arm 1 and arm 2.  \n"
                "Long triad on a coloured ball: the CTS absolute frame (the variant's colour); "
                "the line of that colour: its path over the run.  \n"
                "Long thin triad in a yellow ball: the goal.")

        @self._slider.on_update
        def _(_: Any) -> None:
            if not self._syncing:
                self.show_time(float(self._slider.value))

        @self._show.on_update
        def _(_: Any) -> None:
            with self._lock:
                names = run.variants if self._show.value == ALL else [str(self._show.value)]
                self._layout_now = self._layout(names)
                self._relayout()
                self._plot_image.image = self._plot_for(names).image(self._time)
                self._update()
            self._aim_cameras()

        @self._play.on_click
        def _(_: Any) -> None:
            with self._lock:
                self._playing = not self._playing
                if self._playing and self._time >= self._t_end - 1e-12:
                    self._time = 0.0
                self._play.label = "pause" if self._playing else "play"

        self._relayout()
        self._aim_cameras(initial=True)
        self._update()

    def _add_lights(self) -> None:
        """Soft studio reflections, one key light from the front-left above (shadows), fill."""
        scene = self.server.scene
        scene.configure_default_lights(enabled=False)
        scene.configure_environment_map("studio", environment_intensity=0.3)
        scene.add_light_directional("/lights/key", intensity=0.9, cast_shadow=True,
                                    position=(3.0, -2.0, 5.0))
        scene.add_light_ambient("/lights/fill", intensity=0.25)

    def _plot_for(self, names: list[str]) -> TimePlot:
        key = "\x00".join(names)
        if key not in self._plots:
            self._plots[key] = TimePlot({v: self._records[v] for v in names},
                                        {v: self.styles[v] for v in names})
        return self._plots[key]

    def _add_floor(self) -> None:
        size = self._layout(self.run.variants).size + 1.5
        c = self._layout(self.run.variants).centre
        self.server.scene.add_grid(
            "/floor", width=size, height=size, plane="xy", cell_size=0.1, section_size=0.5,
            cell_color=(215, 215, 220), section_color=(170, 170, 180), plane_color=(242, 242, 245),
            plane_opacity=1.0, shadow_opacity=0.2, position=(float(c[0]), float(c[1]), 0.0))

    def _add_robots(self) -> None:
        scene = self.server.scene
        self._geom_handles = []
        one = np.zeros((1, 3))
        for g in self._meshes:
            h = scene.add_batched_meshes_simple(
                f"/robot/{g.geom_id}_{g.name}", g.vertices, g.faces,
                batched_wxyzs=np.array([[1.0, 0.0, 0.0, 0.0]]), batched_positions=one,
                batched_colors=_rgb(g.rgb), opacity=g.opacity if g.opacity < 1 else None,
                flat_shading=False)
            self._geom_handles.append(h)

    def _add_frames(self) -> None:
        scene = self.server.scene
        unit = np.array([[1.0, 0.0, 0.0, 0.0]])
        z = np.zeros((1, 3))
        self._tools = scene.add_batched_axes("/frames/tools", unit, z, axes_length=0.06,
                                             axes_radius=0.003)
        self._absolute = scene.add_batched_axes("/frames/absolute", unit, z,
                                                axes_length=0.13, axes_radius=0.006)
        import trimesh.creation as tc

        ball = tc.icosphere(subdivisions=2, radius=1.0)
        bv = np.asarray(ball.vertices, dtype=np.float32)
        bf = np.asarray(ball.faces, dtype=np.uint32)
        self._abs_ball = scene.add_batched_meshes_simple(
            "/frames/absolute_ball", bv * 0.016, bf, batched_wxyzs=unit, batched_positions=z,
            batched_colors=(0, 0, 0))
        self._goal_axes = scene.add_batched_axes("/frames/goal", unit, z, axes_length=0.16,
                                                 axes_radius=0.0025)
        self._goal_ball = scene.add_batched_meshes_simple(
            "/frames/goal_ball", bv * 0.03, bf, batched_wxyzs=unit, batched_positions=z,
            batched_colors=GOAL_RGB, opacity=0.7, cast_shadow=False)
        self._paths: list[Any] = []
        self._labels: list[Any] = []
        self._forces: Any = None

    def _relayout(self) -> None:
        """Instances, paths and labels for the variants now shown."""
        lay = self._layout_now
        self._static_stale = True
        scene = self.server.scene
        for h in self._paths + self._labels:
            h.remove()
        self._paths, self._labels = [], []
        k = len(lay.names)
        p_d, q_d = self.run.goal
        with self.server.atomic():
            self._goal_axes.batched_positions = p_d[None, :] + lay.offsets
            self._goal_axes.batched_wxyzs = np.repeat(q_d[None, :], k, axis=0)
            self._goal_ball.batched_positions = p_d[None, :] + lay.offsets
            self._goal_ball.batched_wxyzs = np.repeat(np.array([[1.0, 0, 0, 0]]), k, axis=0)
            self._abs_ball.batched_colors = np.array([self.colours[v] for v in lay.names],
                                                     dtype=np.uint8)
            lo, hi = self._extent
            for i, v in enumerate(lay.names):
                rp = self._replays[v]
                goal_path = self.run.records[v].p_d
                if goal_path is not None and len(goal_path) >= 2:  # the reference path
                    gpts = goal_path[:: max(1, len(goal_path) // 400)] + lay.offsets[i]
                    self._paths.append(scene.add_line_segments(
                        f"/paths/{v}_goal", np.stack([gpts[:-1], gpts[1:]], axis=1).astype(
                            np.float32), colors=GOAL_RGB, thickness=0.003))
                pts = rp.abs_pos[:: max(1, len(rp.t) // 400)] + lay.offsets[i]
                if len(pts) >= 2:
                    seg = np.stack([pts[:-1], pts[1:]], axis=1)
                    self._paths.append(scene.add_line_segments(
                        f"/paths/{v}", seg.astype(np.float32), colors=self.colours[v],
                        thickness=0.005))
                top = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] + 0.12])
                self._labels.append(scene.add_label(
                    f"/labels/{v}", self.styles[v].label,
                    position=np.asarray(top + lay.offsets[i], dtype=np.float64),
                    font_screen_scale=1.3, anchor="bottom-center"))

    def _aim_cameras(self, initial: bool = False) -> None:
        lay = self._layout_now
        lo, hi = self._extent
        c = lay.centre.copy()
        c[2] = 0.55 * (lo[2] + hi[2])
        d = 0.65 * lay.size + 0.6
        c = c + 0.2 * d * np.array([0.31, 0.95, 0.0])  # the panel covers the right side
        pos = c + d * np.array([0.92, -0.3, 0.5])
        if initial:
            self.server.initial_camera.position = pos
            self.server.initial_camera.look_at = c
            self.server.initial_camera.up = (0.0, 0.0, 1.0)
            return
        for client in self.server.get_clients().values():
            with client.atomic():
                client.camera.position = pos
                client.camera.look_at = c

    # ------------------------------------------------------------------ updates

    def _update(self) -> None:
        lay = self._layout_now
        t = self._time
        ks = [self._replays[v].index(t) for v in lay.names]
        pairs = [(self._replays[v], k) for v, k in zip(lay.names, ks, strict=True)]
        off = lay.offsets
        with self.server.atomic():
            for j, h in enumerate(self._geom_handles):
                if not (self._meshes[j].moving or self._static_stale):
                    continue
                h.batched_positions = np.stack([rp.geom_pos[k, j] for rp, k in pairs]) + off
                h.batched_wxyzs = np.stack([rp.geom_quat[k, j] for rp, k in pairs])
            self._tools.batched_positions = np.concatenate(
                [rp.tool_pos[k] + off[i] for i, (rp, k) in enumerate(pairs)])
            self._tools.batched_wxyzs = np.concatenate([rp.tool_quat[k] for rp, k in pairs])
            apos = np.stack([rp.abs_pos[k] for rp, k in pairs]) + off
            aquat = np.stack([rp.abs_quat[k] for rp, k in pairs])
            self._absolute.batched_positions = apos
            self._absolute.batched_wxyzs = aquat
            self._abs_ball.batched_positions = apos
            self._abs_ball.batched_wxyzs = np.repeat(np.array([[1.0, 0, 0, 0]]), len(ks), 0)
            moving = [self.run.records[v] for v in lay.names]
            if all(r.p_d is not None and r.q_d is not None for r in moving):
                # a moving goal: each panel's goal where it was at this tick
                gp = np.stack([r.p_d[min(k, len(r.t) - 1)]  # type: ignore[index]
                               for r, k in zip(moving, ks, strict=True)]) + off
                gq = np.stack([r.q_d[min(k, len(r.t) - 1)]  # type: ignore[index]
                               for r, k in zip(moving, ks, strict=True)])
                self._goal_axes.batched_positions = gp
                self._goal_axes.batched_wxyzs = gq
                self._goal_ball.batched_positions = gp
            self._draw_forces(ks, off)
            self._plot_image.image = self._plot_for(lay.names).image(t)
            self._readout.content = self._readout_text(t)
        self._static_stale = False

    def _draw_forces(self, ks: list[int], off: np.ndarray) -> None:
        """Held parts: each hand's force on its part and the parts' contact, as arrows."""
        segs: list[np.ndarray] = []
        cols: list[tuple[int, int, int]] = []
        for i, (v, k) in enumerate(zip(self._layout_now.names, ks, strict=True)):
            r = self.run.records[v]
            if r.wrench is None:
                continue
            kk = min(k, len(r.t) - 1)
            rows = [(self._replays[v].tool_pos[k, arm], r.wrench[kk, arm, :3], WRIST_FORCE_RGB)
                    for arm in range(2)]
            if r.contact_point is not None and r.contact is not None and r.contact[kk, 0] > 0:
                rows.append((r.contact_point[kk, :3], r.contact_point[kk, 3:],
                             CONTACT_FORCE_RGB))
            for p, f, col in rows:
                tip = force_arrow(p, f)
                if tip is None:
                    continue
                segs.append(np.stack([np.asarray(p) + off[i], tip + off[i]]))
                cols.append(col)
        if self._forces is not None:
            self._forces.remove()
            self._forces = None
        if segs:
            colours = np.repeat(np.asarray(cols, dtype=np.uint8)[:, None, :], 2, axis=1)
            self._forces = self.server.scene.add_line_segments(
                "/forces", np.asarray(segs, dtype=np.float32), colours, thickness=0.006)

    def _snap(self, t: float) -> float:
        return round(round(t / self._step) * self._step, 9)

    def _readout_text(self, t: float) -> str:
        rows = ["| variant | α_p | α_w | \\|e_p\\| (m) | angle (rad) |",
                "|:--|--:|--:|--:|--:|"]
        for v in self._layout_now.names:
            r = self._records[v]
            k = self._replays[v].index(t)
            rows.append(f"| {v} | {r.alpha_p[k]:.3f} | {r.alpha_w[k]:.3f} | "
                        f"{r.error_p[k]:.4f} | {r.angle[k]:.4f} |")
        return f"t = {t:.3f} s\n\n" + "\n".join(rows)

    def _play_loop(self) -> None:
        last = time.perf_counter()
        while not self._stop.wait(_FRAME_PERIOD):
            now = time.perf_counter()
            dt, last = now - last, now
            if not self._playing:
                continue
            speed = float(str(self._speed.value).rstrip("x"))
            with self._lock:
                t = self._time + speed * dt
                at_end = t > self._t_end + 1e-9
                if at_end:
                    t = 0.0 if bool(self._loop.value) else self._t_end
                self.show_time(t)
                if at_end and not bool(self._loop.value):
                    self._playing = False
                    self._play.label = "play"


def serve(directory: str, host: str = "127.0.0.1", port: int = 8080) -> Viewer:
    """Load the run in ``directory`` and start a :class:`Viewer` of it."""
    from dualarm.viewer.data import load_run_dir

    return Viewer(load_run_dir(directory), host=host, port=port)


__all__ = ["ALL", "LOCAL_HOSTS", "SPEEDS", "Viewer", "check_host", "serve"]
