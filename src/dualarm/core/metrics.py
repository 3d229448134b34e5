"""Compiled streaming metrics: one update per sample, no stored trajectory needed.

* settling time: the first time after which ``|e(t)|`` stays below ``SETTLING_FRACTION``
  (2 %) of ``|e(0)|``, located by linear interpolation between samples; ``-1`` while the
  error is above the band (never settled), ``0`` if ``e(0) = 0``;
* IAE ``integral |e| dt`` by the trapezoidal rule; final error ``|e(T)|``;
* min / max / final of each cooperation parameter.

The same update runs inside the integrators (every step) and over recorded samples
(:func:`channel_of_samples`, used by :mod:`dualarm.metrics`).
"""

from __future__ import annotations

from dualarm.core.jit import jit

SETTLING_FRACTION = 0.02


@jit
def channel_start(ch, e0, frac):  # type: ignore[no-untyped-def]
    """Start a :data:`CHANNEL` record at the initial error ``e0 >= 0`` (band ``frac e0``)."""
    ch.iae = 0.0
    ch.threshold = frac * e0
    ch.settling_time = 0.0 if e0 == 0.0 else -1.0
    ch.final_error = e0


@jit(inline="always")
def channel_next(iae, settling, prev, thr, t, dt, e):  # type: ignore[no-untyped-def]
    """``(iae, settling_time)`` after the sample ``e`` at ``t``, ``dt`` after ``prev``."""
    iae = iae + 0.5 * dt * (prev + e)
    if thr > 0.0 and e >= thr:
        settling = -1.0
    elif settling < 0.0:
        settling = t - dt + dt * (prev - thr) / (prev - e)
    return iae, settling


@jit
def channel_update(ch, t, dt, e):  # type: ignore[no-untyped-def]
    """Add the sample ``e`` at time ``t``, ``dt`` after the previous one."""
    ch.iae, ch.settling_time = channel_next(ch.iae, ch.settling_time, ch.final_error,
                                            ch.threshold, t, dt, e)
    ch.final_error = e


@jit
def channel_of_samples(t, e, frac, ch):  # type: ignore[no-untyped-def]
    """Run the channel accumulator over samples ``e`` at times ``t`` into ``ch``."""
    channel_start(ch, abs(e[0]), frac)
    for k in range(1, e.shape[0]):
        channel_update(ch, t[k], t[k] - t[k - 1], abs(e[k]))


@jit
def alpha_start(met, a_p, a_w):  # type: ignore[no-untyped-def]
    """Start the alpha statistics of a :data:`METRICS` record."""
    met.alpha_p_min = a_p
    met.alpha_p_max = a_p
    met.alpha_p_final = a_p
    met.alpha_w_min = a_w
    met.alpha_w_max = a_w
    met.alpha_w_final = a_w


@jit
def alpha_update(met, a_p, a_w):  # type: ignore[no-untyped-def]
    """Add one sample of the two cooperation parameters."""
    met.alpha_p_min = min(met.alpha_p_min, a_p)
    met.alpha_p_max = max(met.alpha_p_max, a_p)
    met.alpha_p_final = a_p
    met.alpha_w_min = min(met.alpha_w_min, a_w)
    met.alpha_w_max = max(met.alpha_w_max, a_w)
    met.alpha_w_final = a_w
