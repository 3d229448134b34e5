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
with zero twist; a sample with a non-finite entry or a zero quaternion is rejected (counted):
the target becomes the goal as it stands, at rest. The filter's state is part of the loop
state (``LoopState.goal``), so a tick is a function of its state and the stream's input.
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
    """One channel of the limiter: the new filtered velocity (module docstring).

    ``d``: how far the filtered goal is from where the target's own motion takes it,
    ``target - filtered - v_t dt``; the approach speed is the discrete braking bound
    ``a dt (sqrt(1/4 + 2 |d| / (a dt^2)) - 1/2)``, at which the goal can still stop on the
    target in whole ticks of deceleration ``a`` (it does not overshoot).
    """
    n = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    gain = 0.0
    if n > 0.0:
        brake = math.inf
        if not math.isinf(amax):
            adt = amax * dt
            brake = adt * (math.sqrt(0.25 + 2.0 * n / (adt * dt)) - 0.5)
        gain = min(n / dt, brake) / n
    w = (v_t[0] + gain * d[0], v_t[1] + gain * d[1], v_t[2] + gain * d[2])
    dv = (w[0] - v_f[0], w[1] - v_f[1], w[2] - v_f[2])
    m = math.sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])
    s = 1.0 if m <= amax * dt else amax * dt / m
    u = (v_f[0] + s * dv[0], v_f[1] + s * dv[1], v_f[2] + s * dv[2])
    m = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    s = 1.0 if m <= vmax else vmax / m
    return (s * u[0], s * u[1], s * u[2])


@njit(cache=True, nogil=True)
def filter_target(st, g_in, g_out, t, p_base, q_base, vmax, amax, wmax, bmax, dt):  # type: ignore[no-untyped-def]  # pragma: no cover
    """One tick of the limiter: the goal ``(p, Q, v, omega)`` at time ``t`` (s).

    ``st``: the tick's stream input (:data:`~dualarm.control.tick_types.STREAM_SIZE`: the
    target ``[p, Q, v, omega]`` and a sample counter); ``g_in``: the filter's state after the
    previous tick (:data:`~dualarm.control.tick_types.GOAL_STATE`, part of the loop state;
    not initialised at the first streamed tick, where the filter starts at the goal before
    the stream, ``p_base``, ``q_base``, and the limits bring it to the first sample);
    ``g_out``: the state after this tick. A sample is fresh when the counter
    moved since the previous tick; a fresh sample with a non-finite entry or a zero
    quaternion is rejected (counted): the target becomes the goal as it stands, at rest.
    The step is the time since the previous tick (``dt`` at the first). Neither input is
    written: the same inputs give the same goal.
    """
    init = g_in[13] != 0.0
    fresh = st[13] != g_in[14] or not init
    nq = math.sqrt(st[3] * st[3] + st[4] * st[4] + st[5] * st[5] + st[6] * st[6])
    valid = nq > 1e-9 and st[13] != 0.0  # a sample exists and is usable
    for i in range(13):
        if not math.isfinite(st[i]):
            valid = False
    ok = valid and fresh
    for i in range(17):
        g_out[i] = g_in[i]
    g_out[14] = st[13]
    if fresh and st[13] != 0.0 and not ok:
        g_out[15] += 1.0
    h = dt
    if init and t > g_in[16]:
        h = t - g_in[16]
    g_out[16] = t
    if not init:
        g_out[13] = 1.0
        for i in range(13):
            g_out[i] = 0.0
        for i in range(3):  # the goal before the stream; the limits bring it to the target
            g_out[i] = p_base[i]
        for i in range(4):
            g_out[3 + i] = q_base[i]
    p_f = (g_out[0], g_out[1], g_out[2])
    q_f = (g_out[3], g_out[4], g_out[5], g_out[6])
    if ok:  # the target and its twist
        p_t = (st[0], st[1], st[2])
        q_t = (st[3] / nq, st[4] / nq, st[5] / nq, st[6] / nq)
        v_t = (st[7], st[8], st[9])
        w_t = (st[10], st[11], st[12])
    else:  # no new valid sample: the last target, at rest (the goal itself after a rejection)
        zero = (0.0, 0.0, 0.0)
        v_t = zero
        w_t = zero
        p_t = p_f
        q_t = q_f
        if valid:  # a drop: the last sample holds
            p_t = (st[0], st[1], st[2])
            q_t = (st[3] / nq, st[4] / nq, st[5] / nq, st[6] / nq)
    if math.isinf(vmax) and math.isinf(amax):
        p_n = p_t
        v_n = v_t
    else:
        d = (p_t[0] - p_f[0] - h * v_t[0], p_t[1] - p_f[1] - h * v_t[1],
             p_t[2] - p_f[2] - h * v_t[2])
        v_n = _limited(d, v_t, (g_out[7], g_out[8], g_out[9]), vmax, amax, h)
        p_n = (p_f[0] + h * v_n[0], p_f[1] + h * v_n[1], p_f[2] + h * v_n[2])
    if math.isinf(wmax) and math.isinf(bmax):
        q_n = q_t
        w_n = w_t
    else:
        r = qlog(qmul(q_t, (q_f[0], -q_f[1], -q_f[2], -q_f[3])))
        d = (r[0] - h * w_t[0], r[1] - h * w_t[1], r[2] - h * w_t[2])
        w_n = _limited(d, w_t, (g_out[10], g_out[11], g_out[12]), wmax, bmax, h)
        q_n = qnormalize(qmul(qexp((h * w_n[0], h * w_n[1], h * w_n[2])), q_f))
    for i in range(3):
        g_out[i] = p_n[i]
        g_out[7 + i] = v_n[i]
        g_out[10 + i] = w_n[i]
    for i in range(4):
        g_out[3 + i] = q_n[i]
    return p_n, q_n, v_n, w_n
