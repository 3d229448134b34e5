"""`dualarm view`: the run folder checks, geometry, replay, plot cursor, the HTTP surface,
the origin rule (only its own page may connect), Ctrl-C, and the page in a real headless
Chromium (the slider moves the robot; a page of another local port cannot read the run)."""

from __future__ import annotations

import http.client
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest

from dualarm.errors import DualArmError

pytest.importorskip("viser", reason="the viewer needs the 'view' extra (viser)")

from dualarm.experiments import robot as rx  # noqa: E402
from dualarm.viewer import RunDataError, load_run_dir  # noqa: E402

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short finished run (two variants) in ``<tmp>/run``; a secret file beside it."""
    base = tmp_path_factory.mktemp("view")
    cfg = rx.parse_experiment({**rx.builtin_experiment().model_dump(), "duration": 0.6,
                               "rate_hz": 100.0, "variants": ["symmetric", "asymmetric"]})
    rx.run_experiment(cfg, base / "run", figure=False)
    (base / "secret.txt").write_text("TOP-SECRET-7f3a9\n")
    return base / "run"


@pytest.fixture(scope="module")
def viewer(run_dir: Path):  # type: ignore[no-untyped-def]
    from dualarm.viewer.app import Viewer

    v = Viewer(load_run_dir(run_dir), port=0)
    yield v
    v.stop()


# ----------------------------------------------------------------------------- the folder


def _copy(run_dir: Path, dst: Path) -> Path:
    shutil.copytree(run_dir, dst)
    return dst


def test_missing_or_damaged_folder_is_one_clear_error(run_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(RunDataError, match="does not exist"):
        load_run_dir(tmp_path / "nope")
    with pytest.raises(RunDataError, match="metrics.json is missing"):
        load_run_dir(tmp_path)
    d = _copy(run_dir, tmp_path / "a")
    (d / "metrics.json").write_text("{not json")
    with pytest.raises(RunDataError, match="damaged"):
        load_run_dir(d)
    d = _copy(run_dir, tmp_path / "b")
    (d / "asymmetric.npz").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(RunDataError, match=r"asymmetric\.npz.*missing or damaged"):
        load_run_dir(d)
    d = _copy(run_dir, tmp_path / "c")
    m = json.loads((d / "metrics.json").read_text())
    m["variants"] = {"../../secret": m["variants"]["symmetric"]}
    (d / "metrics.json").write_text(json.dumps(m))
    with pytest.raises(RunDataError, match="unknown variant '../../secret'"):
        load_run_dir(d)
    assert issubclass(RunDataError, DualArmError) and issubclass(RunDataError, ValueError)


def test_an_npz_linked_from_outside_is_refused(run_dir: Path, tmp_path: Path) -> None:
    d = _copy(run_dir, tmp_path / "d")
    outside = tmp_path / "elsewhere.npz"
    shutil.move(d / "symmetric.npz", outside)
    (d / "symmetric.npz").symlink_to(outside)
    with pytest.raises(RunDataError, match="outside the run folder"):
        load_run_dir(d)


def test_cli_without_a_finished_run_one_line_exit_2(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    from dualarm.cli import main

    (tmp_path / "robot.png").write_bytes(b"")
    with pytest.raises(SystemExit) as e:
        main(["view", str(tmp_path), "--port", "0"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "metrics.json is missing" in err
    assert err.startswith("dualarm: error:")


@pytest.mark.parametrize("host", ["no-such-host.invalid", "10.255.255.254"])
def test_cli_bad_host_one_line_exit_2(run_dir: Path, host: str,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    from dualarm.cli import main

    with pytest.raises(SystemExit) as e:
        main(["view", str(run_dir), "--host", host, "--port", "0"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and host in err and "127.0.0.1" in err


def test_importing_dualarm_does_not_import_viser() -> None:
    code = "import sys, dualarm, dualarm.cli, dualarm.viewer; print('viser' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=os.environ.copy())
    assert out.stdout.strip() == "False"


# ----------------------------------------------------------------------------- the pieces


def test_geometry_matches_the_model() -> None:
    import mujoco

    from dualarm.robot.model import load_model
    from dualarm.viewer.geometry import geom_meshes, planes

    m = load_model("default").model
    meshes = geom_meshes(m)
    assert len(meshes) + len(planes(m)) == m.ngeom  # every non-plane geom is drawn
    caps = [g for g in meshes if g.kind == "capsule"]
    assert caps
    for g in caps:
        r, half = m.geom_size[g.geom_id][:2]
        v = g.vertices.astype(float)
        assert np.max(np.hypot(v[:, 0], v[:, 1])) == pytest.approx(r, rel=1e-5)
        assert np.ptp(v[:, 2]) == pytest.approx(2 * (half + r), rel=1e-5)
        assert g.faces.max() < len(v)
    boxes = [g for g in meshes if g.kind == "box"]
    for g in boxes:
        assert np.ptp(g.vertices, axis=0) == pytest.approx(2 * m.geom_size[g.geom_id], rel=1e-6)
    moving = {g.geom_id for g in meshes if g.moving}
    table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table_top")
    assert table not in moving and len(moving) > 10


def test_mesh_geoms_use_the_model_vertices() -> None:
    from dualarm.robot.model import load_model
    from dualarm.viewer.geometry import geom_meshes

    try:
        m = load_model("panda_pair").model
    except DualArmError as exc:
        pytest.skip(f"panda_pair model not installed: {exc}")
    g = next(g for g in geom_meshes(m) if g.kind == "mesh")
    k = m.geom_dataid[g.geom_id]
    a, n = m.mesh_vertadr[k], m.mesh_vertnum[k]
    np.testing.assert_array_equal(g.vertices, m.mesh_vert[a:a + n].astype(np.float32))


def test_replay_agrees_with_the_package_kinematics(run_dir: Path) -> None:
    from dualarm.frames import absolute_frame
    from dualarm.robot.kinematics import Kinematics
    from dualarm.viewer.replay import replay

    run = load_run_dir(run_dir)
    rec = run.records["asymmetric"]
    rp = replay(run.dm, rec.t, rec.q, [])
    kin = Kinematics(run.dm)
    for k in (0, len(rec.t) // 2, len(rec.t) - 1):
        ks = kin.update(rec.q[k])
        np.testing.assert_allclose(rp.tool_pos[k, 0], ks.p1, atol=1e-12)
        np.testing.assert_allclose(rp.tool_pos[k, 1], ks.p2, atol=1e-12)
        s = np.sign(rp.tool_quat[k, 0] @ ks.q1)
        np.testing.assert_allclose(s * rp.tool_quat[k, 0], ks.q1, atol=1e-9)
        p_a, _ = absolute_frame(ks.p1, ks.q1, ks.p2, ks.q2)
        np.testing.assert_allclose(rp.abs_pos[k], p_a, atol=1e-12)
    np.testing.assert_allclose(rp.abs_pos[0], run.metrics["start"]["p_a"], atol=1e-9)
    assert rp.index(-1.0) == 0 and rp.index(1e9) == len(rec.t) - 1
    assert rp.index(float(rec.t[3])) == 3
    # the robot moved: the hands' path is not a point
    assert np.ptp(rp.tool_pos[:, 0], axis=0).max() > 0.01


def test_plot_cursor_follows_the_time(run_dir: Path) -> None:
    from dualarm.viewer.plot import TimePlot

    run = load_run_dir(run_dir)
    plot = TimePlot(run.records)
    t_end = float(run.records["symmetric"].t[-1])
    a, b = plot.image(0.0), plot.image(t_end)
    assert a.shape == (plot.height, plot.width, 3) and a.dtype == np.uint8
    cols = np.nonzero(np.any(a != b, axis=(0, 2)))[0]
    assert cols.size > 0
    # changes sit at the two cursor columns: near the left and the right edge of the axes
    ax = plot._axes[0].bbox
    assert cols.min() <= ax.x0 + 8 and cols.max() >= ax.x1 - 8
    assert np.array_equal(plot.image(0.0), a)  # the base image is not modified


def _rgb255(color: str) -> tuple[int, int, int]:
    """A colour as RGB 0-255, converted by matplotlib (not by the viewer's own helper)."""
    from matplotlib.colors import to_rgb

    r, g, b = (round(255 * c) for c in to_rgb(color))
    return r, g, b


def test_viewer_colours_are_the_shared_style() -> None:
    from dualarm import style
    from dualarm.errors import InvalidInputError
    from dualarm.experiments.robot.schema import VARIANTS
    from dualarm.viewer.style import GOAL_RGB, hex_rgb, variant_rgb, variant_styles

    for name in VARIANTS:  # every robot variant is a law of dualarm.style, not a fallback
        assert name in style.LAW_STYLES, name
    for name, st in style.LAW_STYLES.items():
        assert variant_rgb(name) == _rgb255(st.color), name
    assert variant_styles(VARIANTS) == {v: style.LAW_STYLES[v] for v in VARIANTS}
    assert len({variant_rgb(v) for v in VARIANTS}) == len(VARIANTS)
    # the goal is no law: none has its colour
    assert GOAL_RGB not in {_rgb255(st.color) for st in style.LAW_STYLES.values()}
    with pytest.raises(InvalidInputError, match="#RRGGBB"):
        hex_rgb("#12345")


def test_page_and_plot_draw_each_variant_in_its_shared_style(viewer) -> None:  # type: ignore[no-untyped-def]
    from matplotlib.colors import to_hex
    from matplotlib.lines import Line2D

    from dualarm import style

    names = viewer._layout_now.names
    assert names == ["symmetric", "asymmetric"]
    want = {v: style.law_style(v) for v in names}
    balls = np.asarray(viewer._abs_ball.batched_colors).reshape(len(names), 3)
    for v, rgb in zip(names, balls, strict=True):
        assert tuple(int(c) for c in rgb) == _rgb255(want[v].color), v
    assert len(viewer._paths) == len(names)
    for v, path in zip(names, viewer._paths, strict=True):
        cols = np.asarray(path.colors).reshape(-1, 3)
        assert {tuple(int(c) for c in row) for row in cols} == {_rgb255(want[v].color)}, v
    assert [lab.text for lab in viewer._labels] == [want[v].label for v in names]
    plot = viewer._plot_for(names)
    for ax in plot._axes:
        got = {ln.get_label(): ln for ln in ax.get_lines()}
        for v in names:
            line = got[want[v].label]
            ref = Line2D([], [], linestyle=want[v].linestyle, lw=line.get_linewidth())
            assert to_hex(line.get_color()) == want[v].color.lower(), v
            assert line.get_linestyle() == ref.get_linestyle(), v
            assert line._unscaled_dash_pattern == ref._unscaled_dash_pattern, v
    assert plot.colours == {v: _rgb255(want[v].color) for v in names}


# ----------------------------------------------------------------------------- the server


def _get(port: int, path: str, headers: tuple[str, ...] = ()) -> tuple[int, bytes]:
    """A raw GET of ``path`` exactly as written (no client-side normalisation)."""
    extra = "".join(f"{h}\r\n" for h in headers)
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n{extra}Connection: close\r\n\r\n"
                  .encode("latin-1"))
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    status = int(head.split()[1]) if head.startswith(b"HTTP/") else 0
    return status, body


TRAVERSALS = [
    "/../secret.txt", "/../../../../etc/passwd", "/%2e%2e/secret.txt", "/%2E%2E/%2E%2E/etc/passwd",
    "/..%2fsecret.txt", "/%2e%2e%2fsecret.txt", "/..%5csecret.txt", "/..\\secret.txt",
    "/%252e%252e/secret.txt", "//etc/passwd", "/./../secret.txt", "/metrics.json",
    "/asymmetric.npz", "/run/metrics.json", "/index.html/../../secret.txt",
    "/%2e%2e/run/metrics.json", "/?path=../secret.txt",
]


def test_no_request_reads_a_file_of_the_machine(viewer, run_dir: Path) -> None:  # type: ignore[no-untyped-def]
    status, body = _get(viewer.port, "/")
    assert status == 200 and b"<html" in body.lower()
    secret = b"TOP-SECRET-7f3a9"
    metrics = (run_dir / "metrics.json").read_bytes()[:200]
    for path in TRAVERSALS:
        status, body = _get(viewer.port, path)
        assert secret not in body, path
        assert b"root:x:" not in body, path
        assert metrics not in body, path
        if path != "/?path=../secret.txt":  # the query is ignored: that is the page itself
            assert status in (400, 403, 404), (path, status)
    # the page cannot make the server open a public share tunnel
    assert viewer.server.request_share_url() is None


def test_origin_rule_accepts_its_own_origins_only() -> None:
    from dualarm.viewer.origin import origin_allowed, own_origins, refusal_line

    assert own_origins(8080) == {"http://127.0.0.1:8080", "http://localhost:8080"}
    for origin in (None, "http://127.0.0.1:8080", "http://localhost:8080",
                   "HTTP://LocalHost:8080"):
        assert origin_allowed(origin, 8080), origin
    for origin in ("http://127.0.0.1:9999", "http://localhost:8081", "http://127.0.0.1",
                   "https://127.0.0.1:8080", "ws://127.0.0.1:8080", "null", "",
                   "http://127.0.0.1:8080/", "http://evil.example:8080",
                   "http://127.0.0.1:8080.evil.example", "http://127.0.0.2:8080",
                   "http://[::1]:8080", "http://0.0.0.0:8080"):
        assert not origin_allowed(origin, 8080), origin
    # the host listened on and the local address a request arrived on are its own too
    assert origin_allowed("http://192.168.1.5:8080", 8080, ("0.0.0.0", "192.168.1.5"))
    assert origin_allowed("http://0.0.0.0:8080", 8080, ("0.0.0.0", "127.0.0.1"))
    assert not origin_allowed("http://192.168.1.6:8080", 8080, ("0.0.0.0", "192.168.1.5"))
    assert origin_allowed("http://[::1]:8080", 8080, ("::1",))
    assert origin_allowed("http://localhost", 80) and origin_allowed("http://localhost:80", 80)
    assert not origin_allowed("http://localhost", 8080)
    line = refusal_line("http://a\nb:1", "a WebSocket connection")
    assert "\n" not in line and line.startswith("dualarm view: refused a WebSocket connection")
    assert refusal_line("http://127.0.0.1:9999") == (
        "dualarm view: refused a connection from origin 'http://127.0.0.1:9999' (HTTP 403)")


def _ws_open(port: int, origin: str | None) -> bytes:
    """Open viser's WebSocket (its own subprotocol) with this ``Origin``; its first message."""
    import viser
    from websockets.sync.client import connect

    with connect(f"ws://127.0.0.1:{port}", origin=origin,  # type: ignore[arg-type]
                 subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
                 open_timeout=10, max_size=None) as ws:
        msg = ws.recv(timeout=10)
    return msg if isinstance(msg, bytes) else msg.encode()


def _refusals(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if "dualarm view: refused" in ln]


def test_a_foreign_origin_is_refused(viewer, capfd: pytest.CaptureFixture[str]) -> None:  # type: ignore[no-untyped-def]
    from websockets.exceptions import InvalidStatus

    port = viewer.port
    before = viewer.origin_guard.refused
    # the viewer's own origins and no Origin at all: the socket opens and the run flows
    for origin in (f"http://127.0.0.1:{port}", f"http://localhost:{port}", None):
        assert len(_ws_open(port, origin)) > 0, origin
    assert viewer.origin_guard.refused == before
    foreign = [f"http://127.0.0.1:{port + 1 if port < 65535 else port - 1}",
               f"http://localhost:{port}.evil.example", "null"]
    for origin in foreign:
        with pytest.raises(InvalidStatus) as e:
            _ws_open(port, origin)
        assert e.value.response.status_code == 403, origin
    # plain HTTP: no Origin as today; the own origin too; any other one 403
    assert _get(port, "/")[0] == 200
    assert _get(port, "/", (f"Origin: http://127.0.0.1:{port}",))[0] == 200
    status, body = _get(port, "/", (f"Origin: {foreign[0]}",))
    assert status == 403 and b"<html" not in body.lower()
    two = (f"Origin: http://127.0.0.1:{port}", f"Origin: {foreign[0]}")
    assert _get(port, "/", two)[0] == 403  # more than one Origin header: refused
    assert viewer.origin_guard.refused == before + len(foreign) + 2
    lines = _refusals(capfd.readouterr().err)
    assert lines == [
        *(f"dualarm view: refused a WebSocket connection from origin {o!r} (HTTP 403)"
          for o in foreign),
        f"dualarm view: refused an HTTP request for '/' from origin {foreign[0]!r} (HTTP 403)",
        f"dualarm view: refused an HTTP request for '/' from origin "
        f"'http://127.0.0.1:{port}, {foreign[0]}' (HTTP 403)"], lines


def test_viewer_refuses_to_start_when_viser_changed(run_dir: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    import websockets.asyncio.server as ws_server

    from dualarm.viewer import ViewerDependencyError, origin
    from dualarm.viewer.app import Viewer

    serve = ws_server.serve
    # as if viser called websockets' serve from another module: the guard is never installed
    monkeypatch.setattr(origin, "VISER_SERVE_CALLER", "viser.somewhere_else")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(origin.ViserHookError, match=r"cannot guard viser .*refusing to serve"):
        Viewer(load_run_dir(run_dir), port=port)
    assert issubclass(origin.ViserHookError, ViewerDependencyError)
    assert ws_server.serve is serve  # the patch is undone
    with pytest.raises(OSError):  # and the unguarded server was stopped
        socket.create_connection(("127.0.0.1", port), timeout=2).close()


def test_show_time_and_views(viewer) -> None:  # type: ignore[no-untyped-def]
    from dualarm.viewer.app import ALL

    t_end = viewer._t_end
    h = viewer._geom_handles[-1]
    viewer.show_time(0.0)
    p0 = np.array(h.batched_positions)
    viewer.show_time(t_end)
    p1 = np.array(h.batched_positions)
    assert p0.shape == (2, 3) and np.abs(p1 - p0).max() > 1e-3
    assert "t = " in viewer._readout.content and "asymmetric" in viewer._readout.content
    viewer._show.value = "asymmetric"
    assert np.array(h.batched_positions).shape == (1, 3)
    viewer._show.value = ALL
    assert np.array(h.batched_positions).shape == (2, 3)
    viewer.show_time(0.0)
    assert float(viewer._slider.value) == 0.0
    # playback advances the time and the slider, and stops at the end without loop
    viewer._loop.value = False
    viewer._playing = True
    deadline = time.monotonic() + 20
    while viewer._playing and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not viewer._playing and viewer._time == pytest.approx(t_end)
    assert float(viewer._slider.value) == pytest.approx(t_end, abs=viewer._step)
    viewer._loop.value = True
    viewer.show_time(0.0)


def test_ctrl_c_stops_the_server(run_dir: Path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "dualarm.cli", "view", str(run_dir), "--port", "0",
         "--host", "127.0.0.2"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    try:
        assert proc.stdout is not None
        line = ""
        deadline = time.monotonic() + 120
        while "http://" not in line and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                break
        assert "http://127.0.0.2:" in line, line
        port = int(line.split("http://127.0.0.2:")[1].split("/")[0])
        conn = http.client.HTTPConnection("127.0.0.2", port, timeout=10)
        conn.request("GET", "/")
        assert conn.getresponse().status == 200
        conn.close()
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=20)
        err = proc.stderr.read() if proc.stderr else ""
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 130
    assert "dualarm: interrupted" in err
    assert "warning: listening on 127.0.0.2" in err


# ----------------------------------------------------------------------------- the browser


def _region(png: bytes) -> np.ndarray:
    import imageio.v3 as iio

    img = iio.imread(io.BytesIO(png))[..., :3].astype(np.int16)
    return img


def _settled(page, clip: dict[str, float], timeout: float = 60.0) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Screenshots of ``clip`` until two in a row agree (the renderer has caught up)."""
    last = None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        page.wait_for_timeout(700)
        img = _region(page.screenshot(clip=clip))
        if last is not None and np.abs(img - last).max() <= 2:
            return img
        last = img
    assert last is not None
    return last


FOREIGN_PAGE = """<!doctype html><html><body>
<pre id="out">{"ws": "pending", "fetch": "pending"}</pre>
<script>
const out = {ws: "pending", messages: 0, fetch: "pending"};
const show = () => { document.getElementById("out").textContent = JSON.stringify(out); };
const ws = new WebSocket("ws://127.0.0.1:PORT", ["viser-vVERSION"]);
ws.binaryType = "arraybuffer";
ws.onopen = () => { out.ws = "open"; show(); };
ws.onmessage = () => { out.messages += 1; show(); };
ws.onclose = (e) => { out.ws = (out.ws === "open" ? "open, closed " : "closed ") + e.code;
                      show(); };
fetch("http://127.0.0.1:PORT/").then((r) => r.text()).then(
  (t) => { out.fetch = "read " + t.length + " bytes"; show(); },
  (e) => { out.fetch = "failed: " + e.name; show(); });
</script></body></html>
"""
"""A page of another local port: opens the viewer's socket and fetches its page."""


@pytest.fixture()
def foreign_site(tmp_path: Path, viewer) -> Iterator[str]:  # type: ignore[no-untyped-def]
    """``http://127.0.0.1:<other port>/`` serving :data:`FOREIGN_PAGE` (http.server)."""
    import viser

    site = tmp_path / "site"
    site.mkdir()
    (site / "index.html").write_text(FOREIGN_PAGE.replace("PORT", str(viewer.port))
                                     .replace("VERSION", viser.__version__))

    class Quiet(SimpleHTTPRequestHandler):
        def log_message(self, *args: object) -> None:
            pass

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), partial(Quiet, directory=str(site)))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}/"
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join(timeout=5)


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium: install Debian's chromium "
                    "(apt-get install chromium) to run the browser test")
def test_page_in_headless_chromium(viewer, tmp_path: Path, foreign_site: str,  # type: ignore[no-untyped-def]
                                   capfd: pytest.CaptureFixture[str]) -> None:
    pw = pytest.importorskip("playwright.sync_api", reason="needs playwright (test extra)")
    external: list[str] = []
    local = (f"http://127.0.0.1:{viewer.port}", f"ws://127.0.0.1:{viewer.port}", "data:",
             "blob:", "about:")
    with pw.sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            tempfile.mkdtemp(dir=tmp_path), executable_path=CHROMIUM, args=FLAGS,
            headless=True, viewport={"width": 1280, "height": 800})
        try:
            page = ctx.new_page()
            page.on("request", lambda r: None if r.url.startswith(local)
                    else external.append(r.url))
            page.goto(viewer.url)
            page.wait_for_selector("canvas", timeout=60_000)
            page.get_by_role("slider").first.wait_for(timeout=60_000)
            deadline = time.monotonic() + 60
            while not viewer.server.get_clients() and time.monotonic() < deadline:
                page.wait_for_timeout(200)
            assert viewer.server.get_clients(), "the page never connected to the server"

            # a page of another local port, in the same browser, cannot read the run
            clients = set(viewer.server.get_clients())
            refused = viewer.origin_guard.refused
            other = ctx.new_page()
            other.goto(foreign_site)
            other.wait_for_function("() => { const o = JSON.parse(document.getElementById("
                                    "'out').textContent); return o.ws !== 'pending' "
                                    "&& o.fetch !== 'pending' }", timeout=30_000)
            other.wait_for_timeout(500)  # had the socket opened, the run's messages came now
            got = json.loads(other.inner_text("#out"))
            other.close()
            assert got["ws"].startswith("closed") and got["messages"] == 0, got
            assert got["fetch"].startswith("failed"), got
            assert set(viewer.server.get_clients()) == clients  # it never became a client
            assert viewer.origin_guard.refused == refused + 2  # the socket and the fetch
            lines = _refusals(capfd.readouterr().err)
            foreign = foreign_site.rstrip("/")
            assert sorted(lines) == [  # one line each, in either order
                f"dualarm view: refused a WebSocket connection from origin '{foreign}' "
                "(HTTP 403)",
                f"dualarm view: refused an HTTP request for '/' from origin '{foreign}' "
                "(HTTP 403)"], lines
            clip = {"x": 0, "y": 180, "width": 820, "height": 600}  # the 3-D view
            before = _settled(page, clip)
            assert before.std() > 5  # not a blank canvas

            # the robot is drawn: hiding its geoms changes the picture
            for h in viewer._geom_handles:
                h.visible = False
            hidden = _settled(page, clip)
            for h in viewer._geom_handles:
                h.visible = True
            shown = _settled(page, clip)
            assert np.mean(np.abs(shown - hidden).max(axis=2) > 30) > 0.005

            # move the slider in the page: the server gets the time, the robot moves
            slider = page.get_by_role("slider").first
            slider.focus()
            page.keyboard.press("End")
            deadline = time.monotonic() + 30
            while viewer._time < viewer._t_end - 1e-9 and time.monotonic() < deadline:
                page.wait_for_timeout(200)
            assert viewer._time == pytest.approx(viewer._t_end)
            after = _settled(page, clip)
            changed = np.abs(after - shown).max(axis=2) > 30
            assert changed.mean() > 0.005, changed.mean()  # measured 0.02; frames alone < 0.001
            page.screenshot(path=str(tmp_path / "viewer.png"))
        finally:
            ctx.close()
    assert external == [], external


def test_held_parts_are_shown_with_their_force_arrows(tmp_path: Path) -> None:
    from dualarm.viewer.app import Viewer

    cfg = rx.parse_experiment({**rx.load_experiment(
        Path(__file__).resolve().parents[1] / "examples" / "robot_carry_box.toml").model_dump(),
        "duration": 1.2, "variants": ["symmetric"]})
    rx.run_experiment(cfg, tmp_path / "box", figure=False)
    v = Viewer(load_run_dir(tmp_path / "box"), port=0)
    try:
        names = [g.name for g in v._meshes]
        assert "box_body" in names  # the part is drawn
        h = v._geom_handles[names.index("box_body")]
        v.show_time(0.0)
        p0 = np.array(h.batched_positions)
        v.show_time(v._t_end)
        p1 = np.array(h.batched_positions)
        assert np.abs(p1 - p0).max() > 1e-3  # and it moves with the hands
        assert v._forces is not None  # the two hands' forces on the box (its weight)
        seg = np.asarray(v._forces.points)
        assert seg.shape == (2, 2, 3)
        lengths = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
        assert np.allclose(lengths, 0.01 * 4.9, rtol=0.1)  # 0.01 m/N x half the weight
    finally:
        v.stop()
