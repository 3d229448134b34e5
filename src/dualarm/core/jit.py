"""The one decorator of the compiled core.

``jit`` is ``numba.njit`` with an on-disk cache (compiled once per install, beside the
package), ``nogil`` (kernels release the GIL, so threads can run them side by side) and
numpy's error model (a division by zero gives ``inf``/``nan`` as in numpy, no exception and
no per-division check). Of the fast-math flags only ``contract`` is on: LLVM may fuse a
product and a sum into one fused multiply-add (one rounding instead of two: results may
differ from unfused arithmetic in the last bits); nothing is reassociated, and NaN,
infinities and signed zeros keep their IEEE meaning. It made the lane kernel about 1.3x
faster (``benchmarks/bench_batch.py``).
``jit(parallel=True)`` adds numba's thread pool for ``prange`` loops.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba import njit

_OPTIONS: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy",
                            "fastmath": {"contract"}}


def jit(fn: Callable[..., Any] | None = None, **extra: Any) -> Any:
    """``numba.njit`` with the core's options; usable bare (``@jit``) or with options."""
    if fn is None:
        return njit(**_OPTIONS, **extra)
    return njit(**_OPTIONS)(fn)
