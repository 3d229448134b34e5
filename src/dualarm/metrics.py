"""Convergence metrics of an error signal sampled on a time grid.

* settling time: the first time after which ``|e(t)|`` stays below ``frac`` (2 %) of its
  initial value, located by linear interpolation between samples; ``None`` if the error is
  above the band at the final time (it never settles within the horizon);
* IAE: ``integral_0^T |e(t)| dt`` by the trapezoidal rule;
* final error: ``|e(T)|``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

SETTLING_FRACTION = 0.02


def settling_time(t: ArrayLike, err: ArrayLike, frac: float = SETTLING_FRACTION) -> float | None:
    """First time after which ``err`` stays below ``frac * err[0]`` (``None`` if never)."""
    t = np.asarray(t, dtype=np.float64)
    e = np.asarray(err, dtype=np.float64)
    thr = frac * e[0]
    above = np.nonzero(e >= thr)[0]
    if e[0] == 0.0:
        return 0.0
    last = int(above[-1])
    if last == e.size - 1:
        return None
    # crossing between samples last (>= thr) and last + 1 (< thr)
    e0, e1 = e[last], e[last + 1]
    s = (e0 - thr) / (e0 - e1) if e0 != e1 else 0.0
    return float(t[last] + s * (t[last + 1] - t[last]))


def iae(t: ArrayLike, err: ArrayLike) -> float:
    """Integral of the absolute error by the trapezoidal rule."""
    t = np.asarray(t, dtype=np.float64)
    e = np.abs(np.asarray(err, dtype=np.float64))
    return float(np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(t)))


def channel_metrics(t: ArrayLike, err: ArrayLike) -> dict[str, float | None]:
    """``{"settling_time", "iae", "final_error"}`` of one error channel."""
    e = np.asarray(err, dtype=np.float64)
    return {"settling_time": settling_time(t, e), "iae": iae(t, e), "final_error": float(e[-1])}


def alpha_metrics(alpha: ArrayLike, name: str) -> dict[str, float]:
    """``{name_min, name_max, name_final}`` of a cooperation-parameter trajectory."""
    a = np.asarray(alpha, dtype=np.float64)
    return {f"{name}_min": float(a.min()), f"{name}_max": float(a.max()),
            f"{name}_final": float(a[-1])}


def format_value(x: float | None, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits for tables; ``None`` (never settled) as never."""
    return "never" if x is None else f"{x:.{digits}g}"


def relative_difference(a: float | None, b: float | None) -> float:
    """``|a - b| / max(|a|, |b|)`` (0 if both are 0 or both ``None``; inf if one is ``None``)."""
    if a is None or b is None:
        return 0.0 if a is None and b is None else math.inf
    den = max(abs(a), abs(b))
    return 0.0 if den == 0.0 else abs(a - b) / den
