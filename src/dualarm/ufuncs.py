"""Build numpy (g)ufuncs from the compiled core, lazily.

The public, vectorised functions (:mod:`dualarm.rotations`, :mod:`dualarm.frames`,
:mod:`dualarm.feedback`, :mod:`dualarm.laws`, :mod:`dualarm.metrics`) are the core's
functions broadcast over leading axes with ``numba.vectorize`` / ``numba.guvectorize``: no
second implementation. Each is compiled (or loaded from numba's cache) on its first call, so
importing the package stays cheap.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numba import guvectorize, vectorize
from numpy.typing import ArrayLike, NDArray

from dualarm.core.jit import jit
from dualarm.errors import InvalidInputError

Array = NDArray[np.float64]


class LazyUfunc:
    """A ``numba.vectorize``/``guvectorize`` ufunc built on the first call."""

    def __init__(self, build: Callable[[], Any]) -> None:
        self._build = build
        self._fn: Any = None

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        """Build (once) and call the ufunc."""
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


# ------------------------------------------------ array checks and tuple <-> array moves
def last_axis(x: ArrayLike, last: int, name: str) -> Array:
    """``x`` as float64; :class:`InvalidInputError` unless its last axis has ``last`` entries."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != last:
        raise InvalidInputError(f"{name} must have last axis of length {last}, got shape {a.shape}")
    return a


def constant_array(*shape: int) -> Array:
    """A read-only zero array: gives a gufunc output its core shape (numba needs it)."""
    d = np.zeros(shape)
    d.setflags(write=False)
    return d


SHAPE3, SHAPE4 = constant_array(3), constant_array(4)
SHAPE33, SHAPE66 = constant_array(3, 3), constant_array(6, 6)


# ------------------------------------------------------------ tuple <-> array (kernels)
@jit
def vec3(a):  # type: ignore[no-untyped-def]
    """The first 3 entries as a tuple."""
    return (a[0], a[1], a[2])


@jit
def vec4(a):  # type: ignore[no-untyped-def]
    """The first 4 entries as a tuple."""
    return (a[0], a[1], a[2], a[3])


@jit
def mat9(r):  # type: ignore[no-untyped-def]
    """A 3x3 array as a row-major 9-tuple."""
    return (r[0, 0], r[0, 1], r[0, 2], r[1, 0], r[1, 1], r[1, 2], r[2, 0], r[2, 1], r[2, 2])


@jit
def put3(out, v):  # type: ignore[no-untyped-def]
    """Write a 3-tuple into ``out``."""
    out[0], out[1], out[2] = v


@jit
def put4(out, q):  # type: ignore[no-untyped-def]
    """Write a 4-tuple into ``out``."""
    out[0], out[1], out[2], out[3] = q


@jit
def put9(out, m):  # type: ignore[no-untyped-def]
    """Write a row-major 9-tuple into a 3x3 ``out``."""
    out[0, 0], out[0, 1], out[0, 2] = m[0], m[1], m[2]
    out[1, 0], out[1, 1], out[1, 2] = m[3], m[4], m[5]
    out[2, 0], out[2, 1], out[2, 2] = m[6], m[7], m[8]


