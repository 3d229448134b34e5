"""The one decorator of the compiled core.

``jit`` is ``numba.njit`` with an on-disk cache (compiled once per install, beside the
package), ``nogil`` (kernels release the GIL, so threads can run them side by side) and
numpy's error model (a division by zero gives ``inf``/``nan`` as in numpy, no exception and
no per-division check). ``fastmath`` stays off: results are bit-for-bit IEEE arithmetic.
``jit(parallel=True)`` adds numba's thread pool for ``prange`` loops.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba import njit

_OPTIONS: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy"}


def jit(fn: Callable[..., Any] | None = None, **extra: Any) -> Any:
    """``numba.njit`` with the core's options; usable bare (``@jit``) or with options."""
    if fn is None:
        return njit(**_OPTIONS, **extra)
    return njit(**_OPTIONS)(fn)


def is_cached(kernel: Any) -> bool | None:
    """Whether numba's on-disk cache holds ``kernel`` compiled from its current source.

    ``False``: the next call compiles it (the first use after an install, or after its file
    changed), which takes seconds to tens of seconds; ``True``: it is loaded in about a
    second; ``None``: no answer (not a numba kernel with an on-disk cache, or numba's
    internal cache layout changed).
    Read from the kernel's cache index, which numba invalidates when the source's time stamp
    or size changes.
    """
    try:
        return bool(kernel._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - numba's private cache layout: no answer, no failure
        return None
