"""Compiled task-space closed loop: one controller evaluation, RK4 and ZOH steps, batches.

The controller at one instant (world frame; :data:`dualarm.core.types.SCENARIO` ``sc``):

1. ``p_a = (p1 + p2)/2``, ``Q_a = Q1 (x) sqrt(Q1^-1 (x) Q2)`` (CTS);
2. ``e_p = p_d - p_a``, ``Q_e = Q_d (x) Q_a^-1`` with ``eta_e >= 0``;
3. ``v_rd`` from the relative task; couplings ``c_p = e_p . p_rd``, ``c_w = eps_e . w_rd``;
4. ``v_ad = [Kp e_p; Kw eps_e]`` (``- (alpha - 1/2) v_rd`` per compensated channel);
5. ``v1 = v_ad - (I - Lambda) v_rd``, ``v2 = v_ad + Lambda v_rd``; ``z_dot`` of each law.

``V = 1/2 |e_p|^2 + 2 (1 - eta_e) + V_p(z_p) + V_w(z_w)`` (points: no orientation terms).

Integrators: ``RK4`` (classical, fixed step, quaternions projected to unit norm after each
step) and ``ZOH`` (a digital controller: commands held over the step, the plant advanced
exactly, ``Q+ = Exp(omega dt) (x) Q``, the laws by their discrete step). Metrics accumulate
at every step (:mod:`dualarm.core.metrics`); samples are stored every ``every`` steps only
if a trajectory buffer is given. :func:`run_batch` runs many records, in input order, on one
thread or (:func:`run_batch_parallel`) on numba's thread pool.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from dualarm.core import laws as L
from dualarm.core.control import command_channel, dot3, orientation_error, position_error
from dualarm.core.frames import cts_block, cts_orientation, resolve_channel, resolve_exact
from dualarm.core.jit import jit
from dualarm.core.metrics import (
    SETTLING_FRACTION,
    alpha_start,
    alpha_update,
    channel_start,
    channel_update,
)
from dualarm.core.quat import qexp, qmul, qnormalize, qrotate
from dualarm.core.reference import goal_at
from dualarm.core.relative import error_sizes, periodic_factor, relative_twist
from dualarm.core.types import (
    CONTROL,
    FEEDBACK,
    FRAMES,
    GIVEN_GOAL,
    GIVEN_RELATIVE,
    GIVEN_SIZE,
    PERIODIC,
    RK4,
    STATE_SIZE,
    ZOH_FROZEN,
)

DIVERGENCE_FACTOR = 1e6  # |e_p| beyond this many times max(1, |e_p(0)|) means diverged
ALPHA_BOUND = 1e6  # and so does |alpha| (or |z|) beyond this


@jit(inline="always")
def pose_command(frames, p_d, q_d, kp, kw, kind_p, kind_w, comp_p, comp_w,  # type: ignore[no-untyped-def]
                 p1, u1, p2, u2, z_p, z_w, lin, ang, callfree=False, exact=False,
                 ow=None, vd=None, wd=None):
    """Steps 1, 2, 4, 5 at one state, given ``v_rd = (lin, ang)`` (step 3).

    ``u1``/``u2`` are the unit orientations (unused for points); ``exact``: the rotation
    channel is resolved through the exact CTS map (:func:`rotation_resolution`); ``ow``: the
    relative feedback's offset in the world frame, ``R1 o``, when it feeds forward frame 1's
    motion (``p_rd += omega_1 x R1 o``, with ``omega_1`` the rotation channel's command;
    ``None``, the lane kernel's, compiles the term away). The rotation channel is resolved
    first for that. Returns
    ``(v1 lin, v1 ang, v2 lin, v2 ang, e_p, Q_e, c_p, c_w, alpha_p, alpha_w, p_rd)``. The
    one composition of the primitives, shared by the one-scenario kernel (:func:`controls`)
    and the many-lane kernel (:mod:`dualarm.core.lanes`), which passes ``callfree=True``
    (the barrier's sigmoid without library calls, so that its loops vectorise).
    ``vd``/``wd``: the goal's twist fed forward, ``v_ad = v_d + Kp e_p`` and ``omega_d + Kw
    eps_e`` (``docs/math.md#tracking``; ``None`` compiles the terms away).
    """
    a_p = L.alpha_of(kind_p, z_p, callfree)
    a_w = L.alpha_of(kind_w, z_w, callfree)
    q_e = (1.0, 0.0, 0.0, 0.0)
    c_w = 0.0
    v1w = (0.0, 0.0, 0.0)
    v2w = (0.0, 0.0, 0.0)
    if frames:
        q_e = orientation_error(q_d, cts_orientation(u1, u2))
        eps = (q_e[1], q_e[2], q_e[3])
        c_w = dot3(eps, ang)
        cw = command_channel(eps, kw, a_w, ang, comp_w)
        if wd is not None:
            cw = add3(cw, wd)
        v1w, v2w = rotation_resolution(cw, ang, a_w, u1, u2, exact)
        if ow is not None:
            lin = feedforward_offset(lin, v1w, ow)
    p_a = (0.5 * (p1[0] + p2[0]), 0.5 * (p1[1] + p2[1]), 0.5 * (p1[2] + p2[2]))
    e_p = position_error(p_d, p_a)
    cp = command_channel(e_p, kp, a_p, lin, comp_p)
    if vd is not None:
        cp = add3(cp, vd)
    v1l, v2l = resolve_channel(cp, lin, a_p)
    return v1l, v1w, v2l, v2w, e_p, q_e, dot3(e_p, lin), c_w, a_p, a_w, lin


@jit(inline="always")
def add3(a, b):  # type: ignore[no-untyped-def]
    """``a + b`` of two 3-vectors."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@jit(inline="always")
def feedforward_offset(lin, w1, ow):  # type: ignore[no-untyped-def]
    """``p_rd + omega_1 x (R1 o)``: the relative feedback feeds forward frame 1's turning.

    The target of tool 2, ``p1 + R1 o``, moves at ``v1 + omega_1 x R1 o``; without this term
    the relative position lags by about ``omega_1 x R1 o / Kr`` while the pair turns
    (``docs/math.md#feedforward``). ``ow = (0, 0, 0)`` leaves ``lin`` as it is.
    """
    return (lin[0] + (w1[1] * ow[2] - w1[2] * ow[1]),
            lin[1] + (w1[2] * ow[0] - w1[0] * ow[2]),
            lin[2] + (w1[0] * ow[1] - w1[1] * ow[0]))


@jit(inline="always")
def rotation_resolution(v_a, w_r, a, u1, u2, exact):  # type: ignore[no-untyped-def]
    """``(w1, w2)`` of the rotation channel: the paper's split, or through the exact map.

    ``exact = False``: ``w1 = v_a - (1 - a) w_r``, ``w2 = v_a + a w_r`` (the paper's
    resolution; the CTS frame then turns at ``v_a + (a - 1/2) w_r`` only while the relative
    rotation keeps its axis, erratum 2). ``exact = True``: :func:`~dualarm.core.frames.
    resolve_exact` with ``M`` of the frames ``u1``, ``u2`` (:func:`~dualarm.core.frames.
    cts_block`), so that it turns at exactly that rate for any relative motion.
    """
    if exact:
        m, _ = cts_block(u1, u2)
        return resolve_exact(v_a, w_r, a, m)
    return resolve_channel(v_a, w_r, a)


@jit(inline="always")
def _half_quat_rate(w, q):  # type: ignore[no-untyped-def]
    """``1/2 [0, w] (x) q``."""
    d = qmul((0.0, w[0], w[1], w[2]), q)
    return 0.5 * d[0], 0.5 * d[1], 0.5 * d[2], 0.5 * d[3]


@jit(inline="always")
def pose_rates(frames, law_p, law_w, v1l, v1w, v2l, v2w, u1, u2,  # type: ignore[no-untyped-def]
               a_p, a_w, c_p, c_w):
    """``x_dot`` as ``(p1_dot, q1_dot, p2_dot, q2_dot, z_p_dot, z_w_dot)`` (:func:`pose_command`).

    ``law_p``/``law_w`` are ``(kind, gamma, k, use_abs)``; points: zero quaternion rates and
    ``z_w_dot = 0``.
    """
    zero4 = (0.0, 0.0, 0.0, 0.0)
    dq1 = zero4
    dq2 = zero4
    dzw = 0.0
    if frames:
        dq1 = _half_quat_rate(v1w, u1)
        dq2 = _half_quat_rate(v2w, u2)
        dzw = L.z_rate_at(law_w[0], law_w[1], law_w[2], law_w[3], a_w, c_w)
    dzp = L.z_rate_at(law_p[0], law_p[1], law_p[2], law_p[3], a_p, c_p)
    return v1l, dq1, v2l, dq2, dzp, dzw


@jit(inline="always")
def _pose_now(index, refs, t, given, at, p, q):  # type: ignore[no-untyped-def]
    """A pose that may move: ``(p, Q, v, omega)`` at ``t``.

    ``index``: 0 the record's fixed ``p``, ``q`` (zero twist); ``> 0`` the row of ``refs``
    displacing them (:func:`dualarm.core.reference.goal_at`); ``-1`` the pose given per call
    in ``given[at:at + 13]``.
    """
    zero = (0.0, 0.0, 0.0)
    if index > 0:
        return goal_at(refs[index], t, p, q)
    if index < 0:
        return ((given[at], given[at + 1], given[at + 2]),
                (given[at + 3], given[at + 4], given[at + 5], given[at + 6]),
                (given[at + 7], given[at + 8], given[at + 9]),
                (given[at + 10], given[at + 11], given[at + 12]))
    return (p[0], p[1], p[2]), (q[0], q[1], q[2], q[3]), zero, zero


@jit(inline="always")
def goal_now(sc, refs, t, given):  # type: ignore[no-untyped-def]
    """The absolute goal at ``t``: ``(p_d, Q_d, v_d, omega_d)`` (:mod:`dualarm.core.reference`).

    ``sc.reference``: 0 the record's fixed ``p_d``, ``Q_d`` (zero twist); ``> 0`` the row of
    ``refs`` displacing them; ``-1`` the goal given per call in ``given`` (``GIVEN_GOAL``).
    Without ``sc.feedforward_goal`` the twist is returned as zero (no feed-forward).
    """
    p_d, q_d, v_d, w_d = _pose_now(sc.reference, refs, t, given, GIVEN_GOAL, sc.p_d, sc.q_d)
    if not sc.feedforward_goal:
        v_d = (0.0, 0.0, 0.0)
        w_d = (0.0, 0.0, 0.0)
    return p_d, q_d, v_d, w_d


@jit(inline="always")
def relative_pose_now(sc, refs, t, given):  # type: ignore[no-untyped-def]
    """The relative feedback's ``(offset, Q_rd, offset rate, rotation rate)`` at ``t``.

    Both in frame 1 (frames; world for points). ``sc.relative_reference`` as
    :func:`goal_now`'s ``reference`` (``-1``: ``GIVEN_RELATIVE`` entries of ``given``).
    """
    return _pose_now(sc.relative_reference, refs, t, given, GIVEN_RELATIVE, sc.offset,
                     sc.q_rd)


@jit(inline="always")
def relative_command(sc, frames, f, off, q_rd, vo, wo, p1, u1, p2, u2,  # type: ignore[no-untyped-def]
                     given):
    """``v_rd`` of the record's relative task with the pose ``(off, q_rd)`` at this instant.

    A feedback task following a relative trajectory feeds its rates forward: ``p_rd +=
    R1 o_dot``, ``w_rd += R1 nu`` (frame-1 rates turned to the world; points: as given).
    Returns ``(v_rd linear, v_rd angular, |position error|, error angle)`` (NaN where the
    task has no such error).
    """
    lin, ang, e, err_q = relative_twist(sc.relative, frames, f, sc.amplitude, sc.kr, off,
                                        q_rd, p1, u1, p2, u2, given)
    rel_pos = math.nan
    rel_rot = math.nan
    if sc.relative == FEEDBACK:
        rel_pos, angle = error_sizes(e, err_q)
        if frames:
            rel_rot = angle
        if sc.relative_reference != 0:
            if frames:
                lin = add3(lin, qrotate(u1, vo))
                ang = add3(ang, qrotate(u1, wo))
            else:
                lin = add3(lin, vo)
    return lin, ang, rel_pos, rel_rot


@jit
def controls(sc, refs, t, f, x, given, out):  # type: ignore[no-untyped-def]
    """Steps 1-5 at state ``x`` and time ``t`` (s) into the :data:`CONTROL` record ``out``.

    ``refs``: the :data:`~dualarm.core.reference.REFERENCE` table the record's
    ``reference``/``relative_reference`` index (row 0 is never read); ``f`` is the periodic
    task's factor ``2 pi f cos(2 pi f t + phase)`` at ``t``
    (:func:`dualarm.core.relative.periodic_factor`; unused by the other tasks); ``given``
    (:data:`~dualarm.core.types.GIVEN_SIZE`): ``v_rd`` when ``sc.relative == GIVEN`` and a
    goal or relative pose given per call.
    """
    # Every entry of the array x is read here, in one block, so that numba's
    # reference-count pruning drops its incref/decref pairs (issue 6).
    p1 = (x[0], x[1], x[2])
    p2 = (x[7], x[8], x[9])
    q1 = (x[3], x[4], x[5], x[6])
    q2 = (x[10], x[11], x[12], x[13])
    z_p = x[14]
    z_w = x[15]
    vrd = (given[0], given[1], given[2], given[3], given[4], given[5])
    frames = sc.plant == FRAMES
    u1 = (1.0, 0.0, 0.0, 0.0)
    u2 = (1.0, 0.0, 0.0, 0.0)
    if frames:
        u1 = qnormalize(q1)
        u2 = qnormalize(q2)
    p_d, q_d, v_d, w_d = goal_now(sc, refs, t, given)
    off, q_rd, vo, wo = relative_pose_now(sc, refs, t, given)
    lin, ang, rel_pos, rel_rot = relative_command(sc, frames, f, off, q_rd, vo, wo, p1, u1,
                                                  p2, u2, vrd)
    ow = (0.0, 0.0, 0.0)
    if frames and sc.feedforward and sc.relative == FEEDBACK:
        ow = qrotate(u1, off)
    v1l, v1w, v2l, v2w, e_p, q_e, c_p, c_w, a_p, a_w, lin = pose_command(
        frames, p_d, q_d, sc.kp, sc.kw, sc.law_p.kind, sc.law_w.kind, sc.compensate_p,
        sc.compensate_w, p1, u1, p2, u2, z_p, z_w, lin, ang, False, sc.exact_rotation, ow,
        v_d, w_d)
    out.rel_pos = rel_pos
    out.rel_rot = rel_rot
    for i in range(3):
        out.v1[i] = v1l[i]
        out.v1[3 + i] = v1w[i]
        out.v2[i] = v2l[i]
        out.v2[3 + i] = v2w[i]
        out.v_rd[i] = lin[i]
        out.v_rd[3 + i] = ang[i]
        out.e_p[i] = e_p[i]
        out.v_d[i] = v_d[i]
        out.v_d[3 + i] = w_d[i]
    for i in range(4):
        out.q_e[i] = q_e[i]
        out.q1[i] = u1[i]
        out.q2[i] = u2[i]
        out.q_d[i] = q_d[i]
    out.c_p = c_p
    out.c_w = c_w
    out.alpha_p = a_p
    out.alpha_w = a_w


@jit
def lyapunov(sc, ctl, z_p, z_w):  # type: ignore[no-untyped-def]
    """``V = 1/2 |e_p|^2 (+ 2 (1 - eta_e)) + V_p(z_p) (+ V_w(z_w))`` from :func:`controls`."""
    e = ctl.e_p
    v = 0.5 * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) \
        + L.lyapunov(sc.law_p.kind, sc.law_p.gamma, z_p)
    if sc.plant == FRAMES:
        v += 2.0 * (1.0 - ctl.q_e[0]) + L.lyapunov(sc.law_w.kind, sc.law_w.gamma, z_w)
    return v


@jit
def rates_from(sc, ctl, x, out):  # type: ignore[no-untyped-def]
    """Write ``x_dot`` into ``out`` from the :func:`controls` record ``ctl`` at ``x``."""
    lp = sc.law_p
    lw = sc.law_w
    v1 = ctl.v1
    v2 = ctl.v2
    q1 = ctl.q1
    q2 = ctl.q2
    d = pose_rates(sc.plant == FRAMES, (lp.kind, lp.gamma, lp.k, lp.use_abs),
                   (lw.kind, lw.gamma, lw.k, lw.use_abs), (v1[0], v1[1], v1[2]),
                   (v1[3], v1[4], v1[5]), (v2[0], v2[1], v2[2]), (v2[3], v2[4], v2[5]),
                   (q1[0], q1[1], q1[2], q1[3]), (q2[0], q2[1], q2[2], q2[3]),
                   ctl.alpha_p, ctl.alpha_w, ctl.c_p, ctl.c_w)
    for i in range(3):
        out[i] = d[0][i]
        out[7 + i] = d[2][i]
    for i in range(4):
        out[3 + i] = d[1][i]
        out[10 + i] = d[3][i]
    out[14] = d[4]
    out[15] = d[5]


@jit
def derivative(sc, refs, t, x, given, ctl, out):  # type: ignore[no-untyped-def]
    """Closed-loop ``x_dot`` at ``(t, x)`` into ``out`` (``ctl``: a :data:`CONTROL` workspace)."""
    f = periodic_factor(t, sc.frequency, sc.phase) if sc.relative == PERIODIC else 0.0
    controls(sc, refs, t, f, x, given, ctl)
    rates_from(sc, ctl, x, out)


#: Bisection steps of the V-safe law step (the admissible fraction to 2^-60).
SAFE_BISECTIONS = 60
#: Rises of V below this share of max(1, V) count as round-off in the V-safe step: the law's
#: own step is kept. Without it, where V barely changes (near the goal) a rise of one ulp
#: would move alpha by 1e-10, and two paths that differ by round-off would part.
SAFE_ROUNDOFF = 1e-14


@jit(inline="always")
def _toward_half(kind, z_c, theta):  # type: ignore[no-untyped-def]
    """The law state whose alpha is ``1/2 + theta (alpha(z_c) - 1/2)`` (``theta = 1``: z_c)."""
    if theta >= 1.0:
        return z_c
    a = 0.5 + theta * (L.alpha_of(kind, z_c) - 0.5)
    return L.state_of(kind, a)


@jit
def _translation_value(sc, z, e, lin, dt):  # type: ignore[no-untyped-def]
    """Translation part of ``V`` after one held step commanded with the law state ``z``.

    ``1/2 |e_p+|^2 + V_p(z)`` with ``e_p+ = e_p - dt (v1 + v2)/2``, the exact ZOH step of
    the absolute position (both plants), ``v1, v2`` resolved with ``alpha(z)``.
    """
    lp = sc.law_p
    a = L.alpha_of(lp.kind, z)
    v1, v2 = resolve_channel(command_channel(e, sc.kp, a, lin, sc.compensate_p), lin, a)
    e0 = e[0] - 0.5 * dt * (v1[0] + v2[0])
    e1 = e[1] - 0.5 * dt * (v1[1] + v2[1])
    e2 = e[2] - 0.5 * dt * (v1[2] + v2[2])
    return 0.5 * (e0 * e0 + e1 * e1 + e2 * e2) + L.lyapunov(lp.kind, lp.gamma, z)


@jit(inline="always")
def _held_rotation(sc, a, eps, ang, u1, u2, dt, wd):  # type: ignore[no-untyped-def]
    """Both orientations after one held step commanded with ``alpha_w = a``.

    ``wd``: the goal's angular velocity, fed forward.
    """
    w1, w2 = rotation_resolution(add3(command_channel(eps, sc.kw, a, ang, sc.compensate_w),
                                      wd), ang, a, u1, u2, sc.exact_rotation)
    b1 = qnormalize(qmul(qexp((dt * w1[0], dt * w1[1], dt * w1[2])), u1))
    b2 = qnormalize(qmul(qexp((dt * w2[0], dt * w2[1], dt * w2[2])), u2))
    return b1, b2


@jit
def _rotation_value(sc, z, eps, ang, u1, u2, dt, qd, wd):  # type: ignore[no-untyped-def]
    """Rotation part of ``V`` after one held step commanded with the law state ``z``.

    ``2 (1 - eta_e+) + V_w(z)``, ``eta_e+`` of the CTS frame of the two advanced orientations
    against the goal ``qd`` advanced at its rate ``wd`` over the tick.
    """
    lw = sc.law_w
    b1, b2 = _held_rotation(sc, L.alpha_of(lw.kind, z), eps, ang, u1, u2, dt, wd)
    q_next = qmul(qexp((dt * wd[0], dt * wd[1], dt * wd[2])), qd)
    q_e = orientation_error(q_next, cts_orientation(b1, b2))
    return 2.0 * (1.0 - q_e[0]) + L.lyapunov(lw.kind, lw.gamma, z)


@jit(inline="always")
def _bend_toward_half(sc, rotation, kind, v0, z_c, e, v, u1, u2, dt, qd,  # type: ignore[no-untyped-def]
                      wd):
    """The V-safe law state of one channel, given its bound ``v0`` on ``V``'s part.

    ``z_c`` if the channel's part of ``V`` stays <= ``v0`` with it, else the law state
    farthest along the segment from alpha = 1/2 to ``alpha(z_c)`` where it does (bisection).

    ``rotation``: the channel (:func:`_rotation_value` with ``e`` = ``eps_e``, ``v`` =
    ``w_rd``; else :func:`_translation_value` with ``e`` = ``e_p``, ``v`` = ``p_rd``).
    """

    def value(z):  # type: ignore[no-untyped-def]
        if rotation:
            return _rotation_value(sc, z, e, v, u1, u2, dt, qd, wd)
        return _translation_value(sc, z, e, v, dt)

    if value(z_c) <= v0:
        return z_c
    lo = 0.0
    hi = 1.0
    z_lo = _toward_half(kind, z_c, 0.0)
    for _ in range(SAFE_BISECTIONS):
        mid = 0.5 * (lo + hi)
        z_mid = _toward_half(kind, z_c, mid)
        if value(z_mid) <= v0:
            lo = mid
            z_lo = z_mid
        else:
            hi = mid
    return z_lo


@jit
def safe_translation_state(sc, z, z_c, e, lin, dt):  # type: ignore[no-untyped-def]
    """The V-safe law state of the translation channel (docs/math.md#discrete).

    ``z_c`` is the law's own step (:func:`dualarm.core.laws.step`); it is kept if the
    translation part of ``V`` does not rise (beyond :data:`SAFE_ROUNDOFF`) over the tick
    commanded with it; otherwise alpha
    is moved back toward 1/2 along the segment, by bisection, to the farthest point where it
    does not rise. At ``alpha = 1/2`` it does not rise whenever ``dt Kp <= 2``, so an
    admissible point exists there; beyond, the step falls back to 1/2.
    """
    kind = sc.law_p.kind
    if kind == L.FIXED:
        return z_c
    v0 = 0.5 * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) + L.lyapunov(kind, sc.law_p.gamma, z)
    v0 += SAFE_ROUNDOFF * max(1.0, v0)
    one = (1.0, 0.0, 0.0, 0.0)
    zero = (0.0, 0.0, 0.0)
    return _bend_toward_half(sc, False, kind, v0, z_c, e, lin, one, one, dt, one, zero)


@jit
def safe_rotation_state(sc, z, z_c, q_e, ang, u1, u2, dt, qd, wd):  # type: ignore[no-untyped-def]
    """The V-safe law state of the rotation channel.

    :func:`safe_translation_state` on ``2 (1 - eta_e) + V_w``, with the exact held rotation
    of both frames and the goal ``qd`` turned at its rate ``wd`` over the tick. At
    ``alpha = 1/2`` it does not rise whenever ``dt Kw <= 4`` and the relative rotation keeps
    its axis (docs/math.md#discrete).
    """
    kind = sc.law_w.kind
    if kind == L.FIXED:
        return z_c
    v0 = 2.0 * (1.0 - q_e[0]) + L.lyapunov(kind, sc.law_w.gamma, z)
    v0 += SAFE_ROUNDOFF * max(1.0, v0)
    return _bend_toward_half(sc, True, kind, v0, z_c, (q_e[1], q_e[2], q_e[3]), ang, u1, u2,
                             dt, qd, wd)


@jit
def zoh_step(sc, ctl, x, dt, out, method=1):  # type: ignore[no-untyped-def]
    """One digital-controller step from ``x`` held for ``dt`` (``ctl``: :func:`controls` at x).

    ``method = ZOH`` (default): the law steps first, each made V-safe
    (:func:`safe_translation_state`, :func:`safe_rotation_state`), and the held commands use
    the new alphas. ``ZOH_FROZEN``: the former step (:func:`zoh_step_frozen`).
    """
    if method == ZOH_FROZEN:
        zoh_step_frozen(sc, ctl, x, dt, out)
        return
    lp = sc.law_p
    lin = (ctl.v_rd[0], ctl.v_rd[1], ctl.v_rd[2])
    e = (ctl.e_p[0], ctl.e_p[1], ctl.e_p[2])
    z_p = safe_translation_state(
        sc, x[14], L.step(lp.kind, lp.gamma, lp.k, lp.use_abs, x[14], ctl.c_p, dt), e, lin, dt)
    a_p = L.alpha_of(lp.kind, z_p)
    vd = (ctl.v_d[0], ctl.v_d[1], ctl.v_d[2])
    wd = (ctl.v_d[3], ctl.v_d[4], ctl.v_d[5])
    v1, v2 = resolve_channel(add3(command_channel(e, sc.kp, a_p, lin, sc.compensate_p), vd),
                             lin, a_p)
    for i in range(3):
        out[i] = x[i] + dt * v1[i]
        out[7 + i] = x[7 + i] + dt * v2[i]
    a = (x[3], x[4], x[5], x[6])
    b = (x[10], x[11], x[12], x[13])
    z_w = x[15]
    if sc.plant == FRAMES:
        lw = sc.law_w
        ang = (ctl.v_rd[3], ctl.v_rd[4], ctl.v_rd[5])
        q_e = (ctl.q_e[0], ctl.q_e[1], ctl.q_e[2], ctl.q_e[3])
        u1 = (ctl.q1[0], ctl.q1[1], ctl.q1[2], ctl.q1[3])
        u2 = (ctl.q2[0], ctl.q2[1], ctl.q2[2], ctl.q2[3])
        qd = (ctl.q_d[0], ctl.q_d[1], ctl.q_d[2], ctl.q_d[3])
        z_w = safe_rotation_state(
            sc, x[15], L.step(lw.kind, lw.gamma, lw.k, lw.use_abs, x[15], ctl.c_w, dt), q_e,
            ang, u1, u2, dt, qd, wd)
        a, b = _held_rotation(sc, L.alpha_of(lw.kind, z_w), (q_e[1], q_e[2], q_e[3]), ang,
                              u1, u2, dt, wd)
    for i in range(4):
        out[3 + i] = a[i]
        out[10 + i] = b[i]
    out[14] = z_p
    out[15] = z_w


@jit
def zoh_step_frozen(sc, ctl, x, dt, out):  # type: ignore[no-untyped-def]
    """The former digital step: commands of ``ctl`` (the held alphas), then each law's step.

    ``V`` can rise under it (docs/math.md#discrete); kept for comparison
    (integrator ``"discrete-frozen"``).
    """
    for i in range(3):
        out[i] = x[i] + dt * ctl.v1[i]
        out[7 + i] = x[7 + i] + dt * ctl.v2[i]
    a = (x[3], x[4], x[5], x[6])
    b = (x[10], x[11], x[12], x[13])
    z_p = x[14]
    z_w = x[15]
    if sc.plant == FRAMES:
        w1 = ctl.v1
        w2 = ctl.v2
        q1 = ctl.q1
        q2 = ctl.q2
        a = qnormalize(qmul(qexp((dt * w1[3], dt * w1[4], dt * w1[5])),
                            (q1[0], q1[1], q1[2], q1[3])))
        b = qnormalize(qmul(qexp((dt * w2[3], dt * w2[4], dt * w2[5])),
                            (q2[0], q2[1], q2[2], q2[3])))
        lw = sc.law_w
        z_w = L.step(lw.kind, lw.gamma, lw.k, lw.use_abs, z_w, ctl.c_w, dt)
    # no loop inside the branch: numba then prunes the arrays' reference counts
    for i in range(4):
        out[3 + i] = a[i]
        out[10 + i] = b[i]
    out[15] = z_w
    lp = sc.law_p
    out[14] = L.step(lp.kind, lp.gamma, lp.k, lp.use_abs, z_p, ctl.c_p, dt)


@jit
def _normalize_quats(x):  # type: ignore[no-untyped-def]
    for b in (3, 10):
        r = 1.0 / math.sqrt(x[b] ** 2 + x[b + 1] ** 2 + x[b + 2] ** 2 + x[b + 3] ** 2)
        for i in range(4):
            x[b + i] *= r


@jit(inline="always")
def _live(i, frames):  # type: ignore[no-untyped-def]
    """Whether state entry ``i`` moves (frames: all; points: positions and ``z_p`` only)."""
    return frames or i < 3 or 7 <= i < 10 or i == 14


@jit(inline="always")
def _axpy(out, x, h, k, frames):  # type: ignore[no-untyped-def]
    """``out = x + h k`` on the entries that move (:func:`_live`)."""
    for i in range(STATE_SIZE):
        if _live(i, frames):
            out[i] = x[i] + h * k[i]


@jit(inline="always")
def _rk4_update(x, dt, k1, k2, k3, k4, frames):  # type: ignore[no-untyped-def]
    """``x += dt/6 (k1 + 2 k2 + 2 k3 + k4)`` on the entries that move (:func:`_live`).

    Then unit quaternions again (frames).
    """
    c = dt / 6.0
    for i in range(STATE_SIZE):
        if _live(i, frames):
            x[i] += c * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    if frames:
        _normalize_quats(x)


@jit
def _store(sample, t, x, a_p, a_w, err_p, err_w, angle, v):  # type: ignore[no-untyped-def]
    sample.t = t
    for i in range(3):
        sample.p1[i] = x[i]
        sample.p2[i] = x[7 + i]
    for i in range(4):
        sample.q1[i] = x[3 + i]
        sample.q2[i] = x[10 + i]
    sample.alpha_p = a_p
    sample.alpha_w = a_w
    sample.error_p = err_p
    sample.error_w = err_w
    sample.angle = angle
    sample.V = v


@jit
def run(sc, refs, x0, dt, steps, every, method, traj, met):  # type: ignore[no-untyped-def]
    """Integrate one scenario for ``steps`` steps of ``dt`` s from ``x0``.

    ``refs``: the :data:`~dualarm.core.reference.REFERENCE` table of the record's moving goal
    or relative pose (:func:`controls`).
    Metrics go into the :data:`METRICS` record ``met``; if ``traj`` (a :data:`SAMPLE` array)
    is not empty, every ``every``-th state is stored in it. A non-finite state, ``|e_p|``
    beyond :data:`DIVERGENCE_FACTOR` times ``max(1, |e_p(0)|)`` or ``|alpha|`` beyond
    :data:`ALPHA_BOUND` stops the run with ``met.diverged`` set. The periodic task's
    ``cos(w t + phase)`` is advanced by
    exact rotations of ``(cos, sin)`` by ``w dt / 2`` (re-seeded from ``math.cos`` every
    1000 steps), so the stages need no trigonometry.
    """
    x = x0.copy()
    xt = x0.copy()  # for points the quaternion entries stay the identity
    k1 = np.empty(STATE_SIZE)
    k2 = np.empty(STATE_SIZE)
    k3 = np.empty(STATE_SIZE)
    k4 = np.empty(STATE_SIZE)
    work = np.zeros(1, CONTROL)
    ctl = work[0]
    nothing = np.zeros(GIVEN_SIZE)
    record = traj.shape[0] > 0
    frames = sc.plant == FRAMES
    periodic = sc.relative == PERIODIC
    w = 2.0 * math.pi * sc.frequency
    ch = math.cos(0.5 * w * dt)  # rotation by w dt / 2
    sh = math.sin(0.5 * w * dt)
    cs = 0.0  # cos and sin of w t + phase
    sn = 0.0
    j = 0
    v_prev = 0.0
    bound = 0.0
    met.diverged = False
    met.V_max_increase = -math.inf
    for s in range(steps + 1):
        t = s * dt
        if periodic and s % 1000 == 0:
            cs = math.cos(w * t + sc.phase)
            sn = math.sin(w * t + sc.phase)
        controls(sc, refs, t, w * cs, x, nothing, ctl)
        a_p = ctl.alpha_p
        a_w = ctl.alpha_w
        e = ctl.e_p
        q_e = ctl.q_e
        err_p = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        err_w = math.sqrt(q_e[1] * q_e[1] + q_e[2] * q_e[2] + q_e[3] * q_e[3])
        v = lyapunov(sc, ctl, x[14], x[15])
        if s == 0:
            channel_start(met.position, err_p, SETTLING_FRACTION)
            channel_start(met.orientation, err_w, SETTLING_FRACTION)
            alpha_start(met, a_p, a_w)
            met.V_initial = v
            bound = DIVERGENCE_FACTOR * max(1.0, err_p)
        else:
            channel_update(met.position, t, dt, err_p)
            channel_update(met.orientation, t, dt, err_w)
            alpha_update(met, a_p, a_w)
            met.V_max_increase = max(met.V_max_increase, v - v_prev)
        v_prev = v
        met.V_final = v
        met.steps = s
        if not (math.isfinite(v) and err_p <= bound and abs(a_p) <= ALPHA_BOUND
                and abs(a_w) <= ALPHA_BOUND):
            met.diverged = True
            break
        if record and s % every == 0 and j < traj.shape[0]:
            _store(traj[j], t, x, a_p, a_w, err_p, err_w,
                   2.0 * math.atan2(err_w, abs(q_e[0])), v)
            j += 1
        if s == steps:
            break
        if method == RK4:
            rates_from(sc, ctl, x, k1)
            h = 0.5 * dt
            # cos and sin at t + dt/2, then at t + dt
            cm = cs * ch - sn * sh
            sm = sn * ch + cs * sh
            _axpy(xt, x, h, k1, frames)
            controls(sc, refs, t + h, w * cm, xt, nothing, ctl)
            rates_from(sc, ctl, xt, k2)
            _axpy(xt, x, h, k2, frames)
            controls(sc, refs, t + h, w * cm, xt, nothing, ctl)
            rates_from(sc, ctl, xt, k3)
            cs = cm * ch - sm * sh
            sn = sm * ch + cm * sh
            _axpy(xt, x, dt, k3, frames)
            controls(sc, refs, t + dt, w * cs, xt, nothing, ctl)
            rates_from(sc, ctl, xt, k4)
            _rk4_update(x, dt, k1, k2, k3, k4, frames)
        else:
            zoh_step(sc, ctl, x, dt, xt, method)
            for i in range(STATE_SIZE):
                x[i] = xt[i]
            c0 = cs
            cs = c0 * (ch * ch - sh * sh) - sn * (2.0 * sh * ch)
            sn = sn * (ch * ch - sh * sh) + c0 * (2.0 * sh * ch)
    if not frames:
        met.orientation.iae = 0.0
    met.samples = j
    return j


@jit
def run_batch(scs, refs, x0s, dt, steps, every, method, trajs, mets):  # type: ignore[no-untyped-def]
    """:func:`run` for each record, in order, on the calling thread (per-record dt, steps)."""
    for i in range(scs.shape[0]):
        run(scs[i], refs, x0s[i], dt[i], steps[i], every[i], method, trajs[i], mets[i])


@jit(parallel=True)
def run_batch_parallel(scs, refs, x0s, dt, steps, every, method, trajs, mets):  # type: ignore[no-untyped-def]
    """:func:`run_batch` over numba's thread pool (``numba.set_num_threads``); same results."""
    for i in prange(scs.shape[0]):
        run(scs[i], refs, x0s[i], dt[i], steps[i], every[i], method, trajs[i], mets[i])


@jit
def evaluate_samples(sc, refs, ts, xs, givens, samples):  # type: ignore[no-untyped-def]
    """Diagnostics (alphas, errors, V) of given states ``xs`` at times ``ts`` into ``samples``.

    ``givens``: one :data:`~dualarm.core.types.GIVEN_SIZE` row per sample, or one row for all.
    """
    work = np.zeros(1, CONTROL)
    ctl = work[0]
    for j in range(xs.shape[0]):
        x = xs[j].copy()
        if sc.plant == FRAMES:
            _normalize_quats(x)
        f = periodic_factor(ts[j], sc.frequency, sc.phase) if sc.relative == PERIODIC else 0.0
        controls(sc, refs, ts[j], f, x, givens[min(j, givens.shape[0] - 1)], ctl)
        e = ctl.e_p
        q_e = ctl.q_e
        err_w = math.sqrt(q_e[1] * q_e[1] + q_e[2] * q_e[2] + q_e[3] * q_e[3])
        _store(samples[j], ts[j], x, ctl.alpha_p, ctl.alpha_w,
               math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]), err_w,
               2.0 * math.atan2(err_w, abs(q_e[0])), lyapunov(sc, ctl, x[14], x[15]))


# ------------------------------------------------------------ entry points for Python callers
@jit
def derivative_at(sc, refs, t, x, given, out):  # type: ignore[no-untyped-def]
    """:func:`derivative` with its own workspace (the adaptive integrator's right-hand side)."""
    work = np.zeros(1, CONTROL)
    derivative(sc, refs, t, x, given, work[0], out)


@jit
def zoh_step_at(sc, refs, t, x, given, dt, out, method=1):  # type: ignore[no-untyped-def]
    """One digital-controller step at ``(t, x)`` into ``out``; returns ``(c_p, c_w)``."""
    work = np.zeros(1, CONTROL)
    ctl = work[0]
    f = periodic_factor(t, sc.frequency, sc.phase) if sc.relative == PERIODIC else 0.0
    controls(sc, refs, t, f, x, given, ctl)
    zoh_step(sc, ctl, x, dt, out, method)
    return ctl.c_p, ctl.c_w


@jit
def couplings_batch(scs, refs, xs, out):  # type: ignore[no-untyped-def]
    """``(c_p, c_w)`` of each record ``scs[i]`` at ``t = 0`` and state ``xs[i]`` into ``out[i]``.

    A ``GIVEN`` (Python) relative task counts as ``v_rd = 0`` here: its caller evaluates it.
    """
    work = np.zeros(1, CONTROL)
    nothing = np.zeros(GIVEN_SIZE)
    for i in range(scs.shape[0]):
        controls_at(scs[i], refs, 0.0, xs[i], nothing, work)
        out[i, 0] = work[0].c_p
        out[i, 1] = work[0].c_w


@jit
def controls_at(sc, refs, t, x, given, out):  # type: ignore[no-untyped-def]
    """:func:`controls` at time ``t`` into the :data:`CONTROL` array ``out`` (length 1)."""
    f = periodic_factor(t, sc.frequency, sc.phase) if sc.relative == PERIODIC else 0.0
    controls(sc, refs, t, f, x, given, out[0])
