"""Build numpy (g)ufuncs from the compiled core, lazily.

The public, vectorised functions (:mod:`dualarm.rotations`, :mod:`dualarm.frames`,
:mod:`dualarm.control`, :mod:`dualarm.laws`, :mod:`dualarm.metrics`) are the core's
functions broadcast over leading axes with ``numba.vectorize`` / ``numba.guvectorize``: no
second implementation. Each is compiled (or loaded from numba's cache) on its first call, so
importing the package stays cheap.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba import guvectorize, vectorize


class LazyUfunc:
    """A ``numba.vectorize``/``guvectorize`` ufunc built on the first call."""

    def __init__(self, build: Callable[[], Any]) -> None:
        self._build = build
        self._fn: Any = None

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if self._fn is None:
            self._fn = self._build()
        return self._fn(*args, **kwargs)


def lazy_gufunc(signatures: list[str], layout: str) -> Callable[[Callable[..., Any]], LazyUfunc]:
    """``guvectorize(signatures, layout)`` on first use (cached on disk by numba)."""

    def wrap(kernel: Callable[..., Any]) -> LazyUfunc:
        return LazyUfunc(lambda: guvectorize(signatures, layout, nopython=True,
                                             cache=True)(kernel))

    return wrap


def lazy_ufunc(signatures: list[str]) -> Callable[[Callable[..., Any]], LazyUfunc]:
    """``vectorize(signatures)`` on first use (cached on disk by numba)."""

    def wrap(kernel: Callable[..., Any]) -> LazyUfunc:
        return LazyUfunc(lambda: vectorize(signatures, nopython=True, cache=True)(kernel))

    return wrap
