"""Many task-space scenarios in lockstep: the RK4 loop of :mod:`dualarm.core.loop` over lanes.

The one-scenario kernel (:func:`dualarm.core.loop.run`) is a chain of dependent square roots
and divisions: one scenario at a time, the processor mostly waits. Here a block of
:data:`LANES` scenarios advances together, each stage of each step being one loop over the
lanes, with the state, the stage slopes and the parameters stored lane-minor
(``X[component, lane]``). The loop body is the same composition of the same primitives
(:func:`~dualarm.core.loop.pose_command`, :func:`~dualarm.core.loop.pose_rates`, the laws'
``sigmoid`` and Lyapunov terms, :func:`~dualarm.core.metrics.channel_next`), free of
library calls and inlined whole by LLVM (:func:`compiled`), so LLVM runs it on several
lanes per instruction (AVX2/AVX-512) and overlaps independent lanes. Every operation is the
one of the one-scenario kernel, in the same order, except the barrier law's
``exp``/``log1p`` (call-free versions within 2 and 5 ulp of the C library's, which is faster
one value at a time): the metrics agree with
:func:`dualarm.core.loop.run` to about 1e-13 relative (``V_max_increase``, a difference of
nearly equal values, to about 1e-14 of ``V``; a test checks both), and bit for bit for every
run without a barrier law.

Why the loads and stores are spelled out: numba counts references around every array handed
to a function, inlined or not, and a reference-count call in a loop stops LLVM from
vectorising it. So the lane loops index the arrays themselves and hand the inlined functions
plain tuples of numbers only.

Scope: RK4, metrics only (no trajectory), the frame plant, and every relative task
(``FEEDBACK``, ``PERIODIC``, or ``GIVEN`` with zero ``v_rd``, as in the one-scenario kernel);
:func:`dualarm.sim.run_records` sends the other records to the one-scenario kernel. A lane
whose run diverges or ends is frozen (masked), where the one-scenario kernel stops.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import llvmlite.binding as llvm
import numpy as np

from dualarm.core import laws as L
from dualarm.core.jit import jit
from dualarm.core.loop import ALPHA_BOUND, DIVERGENCE_FACTOR, pose_command, pose_rates
from dualarm.core.metrics import SETTLING_FRACTION, channel_next
from dualarm.core.quat import qmul, qnormalize
from dualarm.core.reference import FIXED as FIXED_REF
from dualarm.core.reference import REFERENCE, reference_at
from dualarm.core.relative import relative_twist
from dualarm.core.types import FEEDBACK, FRAMES, PERIODIC, STATE_SIZE

LANES = 64
"""Scenarios advanced together (one block of :func:`run_lanes`)."""

ALIGN = 64
"""Bytes: the lanes of every row start on a boundary of a 512-bit vector (and cache line)."""

COLUMNS = LANES + ALIGN // 8
"""Columns of the work array: room to start lane 0 on an aligned column (rows are
``8 COLUMNS = 576`` bytes apart, a multiple of :data:`ALIGN`)."""

NPAR = 43
"""Per-lane parameters, rows ``P`` of the work array: ``p_d`` (0-2), ``Q_d`` (3-6), ``Kp``
(7-9), ``Kw`` (10-12), periodic amplitude (13-18), then per law (translation 19-22, rotation
23-26) kind, gamma, k, use_abs, then compensate_p, compensate_w (27-28; flags as 0/1), the
relative task's kind (29), feedback gain ``Kr`` (30-35), offset (36-38) and ``Q_rd`` (39-42)."""

ROWS = {
    "X": (0, 16),  # state x(t)
    "XT": (16, 16),  # the stage's state
    "K1": (32, 16),  # RK4 slopes
    "K2": (48, 16),
    "K3": (64, 16),
    "P": (80, NPAR),  # parameters
    "IAE": (123, 2),  # metric accumulators, position and orientation
    "SET": (125, 2),
    "PREV": (127, 2),
    "THR": (129, 2),
    "AMIN": (131, 2),  # alpha_p, alpha_w
    "AMAX": (133, 2),
    "AFIN": (135, 2),
    "V0": (137, 1),
    "VF": (138, 1),
    "VPREV": (139, 1),
    "VMAX": (140, 1),
    "BOUND": (141, 1),  # divergence bound on |e_p|
    "DONE": (142, 1),  # steps taken
    "ALIVE": (143, 1),  # 1 while the run goes on
    "DIV": (144, 1),  # 1 if the run diverged
    "W": (145, 1),  # periodic task: 2 pi f
    "CH": (146, 1),  # cos, sin of w dt / 2
    "SH": (147, 1),
    "PH": (148, 1),  # phase
    "CS": (149, 1),  # cos, sin of w t + phase
    "SN": (150, 1),
    "DT": (151, 1),
    "NS": (152, 1),  # steps asked
    "DT6": (153, 1),  # dt / 6, the RK4 weight (divided once, not at every step)
    "G": (154, 13),  # the goal at the stage's time: p_d (3), Q_d (4), v_d (3), omega_d (3)
}
"""Rows of the lane-minor work array: name -> (first row, count)."""

NROWS = 167

# the first row of each block, as constants the compiler folds into the addresses
_X, _XT, _K1, _K2, _K3, _P = (ROWS[k][0] for k in ("X", "XT", "K1", "K2", "K3", "P"))
_IAE, _SET, _PREV, _THR, _AMIN, _AMAX, _AFIN = (
    ROWS[k][0] for k in ("IAE", "SET", "PREV", "THR", "AMIN", "AMAX", "AFIN"))
_V0, _VF, _VPREV, _VMAX, _BOUND, _DONE, _ALIVE, _DIV = (
    ROWS[k][0] for k in ("V0", "VF", "VPREV", "VMAX", "BOUND", "DONE", "ALIVE", "DIV"))
_W, _CH, _SH, _PH, _CS, _SN, _DT, _NS, _DT6 = (
    ROWS[k][0] for k in ("W", "CH", "SH", "PH", "CS", "SN", "DT", "NS", "DT6"))
_G = ROWS["G"][0]
_REL = _P + 29  # the relative task's kind
_R = _P + 30  # the feedback task's parameters


@jit(inline="always")
def _relative_twist(prm, rp, f, p1, u1, p2, u2):  # type: ignore[no-untyped-def]
    """``v_rd`` of the lane's relative task (:func:`dualarm.core.relative.relative_twist`).

    ``prm[13:19]``: the periodic amplitude, ``prm[29]`` the task's kind; ``rp``: the feedback
    task's ``Kr`` (0-5), offset (6-8) and ``Q_rd`` (9-12). A ``GIVEN`` task has ``v_rd = 0``
    here, as in the one-scenario kernel's metrics-only batches.
    """
    lin, ang, _, _ = relative_twist(
        prm[29], True, f, (prm[13], prm[14], prm[15], prm[16], prm[17], prm[18]),
        (rp[0], rp[1], rp[2], rp[3], rp[4], rp[5]), (rp[6], rp[7], rp[8]),
        (rp[9], rp[10], rp[11], rp[12]), p1, u1, p2, u2, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    return lin, ang


@jit
def _eval_lane(x, prm, rp, g, f):  # type: ignore[no-untyped-def]
    """Controller and ``x_dot`` at the state tuple ``x`` (16), parameters ``prm``, ``rp``.

    ``prm``: the first 30 parameter rows, ``rp``: the feedback task's 13 (two tuples, as
    numba builds tuples of more than 30 items through a list, which it cannot compile here);
    ``g``: the goal at this stage's time (13: ``p_d``, ``Q_d``, ``v_d``, ``omega_d``, the
    rows ``G``); ``f``: the periodic factor ``2 pi f cos(2 pi f t + phase)``. Returns
    ``(dx (16), e_p, Q_e, alpha_p, alpha_w)``.
    """
    u1 = qnormalize((x[3], x[4], x[5], x[6]))
    u2 = qnormalize((x[10], x[11], x[12], x[13]))
    p1 = (x[0], x[1], x[2])
    p2 = (x[7], x[8], x[9])
    lin, ang = _relative_twist(prm, rp, f, p1, u1, p2, u2)
    kind_p = int(prm[19])
    kind_w = int(prm[23])
    v1l, v1w, v2l, v2w, e_p, q_e, c_p, c_w, a_p, a_w, _ = pose_command(
        True, (g[0], g[1], g[2]), (g[3], g[4], g[5], g[6]),
        (prm[7], prm[8], prm[9]), (prm[10], prm[11], prm[12]), kind_p, kind_w,
        prm[27] != 0.0, prm[28] != 0.0, p1, u1, p2, u2, x[14], x[15], lin, ang, True, False,
        None, (g[7], g[8], g[9]), (g[10], g[11], g[12]))
    d = pose_rates(True, (kind_p, prm[20], prm[21], prm[22] != 0.0),
                   (kind_w, prm[24], prm[25], prm[26] != 0.0), v1l, v1w, v2l, v2w, u1, u2,
                   a_p, a_w, c_p, c_w)
    dx = (d[0][0], d[0][1], d[0][2], d[1][0], d[1][1], d[1][2], d[1][3],
          d[2][0], d[2][1], d[2][2], d[3][0], d[3][1], d[3][2], d[3][3], d[4], d[5])
    return dx, e_p, q_e, a_p, a_w


@jit
def _stage1(x, prm, rp, g, f):  # type: ignore[no-untyped-def]
    """:func:`_eval_lane` plus the step's metric inputs ``(dx, |e_p|, |eps_e|, V, a_p, a_w)``.

    ``V = 1/2 |e_p|^2 + V_p(z_p) + 2 (1 - eta_e) + V_w(z_w)``, as in the one-scenario kernel.
    """
    dx, e, q_e, a_p, a_w = _eval_lane(x, prm, rp, g, f)
    err_p = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    err_w = math.sqrt(q_e[1] * q_e[1] + q_e[2] * q_e[2] + q_e[3] * q_e[3])
    v = 0.5 * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) \
        + L.lyapunov(int(prm[19]), prm[20], x[14], True)
    v += 2.0 * (1.0 - q_e[0]) + L.lyapunov(int(prm[23]), prm[24], x[15], True)
    return dx, err_p, err_w, v, a_p, a_w


@jit
def _axpy(x, h, k):  # type: ignore[no-untyped-def]
    """``x + h k`` of two 16-tuples."""
    return (x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3],
            x[4] + h * k[4], x[5] + h * k[5], x[6] + h * k[6], x[7] + h * k[7],
            x[8] + h * k[8], x[9] + h * k[9], x[10] + h * k[10], x[11] + h * k[11],
            x[12] + h * k[12], x[13] + h * k[13], x[14] + h * k[14], x[15] + h * k[15])


@jit
def _rk4_combine(x, c, k1, k2, k3, k4):  # type: ignore[no-untyped-def]
    """``x + c (k1 + 2 (k2 + k3) + k4)``, the two quaternions then renormalised."""
    y = (x[0] + c * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
         x[1] + c * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
         x[2] + c * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]),
         x[3] + c * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]),
         x[4] + c * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]),
         x[5] + c * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]),
         x[6] + c * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6]),
         x[7] + c * (k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7]),
         x[8] + c * (k1[8] + 2.0 * (k2[8] + k3[8]) + k4[8]),
         x[9] + c * (k1[9] + 2.0 * (k2[9] + k3[9]) + k4[9]),
         x[10] + c * (k1[10] + 2.0 * (k2[10] + k3[10]) + k4[10]),
         x[11] + c * (k1[11] + 2.0 * (k2[11] + k3[11]) + k4[11]),
         x[12] + c * (k1[12] + 2.0 * (k2[12] + k3[12]) + k4[12]),
         x[13] + c * (k1[13] + 2.0 * (k2[13] + k3[13]) + k4[13]),
         x[14] + c * (k1[14] + 2.0 * (k2[14] + k3[14]) + k4[14]),
         x[15] + c * (k1[15] + 2.0 * (k2[15] + k3[15]) + k4[15]))
    r1 = 1.0 / math.sqrt(y[3] ** 2 + y[4] ** 2 + y[5] ** 2 + y[6] ** 2)
    r2 = 1.0 / math.sqrt(y[10] ** 2 + y[11] ** 2 + y[12] ** 2 + y[13] ** 2)
    return (y[0], y[1], y[2], y[3] * r1, y[4] * r1, y[5] * r1, y[6] * r1, y[7], y[8], y[9],
            y[10] * r2, y[11] * r2, y[12] * r2, y[13] * r2, y[14], y[15])


@jit
def _parameters(scs, idx, A, o):  # type: ignore[no-untyped-def]
    """Fill the parameter rows of the work array ``A`` (lane ``j`` in column ``o + j``)."""
    for lane in range(idx.shape[0]):
        sc = scs[idx[lane]]
        j = o + np.uintp(lane)
        for i in range(3):
            A[_P + i, j] = sc.p_d[i]
            A[_P + 7 + i, j] = sc.kp[i]
            A[_P + 10 + i, j] = sc.kw[i]
            A[_P + 36 + i, j] = sc.offset[i]
        for i in range(4):
            A[_P + 3 + i, j] = sc.q_d[i]
            A[_P + 39 + i, j] = sc.q_rd[i]
        for i in range(3):  # the goal rows: the fixed goal, zero twist (moving: _goal_rows)
            A[_G + i, j] = sc.p_d[i]
        for i in range(4):
            A[_G + 3 + i, j] = sc.q_d[i]
        for i in range(6):
            A[_P + 13 + i, j] = sc.amplitude[i]
            A[_P + 30 + i, j] = sc.kr[i]
        for c in range(2):
            law = sc.law_p if c == 0 else sc.law_w
            A[_P + 19 + 4 * c, j] = law.kind
            A[_P + 20 + 4 * c, j] = law.gamma
            A[_P + 21 + 4 * c, j] = law.k
            A[_P + 22 + 4 * c, j] = 1.0 if law.use_abs else 0.0
        A[_P + 27, j] = 1.0 if sc.compensate_p else 0.0
        A[_P + 28, j] = 1.0 if sc.compensate_w else 0.0
        A[_REL, j] = sc.relative


@jit
def _moving_slots(scs, idx, dt):  # type: ignore[no-untyped-def]
    """The distinct ``(reference row, dt)`` pairs of the block's moving goals.

    Returns ``(rows, dts, slot)``: ``slot[lane]`` the pair's index, ``-1`` for a fixed goal.
    Lanes that share a path and a step share one evaluation of it per stage.
    """
    B = idx.shape[0]
    rows = np.zeros(B, np.int64)
    dts = np.zeros(B)
    slot = np.full(B, -1, np.int64)
    n = 0
    for lane in range(B):
        r = scs[idx[lane]].reference
        if r <= 0:
            continue
        h = dt[idx[lane]]
        k = 0
        while k < n and not (rows[k] == r and dts[k] == h):
            k += 1
        if k == n:
            rows[n] = r
            dts[n] = h
            n += 1
        slot[lane] = k
    return rows[:n], dts[:n], slot


@jit
def _goal_rows(scs, idx, refs, A, o, rows, dts, slot, s, stage):  # type: ignore[no-untyped-def]
    """The goal rows ``G`` of the moving lanes at step ``s``'s ``stage``.

    ``stage``: 0 at ``t``, 1 at ``t + dt/2``, 2 at ``t + dt``; the times and the sums of
    :func:`dualarm.core.loop.run` and :func:`dualarm.core.reference.goal_at`, so that the
    lanes see the one-scenario kernel's goal bit for bit. Each distinct path is evaluated
    once.
    """
    n = rows.shape[0]
    R = np.empty((n, 13))
    for k in range(n):
        h = dts[k]
        t = s * h
        if stage == 1:
            t = t + 0.5 * h
        elif stage == 2:
            t = t + h
        p, q, v, w = reference_at(refs[rows[k]], t)
        R[k, 0], R[k, 1], R[k, 2] = p
        R[k, 3], R[k, 4], R[k, 5], R[k, 6] = q
        R[k, 7], R[k, 8], R[k, 9] = v
        R[k, 10], R[k, 11], R[k, 12] = w
    for lane in range(idx.shape[0]):
        k = slot[lane]
        if k < 0:
            continue
        sc = scs[idx[lane]]
        j = o + np.uintp(lane)
        A[_G, j] = sc.p_d[0] + R[k, 0]
        A[_G + 1, j] = sc.p_d[1] + R[k, 1]
        A[_G + 2, j] = sc.p_d[2] + R[k, 2]
        qg = qmul((R[k, 3], R[k, 4], R[k, 5], R[k, 6]),
                  (sc.q_d[0], sc.q_d[1], sc.q_d[2], sc.q_d[3]))
        A[_G + 3, j], A[_G + 4, j], A[_G + 5, j], A[_G + 6, j] = qg
        ff = sc.feedforward_goal
        for i in range(6):
            A[_G + 7 + i, j] = R[k, 7 + i] if ff else 0.0


@jit
def _run_block(scs, idx, x0s, dt, steps, mets, refs):  # type: ignore[no-untyped-def]
    """RK4 runs of the records ``scs[idx]`` in lockstep; metrics into ``mets[idx]``.

    The metrics are those :func:`dualarm.core.loop.run` writes with no trajectory buffer.
    The tuples of loads and stores below are spelled out (see the module's docstring).
    ``refs``: the reference table the records' ``reference`` rows index (a moving goal:
    :func:`_goal_rows` refreshes the goal rows before each stage).
    """
    B = idx.shape[0]
    # one lane-minor work array, rows laid out in :data:`ROWS`: a single base pointer and
    # constant row offsets let LLVM prove the lanes independent without run-time checks
    A = np.zeros((NROWS, COLUMNS))
    # lane j in column o + j, o (0-7) such that column o starts on a 64-byte boundary: every
    # 8 lanes of a row are then one aligned 512-bit vector. numba aligns its arrays to 32
    # bytes only, and on half of the allocations every vector load and store of the lane
    # loops straddled two cache lines: the same kernel ran at 1.1e7 or at 1.5e7
    # scenario-steps/s depending on where its work array landed (measured). The column is
    # unsigned, so numba emits no negative-index wraparound, which would stop LLVM from
    # vectorising the loops.
    o = np.uintp((-(np.int64(A.ctypes.data) >> 3)) & (ALIGN // 8 - 1))
    _parameters(scs, idx, A, o)
    rows, dts, slot = _moving_slots(scs, idx, dt)
    moving = rows.shape[0] > 0
    smax = 0
    for lane in range(B):
        sc = scs[idx[lane]]
        j = o + np.uintp(lane)
        A[_VMAX, j] = -math.inf
        A[_ALIVE, j] = 1.0
        A[_DT, j] = dt[idx[lane]]
        A[_DT6, j] = dt[idx[lane]] / 6.0
        A[_NS, j] = steps[idx[lane]]
        smax = max(smax, steps[idx[lane]])
        A[_W, j] = 2.0 * math.pi * sc.frequency
        A[_CH, j] = math.cos(0.5 * A[_W, j] * A[_DT, j])
        A[_SH, j] = math.sin(0.5 * A[_W, j] * A[_DT, j])
        A[_PH, j] = sc.phase
        for i in range(STATE_SIZE):
            A[_X + i, j] = x0s[idx[lane], i]
    for s in range(smax + 1):
        if s % 1000 == 0:  # re-seed cos, sin of the periodic task (as the one-lane kernel)
            for lane in range(B):
                j = o + np.uintp(lane)
                if A[_REL, j] == PERIODIC:
                    t = s * A[_DT, j]
                    A[_CS, j] = math.cos(A[_W, j] * t + A[_PH, j])
                    A[_SN, j] = math.sin(A[_W, j] * t + A[_PH, j])
        # stage 1 at x(t): this step's metrics (the first step starts them), k1, x + dt/2 k1
        first = s == 0
        if moving:
            _goal_rows(scs, idx, refs, A, o, rows, dts, slot, s, 0)
        for lane in range(B):
            j = o + np.uintp(lane)
            x = (A[_X, j], A[_X + 1, j], A[_X + 2, j], A[_X + 3, j], A[_X + 4, j], A[_X + 5, j],
                A[_X + 6, j], A[_X + 7, j], A[_X + 8, j], A[_X + 9, j], A[_X + 10, j],
                A[_X + 11, j], A[_X + 12, j], A[_X + 13, j], A[_X + 14, j], A[_X + 15, j])
            prm = (A[_P, j], A[_P + 1, j], A[_P + 2, j], A[_P + 3, j], A[_P + 4, j], A[_P + 5, j],
                A[_P + 6, j], A[_P + 7, j], A[_P + 8, j], A[_P + 9, j], A[_P + 10, j],
                A[_P + 11, j], A[_P + 12, j], A[_P + 13, j], A[_P + 14, j], A[_P + 15, j],
                A[_P + 16, j], A[_P + 17, j], A[_P + 18, j], A[_P + 19, j], A[_P + 20, j],
                A[_P + 21, j], A[_P + 22, j], A[_P + 23, j], A[_P + 24, j], A[_P + 25, j],
                A[_P + 26, j], A[_P + 27, j], A[_P + 28, j], A[_P + 29, j])
            rp = (A[_R, j], A[_R + 1, j], A[_R + 2, j], A[_R + 3, j], A[_R + 4, j], A[_R + 5, j],
                A[_R + 6, j], A[_R + 7, j], A[_R + 8, j], A[_R + 9, j], A[_R + 10, j],
                A[_R + 11, j], A[_R + 12, j])
            g = (A[_G, j], A[_G + 1, j], A[_G + 2, j], A[_G + 3, j], A[_G + 4, j], A[_G + 5, j],
                 A[_G + 6, j], A[_G + 7, j], A[_G + 8, j], A[_G + 9, j], A[_G + 10, j],
                 A[_G + 11, j], A[_G + 12, j])
            dx, err_p, err_w, v, a_p, a_w = _stage1(x, prm, rp, g, A[_W, j] * A[_CS, j])
            live = A[_ALIVE, j] == 1.0  # at the first step every lane is
            upd = live and not first
            t = s * A[_DT, j]
            i0, s0 = channel_next(A[_IAE, j], A[_SET, j], A[_PREV, j], A[_THR, j], t,
                                  A[_DT, j], err_p)
            i1, s1 = channel_next(A[_IAE + 1, j], A[_SET + 1, j], A[_PREV + 1, j],
                                  A[_THR + 1, j], t, A[_DT, j], err_w)
            A[_IAE, j] = i0 if upd else A[_IAE, j]
            A[_IAE + 1, j] = i1 if upd else A[_IAE + 1, j]
            A[_SET, j] = (0.0 if err_p == 0.0 else -1.0) if first else (
                s0 if live else A[_SET, j])
            A[_SET + 1, j] = (0.0 if err_w == 0.0 else -1.0) if first else (
                s1 if live else A[_SET + 1, j])
            A[_THR, j] = SETTLING_FRACTION * err_p if first else A[_THR, j]
            A[_THR + 1, j] = SETTLING_FRACTION * err_w if first else A[_THR + 1, j]
            A[_AMIN, j] = min(A[_AMIN, j], a_p) if upd else (a_p if first else A[_AMIN, j])
            A[_AMAX, j] = max(A[_AMAX, j], a_p) if upd else (a_p if first else A[_AMAX, j])
            A[_AMIN + 1, j] = min(A[_AMIN + 1, j], a_w) if upd else (
                a_w if first else A[_AMIN + 1, j])
            A[_AMAX + 1, j] = max(A[_AMAX + 1, j], a_w) if upd else (
                a_w if first else A[_AMAX + 1, j])
            A[_VMAX, j] = max(A[_VMAX, j], v - A[_VPREV, j]) if upd else A[_VMAX, j]
            A[_V0, j] = v if first else A[_V0, j]
            A[_BOUND, j] = DIVERGENCE_FACTOR * max(1.0, err_p) if first else A[_BOUND, j]
            A[_PREV, j] = err_p if live else A[_PREV, j]
            A[_PREV + 1, j] = err_w if live else A[_PREV + 1, j]
            A[_AFIN, j] = a_p if live else A[_AFIN, j]
            A[_AFIN + 1, j] = a_w if live else A[_AFIN + 1, j]
            A[_VPREV, j] = v if live else A[_VPREV, j]
            A[_VF, j] = v if live else A[_VF, j]
            A[_DONE, j] = s if live else A[_DONE, j]
            bad = not (math.isfinite(v) and err_p <= A[_BOUND, j] and abs(a_p) <= ALPHA_BOUND
                       and abs(a_w) <= ALPHA_BOUND)
            A[_DIV, j] = 1.0 if (live and bad) else A[_DIV, j]
            A[_ALIVE, j] = 0.0 if (bad or s >= A[_NS, j]) else A[_ALIVE, j]
            xt = _axpy(x, 0.5 * A[_DT, j], dx)
            (A[_K1, j], A[_K1 + 1, j], A[_K1 + 2, j], A[_K1 + 3, j], A[_K1 + 4, j], A[_K1 + 5, j],
                A[_K1 + 6, j], A[_K1 + 7, j], A[_K1 + 8, j], A[_K1 + 9, j], A[_K1 + 10, j],
                A[_K1 + 11, j], A[_K1 + 12, j], A[_K1 + 13, j], A[_K1 + 14, j],
                A[_K1 + 15, j]) = dx
            (A[_XT, j], A[_XT + 1, j], A[_XT + 2, j], A[_XT + 3, j], A[_XT + 4, j], A[_XT + 5, j],
                A[_XT + 6, j], A[_XT + 7, j], A[_XT + 8, j], A[_XT + 9, j], A[_XT + 10, j],
                A[_XT + 11, j], A[_XT + 12, j], A[_XT + 13, j], A[_XT + 14, j],
                A[_XT + 15, j]) = xt
        if s == smax:
            break
        # stages 2 and 3 at t + dt/2, stage 4 at t + dt
        if moving:
            _goal_rows(scs, idx, refs, A, o, rows, dts, slot, s, 1)
        for lane in range(B):
            j = o + np.uintp(lane)
            cm = A[_CS, j] * A[_CH, j] - A[_SN, j] * A[_SH, j]
            x = (A[_XT, j], A[_XT + 1, j], A[_XT + 2, j], A[_XT + 3, j], A[_XT + 4, j],
                A[_XT + 5, j], A[_XT + 6, j], A[_XT + 7, j], A[_XT + 8, j], A[_XT + 9, j],
                A[_XT + 10, j], A[_XT + 11, j], A[_XT + 12, j], A[_XT + 13, j], A[_XT + 14, j],
                A[_XT + 15, j])
            prm = (A[_P, j], A[_P + 1, j], A[_P + 2, j], A[_P + 3, j], A[_P + 4, j], A[_P + 5, j],
                A[_P + 6, j], A[_P + 7, j], A[_P + 8, j], A[_P + 9, j], A[_P + 10, j],
                A[_P + 11, j], A[_P + 12, j], A[_P + 13, j], A[_P + 14, j], A[_P + 15, j],
                A[_P + 16, j], A[_P + 17, j], A[_P + 18, j], A[_P + 19, j], A[_P + 20, j],
                A[_P + 21, j], A[_P + 22, j], A[_P + 23, j], A[_P + 24, j], A[_P + 25, j],
                A[_P + 26, j], A[_P + 27, j], A[_P + 28, j], A[_P + 29, j])
            rp = (A[_R, j], A[_R + 1, j], A[_R + 2, j], A[_R + 3, j], A[_R + 4, j], A[_R + 5, j],
                A[_R + 6, j], A[_R + 7, j], A[_R + 8, j], A[_R + 9, j], A[_R + 10, j],
                A[_R + 11, j], A[_R + 12, j])
            g = (A[_G, j], A[_G + 1, j], A[_G + 2, j], A[_G + 3, j], A[_G + 4, j], A[_G + 5, j],
                 A[_G + 6, j], A[_G + 7, j], A[_G + 8, j], A[_G + 9, j], A[_G + 10, j],
                 A[_G + 11, j], A[_G + 12, j])
            dx, e, q_e, a_p, a_w = _eval_lane(x, prm, rp, g, A[_W, j] * cm)
            x = (A[_X, j], A[_X + 1, j], A[_X + 2, j], A[_X + 3, j], A[_X + 4, j], A[_X + 5, j],
                A[_X + 6, j], A[_X + 7, j], A[_X + 8, j], A[_X + 9, j], A[_X + 10, j],
                A[_X + 11, j], A[_X + 12, j], A[_X + 13, j], A[_X + 14, j], A[_X + 15, j])
            xt = _axpy(x, 0.5 * A[_DT, j], dx)
            (A[_K2, j], A[_K2 + 1, j], A[_K2 + 2, j], A[_K2 + 3, j], A[_K2 + 4, j], A[_K2 + 5, j],
                A[_K2 + 6, j], A[_K2 + 7, j], A[_K2 + 8, j], A[_K2 + 9, j], A[_K2 + 10, j],
                A[_K2 + 11, j], A[_K2 + 12, j], A[_K2 + 13, j], A[_K2 + 14, j],
                A[_K2 + 15, j]) = dx
            (A[_XT, j], A[_XT + 1, j], A[_XT + 2, j], A[_XT + 3, j], A[_XT + 4, j], A[_XT + 5, j],
                A[_XT + 6, j], A[_XT + 7, j], A[_XT + 8, j], A[_XT + 9, j], A[_XT + 10, j],
                A[_XT + 11, j], A[_XT + 12, j], A[_XT + 13, j], A[_XT + 14, j],
                A[_XT + 15, j]) = xt
        for lane in range(B):
            j = o + np.uintp(lane)
            cm = A[_CS, j] * A[_CH, j] - A[_SN, j] * A[_SH, j]
            sm = A[_SN, j] * A[_CH, j] + A[_CS, j] * A[_SH, j]
            x = (A[_XT, j], A[_XT + 1, j], A[_XT + 2, j], A[_XT + 3, j], A[_XT + 4, j],
                A[_XT + 5, j], A[_XT + 6, j], A[_XT + 7, j], A[_XT + 8, j], A[_XT + 9, j],
                A[_XT + 10, j], A[_XT + 11, j], A[_XT + 12, j], A[_XT + 13, j], A[_XT + 14, j],
                A[_XT + 15, j])
            prm = (A[_P, j], A[_P + 1, j], A[_P + 2, j], A[_P + 3, j], A[_P + 4, j], A[_P + 5, j],
                A[_P + 6, j], A[_P + 7, j], A[_P + 8, j], A[_P + 9, j], A[_P + 10, j],
                A[_P + 11, j], A[_P + 12, j], A[_P + 13, j], A[_P + 14, j], A[_P + 15, j],
                A[_P + 16, j], A[_P + 17, j], A[_P + 18, j], A[_P + 19, j], A[_P + 20, j],
                A[_P + 21, j], A[_P + 22, j], A[_P + 23, j], A[_P + 24, j], A[_P + 25, j],
                A[_P + 26, j], A[_P + 27, j], A[_P + 28, j], A[_P + 29, j])
            rp = (A[_R, j], A[_R + 1, j], A[_R + 2, j], A[_R + 3, j], A[_R + 4, j], A[_R + 5, j],
                A[_R + 6, j], A[_R + 7, j], A[_R + 8, j], A[_R + 9, j], A[_R + 10, j],
                A[_R + 11, j], A[_R + 12, j])
            g = (A[_G, j], A[_G + 1, j], A[_G + 2, j], A[_G + 3, j], A[_G + 4, j], A[_G + 5, j],
                 A[_G + 6, j], A[_G + 7, j], A[_G + 8, j], A[_G + 9, j], A[_G + 10, j],
                 A[_G + 11, j], A[_G + 12, j])
            dx, e, q_e, a_p, a_w = _eval_lane(x, prm, rp, g, A[_W, j] * cm)
            x = (A[_X, j], A[_X + 1, j], A[_X + 2, j], A[_X + 3, j], A[_X + 4, j], A[_X + 5, j],
                A[_X + 6, j], A[_X + 7, j], A[_X + 8, j], A[_X + 9, j], A[_X + 10, j],
                A[_X + 11, j], A[_X + 12, j], A[_X + 13, j], A[_X + 14, j], A[_X + 15, j])
            xt = _axpy(x, A[_DT, j], dx)
            (A[_K3, j], A[_K3 + 1, j], A[_K3 + 2, j], A[_K3 + 3, j], A[_K3 + 4, j], A[_K3 + 5, j],
                A[_K3 + 6, j], A[_K3 + 7, j], A[_K3 + 8, j], A[_K3 + 9, j], A[_K3 + 10, j],
                A[_K3 + 11, j], A[_K3 + 12, j], A[_K3 + 13, j], A[_K3 + 14, j],
                A[_K3 + 15, j]) = dx
            (A[_XT, j], A[_XT + 1, j], A[_XT + 2, j], A[_XT + 3, j], A[_XT + 4, j], A[_XT + 5, j],
                A[_XT + 6, j], A[_XT + 7, j], A[_XT + 8, j], A[_XT + 9, j], A[_XT + 10, j],
                A[_XT + 11, j], A[_XT + 12, j], A[_XT + 13, j], A[_XT + 14, j],
                A[_XT + 15, j]) = xt
            A[_CS, j] = cm * A[_CH, j] - sm * A[_SH, j]
            A[_SN, j] = sm * A[_CH, j] + cm * A[_SH, j]
        if moving:
            _goal_rows(scs, idx, refs, A, o, rows, dts, slot, s, 2)
        for lane in range(B):
            j = o + np.uintp(lane)
            x = (A[_XT, j], A[_XT + 1, j], A[_XT + 2, j], A[_XT + 3, j], A[_XT + 4, j],
                A[_XT + 5, j], A[_XT + 6, j], A[_XT + 7, j], A[_XT + 8, j], A[_XT + 9, j],
                A[_XT + 10, j], A[_XT + 11, j], A[_XT + 12, j], A[_XT + 13, j], A[_XT + 14, j],
                A[_XT + 15, j])
            prm = (A[_P, j], A[_P + 1, j], A[_P + 2, j], A[_P + 3, j], A[_P + 4, j], A[_P + 5, j],
                A[_P + 6, j], A[_P + 7, j], A[_P + 8, j], A[_P + 9, j], A[_P + 10, j],
                A[_P + 11, j], A[_P + 12, j], A[_P + 13, j], A[_P + 14, j], A[_P + 15, j],
                A[_P + 16, j], A[_P + 17, j], A[_P + 18, j], A[_P + 19, j], A[_P + 20, j],
                A[_P + 21, j], A[_P + 22, j], A[_P + 23, j], A[_P + 24, j], A[_P + 25, j],
                A[_P + 26, j], A[_P + 27, j], A[_P + 28, j], A[_P + 29, j])
            rp = (A[_R, j], A[_R + 1, j], A[_R + 2, j], A[_R + 3, j], A[_R + 4, j], A[_R + 5, j],
                A[_R + 6, j], A[_R + 7, j], A[_R + 8, j], A[_R + 9, j], A[_R + 10, j],
                A[_R + 11, j], A[_R + 12, j])
            g = (A[_G, j], A[_G + 1, j], A[_G + 2, j], A[_G + 3, j], A[_G + 4, j], A[_G + 5, j],
                 A[_G + 6, j], A[_G + 7, j], A[_G + 8, j], A[_G + 9, j], A[_G + 10, j],
                 A[_G + 11, j], A[_G + 12, j])
            dx, e, q_e, a_p, a_w = _eval_lane(x, prm, rp, g, A[_W, j] * A[_CS, j])
            x = (A[_X, j], A[_X + 1, j], A[_X + 2, j], A[_X + 3, j], A[_X + 4, j], A[_X + 5, j],
                A[_X + 6, j], A[_X + 7, j], A[_X + 8, j], A[_X + 9, j], A[_X + 10, j],
                A[_X + 11, j], A[_X + 12, j], A[_X + 13, j], A[_X + 14, j], A[_X + 15, j])
            k1 = (A[_K1, j], A[_K1 + 1, j], A[_K1 + 2, j], A[_K1 + 3, j], A[_K1 + 4, j],
                A[_K1 + 5, j], A[_K1 + 6, j], A[_K1 + 7, j], A[_K1 + 8, j], A[_K1 + 9, j],
                A[_K1 + 10, j], A[_K1 + 11, j], A[_K1 + 12, j], A[_K1 + 13, j], A[_K1 + 14, j],
                A[_K1 + 15, j])
            k2 = (A[_K2, j], A[_K2 + 1, j], A[_K2 + 2, j], A[_K2 + 3, j], A[_K2 + 4, j],
                A[_K2 + 5, j], A[_K2 + 6, j], A[_K2 + 7, j], A[_K2 + 8, j], A[_K2 + 9, j],
                A[_K2 + 10, j], A[_K2 + 11, j], A[_K2 + 12, j], A[_K2 + 13, j], A[_K2 + 14, j],
                A[_K2 + 15, j])
            k3 = (A[_K3, j], A[_K3 + 1, j], A[_K3 + 2, j], A[_K3 + 3, j], A[_K3 + 4, j],
                A[_K3 + 5, j], A[_K3 + 6, j], A[_K3 + 7, j], A[_K3 + 8, j], A[_K3 + 9, j],
                A[_K3 + 10, j], A[_K3 + 11, j], A[_K3 + 12, j], A[_K3 + 13, j], A[_K3 + 14, j],
                A[_K3 + 15, j])
            y = _rk4_combine(x, A[_DT6, j], k1, k2, k3, dx)
            live = A[_ALIVE, j] == 1.0
            xn = (y[0] if live else x[0], y[1] if live else x[1], y[2] if live else x[2],
                  y[3] if live else x[3], y[4] if live else x[4], y[5] if live else x[5],
                  y[6] if live else x[6], y[7] if live else x[7], y[8] if live else x[8],
                  y[9] if live else x[9], y[10] if live else x[10], y[11] if live else x[11],
                  y[12] if live else x[12], y[13] if live else x[13],
                  y[14] if live else x[14], y[15] if live else x[15])
            (A[_X, j], A[_X + 1, j], A[_X + 2, j], A[_X + 3, j], A[_X + 4, j], A[_X + 5, j],
                A[_X + 6, j], A[_X + 7, j], A[_X + 8, j], A[_X + 9, j], A[_X + 10, j],
                A[_X + 11, j], A[_X + 12, j], A[_X + 13, j], A[_X + 14, j], A[_X + 15, j]) = xn
    for lane in range(B):
        m = mets[idx[lane]]
        j = o + np.uintp(lane)
        m.position.iae = A[_IAE, j]
        m.position.settling_time = A[_SET, j]
        m.position.final_error = A[_PREV, j]
        m.position.threshold = A[_THR, j]
        m.orientation.iae = A[_IAE + 1, j]
        m.orientation.settling_time = A[_SET + 1, j]
        m.orientation.final_error = A[_PREV + 1, j]
        m.orientation.threshold = A[_THR + 1, j]
        m.alpha_p_min = A[_AMIN, j]
        m.alpha_p_max = A[_AMAX, j]
        m.alpha_p_final = A[_AFIN, j]
        m.alpha_w_min = A[_AMIN + 1, j]
        m.alpha_w_max = A[_AMAX + 1, j]
        m.alpha_w_final = A[_AFIN + 1, j]
        m.V_initial = A[_V0, j]
        m.V_final = A[_VF, j]
        m.V_max_increase = A[_VMAX, j]
        m.steps = int(A[_DONE, j])
        m.samples = 0
        m.diverged = A[_DIV, j] == 1.0


@jit
def lane_eligible(scs):  # type: ignore[no-untyped-def]
    """``True`` for the records :func:`run_lanes` runs (the frame plant, the paper's split).

    A record with ``exact_rotation`` runs in the one-scenario kernel: the exact map's
    ``J_l`` coefficients take trigonometric calls, which would stop the lane loops from
    vectorising. So does a feedback task that feeds forward frame 1's motion (its offset
    term is not in the lanes' parameter rows), a record whose relative pose moves
    (``relative_reference``) and one whose goal is given per call (``reference = -1``). A
    goal moving along a row of the reference table runs here (its rows ``G``).
    """
    out = np.empty(scs.shape[0], np.bool_)
    for i in range(scs.shape[0]):
        out[i] = scs[i].plant == FRAMES and not scs[i].exact_rotation and not (
            scs[i].feedforward and scs[i].relative == FEEDBACK) and (
            scs[i].reference >= 0 and scs[i].relative_reference == 0)
    return out


@jit
def _lane_kernel(scs, idx, x0s, dt, steps, mets, refs):  # type: ignore[no-untyped-def]
    """:func:`_run_block` over the records ``idx`` in blocks of :data:`LANES`.

    Compiled by :func:`compiled` only: compiled by a first direct call, it would be compiled
    and cached without its stage functions inlined (right, but about 4x slower, until this
    file changes). Call :func:`run_lanes` or ``compiled()(...)``.
    """
    for b in range(0, idx.shape[0], LANES):
        _run_block(scs, idx[b:b + LANES], x0s, dt, steps, mets, refs)


def run_lanes(scs: Any, idx: Any, x0s: Any, dt: Any, steps: Any, mets: Any,
              refs: Any = None) -> None:
    """RK4 runs of the records ``scs[idx]``, :data:`LANES` at a time; metrics into ``mets[idx]``.

    The compiled lane kernel (:func:`compiled`, which compiles it on first use in the
    process, or loads it from numba's cache) on one thread, in one call that cannot be
    interrupted: :func:`run_sliced` cuts a batch into calls and runs them on threads.
    ``x0s[i]``, ``dt[i]`` (s), ``steps[i]``: record ``i``'s initial state, step and step
    count; ``refs``: the reference table of the records' ``reference`` rows (default: the
    fixed goal only, :func:`fixed_table`).
    """
    refs = fixed_table() if refs is None else refs
    _check_rows(scs, idx, refs)
    compiled()(scs, idx, x0s, dt, steps, mets, refs)


def _check_rows(scs: Any, idx: Any, refs: Any) -> None:
    """The records' ``reference`` rows are rows the lanes read (the kernel checks none).

    Row 0 is the fixed goal, rows 1 and up rows of ``refs``. A negative row (``-1``, a goal
    given per call) has no place in the lanes' parameter rows: such records run in the
    one-scenario kernel (:func:`lane_eligible` keeps them out); the kernel itself would
    silently hold the fixed goal instead.

    Raises:
        InvalidInputError: a row past the table's end, or a negative row.
    """
    if not len(idx):
        return
    rows = scs["reference"][idx]
    row, low = int(np.max(rows)), int(np.min(rows))
    if row < len(refs) and low >= 0:
        return
    from dualarm.errors import InvalidInputError

    if low < 0:
        raise InvalidInputError(
            f"a record's reference row {low} is negative (a goal given per call): the lanes "
            f"take rows 0 (the fixed goal) to {len(refs) - 1}; run such records through "
            f"dualarm.sim.run_records, which sends them to the one-scenario kernel")
    raise InvalidInputError(
        f"a record's reference row {row} is past the reference table (rows 0 to "
        f"{len(refs) - 1}): pass refs (dualarm.references.table)")


SLICE_WORK = 2_500_000
"""Scenario-steps (lanes x steps of their blocks) per compiled call of :func:`run_sliced`:
about 1 s on one core of a 2-core AVX2 EPYC (2.5e6 scenario-steps/s there), 0.2 s on the
AVX-512 machines. A compiled call cannot be interrupted; between two calls a
KeyboardInterrupt is raised."""


CALLS_PER_THREAD = 16
"""With several threads, a batch is cut into at least this many calls a thread (one block of
:data:`LANES` a call when it has fewer blocks), the calls' block counts differing by at most
one: a call costs microseconds to start, and a thread whose last call is done idles for at
most one call."""


def slices(idx: Any, steps: Any, work: int = SLICE_WORK) -> list[Any]:
    """``idx`` cut into consecutive runs of whole blocks of :data:`LANES` records.

    Each run holds about ``work`` scenario-steps (a block counts its lanes times its longest
    run, as it runs until that one ends), at least one block. The blocks are those
    :func:`run_lanes` forms on ``idx`` itself, so the results do not depend on the cut.
    """
    out = []
    start = acc = 0
    for b in range(0, len(idx), LANES):
        block = idx[b:b + LANES]
        acc += len(block) * int(steps[block].max())
        if acc >= work:
            out.append(idx[start:b + LANES])
            start, acc = b + LANES, 0
    if start < len(idx):
        out.append(idx[start:])
    return out


def run_sliced(scs: Any, idx: Any, x0s: Any, dt: Any, steps: Any, mets: Any,
               threads: int = 1, refs: Any = None) -> None:
    """:func:`run_lanes` on ``idx`` as compiled calls of about :data:`SLICE_WORK` each.

    ``threads = 1``: the calls one after another on this thread. More: on that many Python
    threads (the kernel releases the GIL), each taking the next call when it is done (at
    least :data:`CALLS_PER_THREAD` calls a thread, smaller ones if need be), so the threads
    stay busy: a thread that finishes its last call early idles for at most one call's
    time (a batch of 1,280 loops, 20 blocks, on 2 threads: 7 calls and 1.77-1.84x with the
    former cut of a quarter of a thread's share a call, 20 calls and 1.88-1.91x now;
    measured alternately). Every block
    is the one :func:`run_lanes` would run (same records, same order), so the results are
    the same for any ``threads``. A KeyboardInterrupt drops the calls not started and waits
    only for the running ones (one each thread). One kernel to compile instead of a second,
    ``prange`` version of it (which LLVM would optimise again in full: about two minutes of
    compilation per install).
    """
    from concurrent.futures import ThreadPoolExecutor

    if refs is None:
        refs = fixed_table()
    _check_rows(scs, idx, refs)  # before a first compilation, not after it
    kernel = compiled()
    parts = slices(idx, steps, SLICE_WORK)  # read at the call (tests cut finer)
    blocks = -(-len(idx) // LANES)
    want = min(blocks, CALLS_PER_THREAD * threads)
    if threads > 1 and len(parts) < want:  # enough calls that none waits long for the last
        parts = [idx[g[0] * LANES:(g[-1] + 1) * LANES]
                 for g in np.array_split(np.arange(blocks), want)]
    if threads < 2 or len(parts) < 2:
        for part in parts:
            kernel(scs, part, x0s, dt, steps, mets, refs)
        return
    with ThreadPoolExecutor(min(threads, len(parts))) as pool:
        futures = [pool.submit(kernel, scs, part, x0s, dt, steps, mets, refs)
                   for part in parts]
        try:
            for f in futures:
                f.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def fixed_table() -> Any:
    """A reference table of the fixed goal only (row 0), for records that do not move."""
    out = np.zeros(1, REFERENCE)
    out[0]["kind"] = FIXED_REF
    out[0]["count"] = 0
    return out


def _has_avx512() -> bool:
    try:
        return bool(llvm.get_host_cpu_features().get("avx512f", False))
    except Exception:  # noqa: BLE001 - a host llvmlite cannot describe: stay at the default
        return False


def _warm_up(kernel: Any) -> None:
    """Compile (or load from the cache) ``kernel`` on a one-record batch of the real types."""
    from dualarm.core.types import METRICS, SCENARIO

    rec = np.zeros(1, SCENARIO)
    rec[0]["plant"] = FRAMES
    rec[0]["q_d"][0] = 1.0
    x0 = np.zeros((1, STATE_SIZE))
    x0[0, 3] = x0[0, 10] = 1.0
    kernel(rec, np.zeros(1, np.int64), x0, np.full(1, 1e-3), np.zeros(1, np.int64),
           np.zeros(1, METRICS), fixed_table())


def compiled(kernel: Any = None) -> Any:
    """The lane kernel, compiled for this process (``kernel``: it, or :func:`run_lanes`).

    The first time in a process, the kernel is compiled (or loaded from numba's cache) on a
    one-record batch, with two LLVM options set for that compilation only (once per
    install: the result is cached) and reset after it. numba's compiler lock is held
    meanwhile, so no other thread compiles under them; the functions the kernel calls, if
    compiled then for the first time, are compiled (and cached) under them too, which
    changes their code's size, not their results:

    * ``--inline-threshold`` raised to :data:`INLINE_THRESHOLD`: the stage functions
      (:func:`_stage1`, :func:`_eval_lane`, :func:`_axpy`, :func:`_rk4_combine`) are typed by
      numba once each and inlined whole by LLVM into the lane loops, which then vectorise;
      numba's own inlining (``inline="always"``) typed the four stage bodies of
      :func:`_run_block` again each (56 s of numba typing, 3.5 s of LLVM; from an empty
      cache the kernel took 63-66 s before and 22-27 s now on a 2-core EPYC, at the same
      speed; ``benchmarks/bench_compile.py``). Compiled without the option (a direct first
      call of the dispatcher ``_lane_kernel``, which numba would then cache), the kernel is
      right but about 4x slower: :func:`run_lanes`, the public entry, always goes through
      here;
    * on a processor with AVX-512, ``--force-vector-width=8``: LLVM's cost model prefers
      256-bit vectors on these processors, while the lane loops, arithmetic only, run about
      1.4x faster at width 8 (measured: 129 -> 90 ns a step). LLVM's note about the few small
      loops that cannot take the forced width (the parameter copies) is dropped from stderr,
      any other output is passed on.
    """
    if kernel is None or kernel is run_lanes:
        kernel = _lane_kernel
    if kernel.signatures:
        return kernel
    with _COMPILING:  # one thread compiles; the others wait and then find it compiled
        if not kernel.signatures:
            _compile(kernel)
    return kernel


_COMPILING = threading.Lock()

INLINE_THRESHOLD = 1_000_000
"""LLVM's inlining threshold while :func:`compiled` compiles the lane kernel: above the cost
of any of its stage functions, so that every call in the lane loops is inlined."""


def _default_inline_threshold() -> int:
    """LLVM's default inlining threshold at numba's optimisation level (250 at ``-O3``).

    What the option is reset to: once set, LLVM uses the option's value instead of the one it
    derives from the optimisation level, for every later compilation in the process.
    """
    from numba.core import config

    try:
        level = int(getattr(config, "OPT", 3))
    except (TypeError, ValueError):  # numba's opt-level object of an unusual setting
        level = 3
    return 250 if level > 2 else 225


def _compile(kernel: Any) -> None:
    """:func:`compiled`'s work: the warm-up call under the LLVM options it describes."""
    import os
    import sys

    from numba.core.compiler_lock import global_compiler_lock

    try:
        usable = sys.stderr is not None and os.fstat(2) is not None
    except OSError:
        usable = False
    wide = _has_avx512() and usable
    with global_compiler_lock:  # re-entrant: the warm-up's compilation takes it again
        _compile_under_options(kernel, wide)


def _compile_under_options(kernel: Any, wide: bool) -> None:
    """The warm-up call with the raised inlining threshold (and, ``wide``, width 8)."""
    import os
    import sys
    import tempfile

    llvm.set_option("dualarm", f"--inline-threshold={INLINE_THRESHOLD}")
    try:
        if not wide:
            _warm_up(kernel)
            return
        sys.stderr.flush()
        saved = os.dup(2)
        with tempfile.TemporaryFile() as tmp:
            os.dup2(tmp.fileno(), 2)
            llvm.set_option("dualarm", "--force-vector-width=8")
            try:
                _warm_up(kernel)
            finally:
                llvm.set_option("dualarm", "--force-vector-width=0")
                os.dup2(saved, 2)
                os.close(saved)
                tmp.seek(0)
                rest = [ln for ln in tmp.read().decode(errors="replace").splitlines()
                        if "loop not vectorized" not in ln]
                if rest:  # anything else written meanwhile (also when compiling failed)
                    print("\n".join(rest), file=sys.stderr)
    finally:
        llvm.set_option("dualarm", f"--inline-threshold={_default_inline_threshold()}")
