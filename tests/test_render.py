"""Offscreen rendering: backend choice, frames, atomic MP4 writing that decodes."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dualarm.errors import InvalidInputError, ModelError, RenderError
from dualarm.render import offscreen as rr
from dualarm.robot import load_default
from tests.test_robot_model import load_or_skip


def _trajectory(t: int = 12) -> np.ndarray:
    dm = load_default()
    s = np.sin(np.linspace(0.0, np.pi, t))[:, None]
    return np.clip(dm.q_home + 0.4 * s, dm.q_min, dm.q_max)


def test_video_is_written_atomically_and_decodes(backend: str, tmp_path: Path) -> None:
    import imageio.v2 as imageio

    dm = load_default()
    qs = _trajectory(12)
    qs_before = qs.copy()
    out = tmp_path / "motion.mp4"
    n = rr.render_video(dm, qs, out, fps=24, width=320, height=240)
    assert n == 12
    np.testing.assert_array_equal(qs, qs_before)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["motion.mp4"]  # no temp file left
    reader = imageio.get_reader(out)
    frames = [f for f in reader]
    meta = reader.get_meta_data()
    reader.close()
    assert len(frames) == 12
    assert frames[0].shape == (240, 320, 3)
    assert abs(meta["fps"] - 24) < 1e-6
    assert frames[0].std() > 5  # not a blank image


def test_failed_render_leaves_old_file_untouched(backend: str, tmp_path: Path) -> None:
    dm = load_default()
    out = tmp_path / "keep.mp4"
    out.write_bytes(b"old")

    def boom(t: int, q: np.ndarray) -> np.ndarray:
        if t == 3:
            raise RuntimeError("boom")
        return np.zeros((0, 7))

    with pytest.raises(RenderError, match="boom"):
        rr.render_video(dm, _trajectory(6), out, width=160, height=128, frames_to_draw=boom)
    assert out.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.mp4"]


def test_video_frees_the_renderer_also_on_failure(
    backend: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    dm = load_default()
    closed: list[bool] = []
    close = rr.FrameRenderer.close

    def counting_close(self: rr.FrameRenderer) -> None:
        closed.append(self._ctx is not None)  # True: this call frees the context
        close(self)

    monkeypatch.setattr(rr.FrameRenderer, "close", counting_close)

    def boom(t: int, q: np.ndarray) -> np.ndarray:
        if t == 2:
            raise RuntimeError("boom")
        return np.zeros((0, 7))

    with pytest.raises(RenderError, match="boom"):
        rr.render_video(dm, _trajectory(4), tmp_path / "a.mp4", width=64, height=48,
                        frames_to_draw=boom)
    assert closed == [True]
    assert rr.render_video(dm, _trajectory(3), tmp_path / "b.mp4", width=64, height=48) == 3
    assert closed == [True, True]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.mp4"]


def test_frames_are_drawn(backend: str) -> None:
    dm = load_default()
    with rr.FrameRenderer(dm, 320, 240) as fr:
        plain = fr.render(dm.q_home, frames=np.zeros((0, 7)))
        default = fr.render(dm.q_home)
        # a big frame in the middle of the workspace
        user = fr.render(dm.q_home, frames=[[0.45, 0.0, 0.5, 1, 0, 0, 0]], axis_length=0.3)
    assert plain.shape == (240, 320, 3) and plain.dtype == np.uint8
    diff_default = np.abs(default.astype(int) - plain).sum(axis=2) > 30
    diff_user = np.abs(user.astype(int) - plain).sum(axis=2) > 30
    assert diff_default.sum() > 50
    assert diff_user.sum() > 200
    # the user frame's x axis is drawn red: some changed pixels are strongly red
    changed = user[diff_user].astype(int)
    assert np.any((changed[:, 0] > 150) & (changed[:, 1] < 80) & (changed[:, 2] < 80))


def test_frames_array_per_video_frame(backend: str, tmp_path: Path) -> None:
    dm = load_default()
    qs = _trajectory(5)
    frames = np.zeros((5, 2, 7))
    frames[:, :, 3] = 1.0
    frames[:, 1, :3] = [0.4, 0.0, 0.4]
    assert rr.render_video(dm, qs, tmp_path / "a.mp4", width=160, height=128,
                           frames_to_draw=frames) == 5
    with pytest.raises(InvalidInputError, match="frames_to_draw"):
        rr.render_video(dm, qs, tmp_path / "b.mp4", frames_to_draw=frames[:4])


def test_bad_inputs(backend: str, tmp_path: Path) -> None:
    dm = load_default()
    with pytest.raises(InvalidInputError, match="shape"):
        rr.render_video(dm, np.zeros((3, 5)), tmp_path / "x.mp4")
    with pytest.raises(InvalidInputError, match="fps"):
        rr.render_video(dm, _trajectory(2), tmp_path / "x.mp4", fps=0)
    with pytest.raises(ModelError, match="overview"):
        rr.FrameRenderer(dm, 64, 64, camera="nope")
    with pytest.raises(RenderError, match="does not exist"):
        rr.render_video(dm, _trajectory(2), tmp_path / "no" / "x.mp4")
    assert not list(tmp_path.iterdir())


def _renderers(dm):  # type: ignore[no-untyped-def]
    from dualarm.render.camera import CameraView
    from dualarm.render.grid import GridRenderer
    from dualarm.render.overlay import Rect

    view = CameraView((0.4, 0.0, 0.4), 2.0, 90.0, -20.0)
    return [
        (lambda: rr.FrameRenderer(dm, 96, 64), lambda r: r.render(dm.q_home)),
        (lambda: GridRenderer(dm, 96, 64, [Rect(0, 0, 48, 64), Rect(48, 0, 48, 64)], view,
                              shadows=False),
         lambda r: r.render([dm.q_home, dm.q_home])),
    ]


def test_renderers_free_their_gl_context_once(backend: str) -> None:
    """FrameRenderer and GridRenderer share one lifecycle (OffscreenSurface)."""
    dm = load_default()
    for make, render in _renderers(dm):
        with make() as r:
            assert isinstance(r, rr.OffscreenSurface)
            img = render(r)
            assert img.shape == (64, 96, 3) and img.std() > 5
        assert r._con is None and r._ctx is None  # freed on leaving the block
        r.close()  # idempotent
        with pytest.raises(RenderError, match=f"this {type(r).__name__} is closed"):
            render(r)


def test_gl_context_is_freed_if_the_render_context_fails(
    backend: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    dm = load_default()
    freed: list[int] = []

    class FakeContext:
        def make_current(self) -> None:
            pass

        def free(self) -> None:
            freed.append(1)

    def no_context(*args: object) -> None:
        raise RuntimeError("no MjrContext")

    monkeypatch.setattr(rr, "_gl_context", lambda w, h: FakeContext())
    monkeypatch.setattr(rr.mujoco, "MjrContext", no_context)
    for make, _ in _renderers(dm):
        with pytest.raises(RuntimeError, match="no MjrContext"):
            make()
    assert freed == [1, 1]


@pytest.mark.parametrize("name", ["panda_pair", "yumi"])
def test_optional_models_render(backend: str, name: str) -> None:
    dm = load_or_skip(name)
    with rr.FrameRenderer(dm, 160, 128) as fr:
        img = fr.render(dm.q_home)
    assert img.shape == (128, 160, 3) and img.std() > 5


def test_no_backend_gives_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(rr, "_chosen", None)
    monkeypatch.setattr(rr, "_probe", lambda b: False)
    with pytest.raises(RenderError, match="libosmesa6"):
        rr.gl_backend()


def test_invalid_mujoco_gl(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    monkeypatch.setattr(rr, "_chosen", None)
    with pytest.raises(RenderError, match="egl, osmesa"):
        rr.gl_backend()


def test_backend_is_chosen_and_exported_in_a_fresh_process(backend: str) -> None:
    code = textwrap.dedent(
        """
        import os
        from dualarm.render.offscreen import gl_backend
        b = gl_backend()
        assert os.environ["MUJOCO_GL"] == b, os.environ.get("MUJOCO_GL")
        print(b)
        """
    )
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() in rr.BACKENDS
