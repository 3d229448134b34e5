"""Streamed targets: a goal pose given at every tick, limited in speed and acceleration.

An operator's stream (a VR controller, a space mouse, a perception goal) gives the tick a new
target pose ``(p, Q)`` and, if known, its twist ``(v, omega)`` every call
(:meth:`dualarm.control.tick.ControlTick.set_target`). Streams jump and drop samples; the
goal the controller tracks is the target filtered by a rate limiter, per channel (position,
m; orientation, the rotation vector ``d = Log(Q_target (x) Q_f^-1)``, rad, world frame):

    ``v* = v_target + u min(|d| / dt, sqrt(2 a_max |d|))``   (``u = d / |d|``),
    ``v_f+ = v_f + clip(v* - v_f, a_max dt)``, then ``|v_f+| <= v_max``,
    ``p_f+ = p_f + v_f+ dt``, ``Q_f+ = Exp(omega_f+ dt) (x) Q_f``,

so the filtered goal's speed stays under ``v_max`` and its velocity changes by at most
``a_max dt`` a tick (the ``sqrt(2 a |d|)`` term brakes it to arrive at rest). The goal's
twist fed forward is the filter's ``(v_f, omega_f)``. Without limits (``inf``) the goal is
the target itself, with its twist. A tick without a new sample (a drop) holds the last target
with zero twist; a non-finite sample is rejected (counted): the target becomes the goal as it
stands, at rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit

from dualarm.core.quat import qexp, qlog, qmul, qnormalize
from dualarm.errors import InvalidInputError


@dataclass(frozen=True)
class TargetLimits:
    """Bounds of a streamed target's motion (``inf``: none).

    Attributes:
        max_speed: m/s.
        max_acceleration: m/s^2.
        max_angular_speed: rad/s.
        max_angular_acceleration: rad/s^2.

    """

    max_speed: float = math.inf
    max_acceleration: float = math.inf
    max_angular_speed: float = math.inf
    max_angular_acceleration: float = math.inf

    def __post_init__(self) -> None:
        for name in ("max_speed", "max_acceleration", "max_angular_speed",
                     "max_angular_acceleration"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool)
                    and not math.isnan(v) and v > 0):
                raise InvalidInputError(f"{name} must be a number > 0 (inf for no limit), got "
                                        f"{v!r}")
            object.__setattr__(self, name, float(v))


@njit(cache=True, nogil=True)
def _limited(d, v_t, v_f, vmax, amax, dt):  # type: ignore[no-untyped-def]  # pragma: no cover
    """One channel of the limiter: the new filtered velocity (module docstring)."""
    n = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    gain = 0.0
    if n > 0.0:
        gain = min(n / dt, math.sqrt(2.0 * amax * n)) / n
    w = (v_t[0] + gain * d[0], v_t[1] + gain * d[1], v_t[2] + gain * d[2])
    dv = (w[0] - v_f[0], w[1] - v_f[1], w[2] - v_f[2])
    m = math.sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])
    s = 1.0 if m <= amax * dt else amax * dt / m
    u = (v_f[0] + s * dv[0], v_f[1] + s * dv[1], v_f[2] + s * dv[2])
    m = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    s = 1.0 if m <= vmax else vmax / m
    return (s * u[0], s * u[1], s * u[2])


@njit(cache=True, nogil=True)
def filter_target(st, t, p_base, q_base, vmax, amax, wmax, bmax, dt):  # type: ignore[no-untyped-def]  # pragma: no cover
    """Advance the stream array ``st`` (:data:`~dualarm.control.tick_types.STREAM_SIZE`) a tick.

    ``t``: the tick's time (s): a second call at the same time (e.g. :meth:`~dualarm.control.
    tick.ControlTick.problem` then :meth:`~dualarm.control.tick.ControlTick.command`) returns
    the same goal without advancing; ``p_base``/``q_base``: the goal before the first sample;
    limits as :class:`TargetLimits`; ``dt`` (s). Returns the goal ``(p, Q, v, omega)``.
    """
    if st[27] != 0.0 and st[29] == t:
        return ((st[14], st[15], st[16]), (st[17], st[18], st[19], st[20]),
                (st[21], st[22], st[23]), (st[24], st[25], st[26]))
    st[29] = t
    ok = st[13] != 0.0
    for i in range(13):
        if not math.isfinite(st[i]):
            ok = False
    if st[13] != 0.0 and not ok:  # rejected: the target becomes the goal as it stands
        st[28] += 1.0
        for i in range(7):
            st[i] = st[14 + i]
        for i in range(7, 13):
            st[i] = 0.0
    st[13] = 0.0
    if st[27] == 0.0:  # first tick: the filter starts at the target (or the base goal)
        st[27] = 1.0
        for i in range(13):
            st[14 + i] = 0.0
        for i in range(3):
            st[14 + i] = st[i] if ok else p_base[i]
        for i in range(4):
            st[17 + i] = st[3 + i] if ok else q_base[i]
        if not ok:  # nothing valid yet: hold the base goal as the target
            for i in range(3):
                st[i] = p_base[i]
            for i in range(4):
                st[3 + i] = q_base[i]
    if ok:
        v_t = (st[7], st[8], st[9])
        w_t = (st[10], st[11], st[12])
    else:
        v_t = (0.0, 0.0, 0.0)
        w_t = (0.0, 0.0, 0.0)
    p_t = (st[0], st[1], st[2])
    q_t = qnormalize((st[3], st[4], st[5], st[6]))
    p_f = (st[14], st[15], st[16])
    q_f = (st[17], st[18], st[19], st[20])
    if math.isinf(vmax) and math.isinf(amax):
        p_n = p_t
        v_n = v_t
    else:
        d = (p_t[0] - p_f[0], p_t[1] - p_f[1], p_t[2] - p_f[2])
        v_n = _limited(d, v_t, (st[21], st[22], st[23]), vmax, amax, dt)
        p_n = (p_f[0] + dt * v_n[0], p_f[1] + dt * v_n[1], p_f[2] + dt * v_n[2])
    if math.isinf(wmax) and math.isinf(bmax):
        q_n = q_t
        w_n = w_t
    else:
        d = qlog(qmul(q_t, (q_f[0], -q_f[1], -q_f[2], -q_f[3])))
        w_n = _limited(d, w_t, (st[24], st[25], st[26]), wmax, bmax, dt)
        q_n = qnormalize(qmul(qexp((dt * w_n[0], dt * w_n[1], dt * w_n[2])), q_f))
    for i in range(3):
        st[14 + i] = p_n[i]
        st[21 + i] = v_n[i]
        st[24 + i] = w_n[i]
    for i in range(4):
        st[17 + i] = q_n[i]
    return p_n, q_n, v_n, w_n
