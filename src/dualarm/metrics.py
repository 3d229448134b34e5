"""Convergence metrics of an error signal sampled on a time grid.

* settling time: the first time after which ``|e(t)|`` stays below ``frac`` (2 %) of its
  initial value, located by linear interpolation between samples; ``None`` if the error is
  above the band at the final time (it never settles within the horizon);
* IAE: ``integral_0^T |e(t)| dt`` by the trapezoidal rule;
* final error: ``|e(T)|``.

These are the compiled streaming accumulators of :mod:`dualarm.core.metrics` (the ones the
integrators run at every step) applied to recorded samples.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from dualarm.core import metrics as _core
from dualarm.core.types import CHANNEL, METRICS
from dualarm.errors import InvalidInputError

SETTLING_FRACTION = _core.SETTLING_FRACTION


def _channel(t: ArrayLike, err: ArrayLike, frac: float = SETTLING_FRACTION) -> np.void:
    t = np.ascontiguousarray(t, dtype=np.float64)
    e = np.ascontiguousarray(err, dtype=np.float64)
    if t.ndim != 1 or e.shape != t.shape or t.size == 0:
        raise InvalidInputError(
            f"t and err must be 1-D arrays of the same non-zero length, got {t.shape}, {e.shape}")
    ch = np.zeros(1, CHANNEL)
    _core.channel_of_samples(t, e, float(frac), ch[0])
    return ch[0]


def settling_time(t: ArrayLike, err: ArrayLike, frac: float = SETTLING_FRACTION) -> float | None:
    """First time after which ``err`` stays below ``frac * err[0]`` (``None`` if never)."""
    st = float(_channel(t, err, frac)["settling_time"])
    return None if st < 0 else st


def iae(t: ArrayLike, err: ArrayLike) -> float:
    """Integral of the absolute error by the trapezoidal rule."""
    return float(_channel(t, err)["iae"])


def channel_metrics(t: ArrayLike, err: ArrayLike) -> dict[str, float | None]:
    """``{"settling_time", "iae", "final_error"}`` of one error channel."""
    return channel_dict(_channel(t, err))


def channel_dict(ch: Any) -> dict[str, float | None]:
    """A :data:`dualarm.core.types.CHANNEL` record as the metrics dictionary."""
    st = float(ch["settling_time"])
    return {"settling_time": None if st < 0 else st, "iae": float(ch["iae"]),
            "final_error": float(ch["final_error"])}


def metrics_dict(met: Any, frames: bool) -> dict[str, Any]:
    """A :data:`dualarm.core.types.METRICS` record as the metrics dictionary of a run.

    Points: ``{settling_time, iae, final_error, alpha_p_min/max/final}``; frames:
    ``{position: {...}, orientation: {...}, alpha_p_*, alpha_w_*}``.
    """
    names = ("min", "max", "final")
    ap = {f"alpha_p_{n}": float(met[f"alpha_p_{n}"]) for n in names}
    if not frames:
        return {**channel_dict(met["position"]), **ap}
    aw = {f"alpha_w_{n}": float(met[f"alpha_w_{n}"]) for n in names}
    return {"position": channel_dict(met["position"]),
            "orientation": channel_dict(met["orientation"]), **ap, **aw}


def samples_metrics(samples: np.ndarray) -> np.void:
    """A :data:`~dualarm.core.types.METRICS` record of recorded ``SAMPLE`` records.

    The same accumulators as the integrators, over the samples instead of every step.
    """
    met = np.zeros(1, METRICS)
    m = met[0]
    t = np.ascontiguousarray(samples["t"])
    m["position"] = _channel(t, samples["error_p"])
    m["orientation"] = _channel(t, samples["error_w"])
    for a in ("alpha_p", "alpha_w"):
        v = samples[a]
        m[f"{a}_min"], m[f"{a}_max"], m[f"{a}_final"] = v.min(), v.max(), v[-1]
    v = samples["V"]
    m["V_initial"], m["V_final"] = v[0], v[-1]
    m["V_max_increase"] = float(np.diff(v).max()) if v.size > 1 else 0.0
    m["steps"] = v.size - 1
    m["samples"] = v.size
    return m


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
