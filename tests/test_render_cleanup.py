"""OffscreenSurface frees both GL contexts when its constructor fails part-way."""

from __future__ import annotations

import pytest

from dualarm.render import offscreen as rr
from dualarm.robot import load_default


class _Freed:
    """A stand-in GL resource that records its ``free()`` calls."""

    def __init__(self, log: list[str], name: str) -> None:
        self.log, self.name = log, name

    def free(self) -> None:
        self.log.append(self.name)

    def make_current(self) -> None:
        pass


class _Boom(RuntimeError):
    pass


@pytest.fixture
def log(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    freed: list[str] = []
    monkeypatch.setattr(rr, "_gl_context", lambda w, h: _Freed(freed, "gl"))
    monkeypatch.setattr(rr.mujoco, "MjrContext", lambda model, scale: _Freed(freed, "mjr"))
    monkeypatch.setattr(rr.mujoco, "mjr_setBuffer", lambda fb, con: None)
    return freed


def _raise(*args: object) -> None:
    raise _Boom("injected")


@pytest.mark.parametrize("module, where", [
    (rr.mujoco, "mjr_setBuffer"), (rr.mujoco, "MjrRect"), (rr, "sky_image")])
def test_failure_after_both_contexts_frees_both(
        log: list[str], monkeypatch: pytest.MonkeyPatch, module: object, where: str) -> None:
    monkeypatch.setattr(module, where, _raise)
    with pytest.raises(_Boom):
        rr.OffscreenSurface(load_default().model, 64, 48)
    assert log == ["mjr", "gl"]  # the render context first, then its GL context


def test_failure_creating_the_render_context_frees_the_gl_context(
        log: list[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(rr.mujoco, "MjrContext", _raise)
    with pytest.raises(_Boom):
        rr.OffscreenSurface(load_default().model, 64, 48)
    assert log == ["gl"]


def test_a_built_surface_frees_each_context_once(log: list[str]) -> None:
    with rr.OffscreenSurface(load_default().model, 64, 48) as s:
        assert log == []
    s.close()
    assert log == ["mjr", "gl"]
