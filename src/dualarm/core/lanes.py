"""Many task-space scenarios in lockstep: the RK4 loop of :mod:`dualarm.core.loop` over lanes.

The one-scenario kernel (:func:`dualarm.core.loop.run`) is a chain of dependent square roots
and divisions: one scenario at a time, the processor mostly waits. Here a block of
:data:`LANES` scenarios advances together, each stage of each step being one loop over the
lanes, with the state, the stage slopes and the parameters stored lane-minor
(``X[component, lane]``). The loop body is the same composition of the same primitives
(:func:`~dualarm.core.loop.pose_command`, :func:`~dualarm.core.loop.pose_rates`, the laws'
``sigmoid`` and Lyapunov terms, :func:`~dualarm.core.metrics.channel_next`), inlined and
free of library calls, so LLVM runs it on several lanes per instruction (AVX2/AVX-512) and
overlaps independent lanes. Every operation is the one of the one-scenario kernel, in the
same order, except the barrier law's ``exp``/``log1p`` (call-free versions within 2 and 5 ulp
of the C library's, which is faster one value at a time): the metrics agree with
:func:`dualarm.core.loop.run` to about 1e-13 relative (``V_max_increase``, a difference of
nearly equal values, to about 1e-14 of ``V``; a test checks both), and bit for bit for every
run without a barrier law.

Why the loads and stores are spelled out: numba counts references around every array handed
to a function, inlined or not, and a reference-count call in a loop stops LLVM from
vectorising it. So the lane loops index the arrays themselves and hand the inlined functions
plain tuples of numbers only.

Scope: RK4, metrics only (no trajectory), the frame plant, and relative tasks ``PERIODIC``
or ``GIVEN`` (zero ``v_rd``); :func:`dualarm.sim.run_records` sends the other records to the
one-scenario kernel. A lane whose run diverges or ends is frozen (masked), where the
one-scenario kernel stops.
"""

from __future__ import annotations

import math
from typing import Any

import llvmlite.binding as llvm
import numpy as np
from numba import prange

from dualarm.core import laws as L
from dualarm.core.jit import jit
from dualarm.core.loop import ALPHA_BOUND, DIVERGENCE_FACTOR, pose_command, pose_rates
from dualarm.core.metrics import SETTLING_FRACTION, channel_next
from dualarm.core.quat import qnormalize
from dualarm.core.types import FEEDBACK, FRAMES, PERIODIC, STATE_SIZE

LANES = 64
"""Scenarios advanced together by one call of :func:`run_block`."""

ROWS = {
    "X": (0, 16),
    "XT": (16, 16),
    "K1": (32, 16),
    "K2": (48, 16),
    "K3": (64, 16),
    "P": (80, 30),
    "IAE": (110, 2),
    "SET": (112, 2),
    "PREV": (114, 2),
    "THR": (116, 2),
    "AMIN": (118, 2),
    "AMAX": (120, 2),
    "AFIN": (122, 2),
    "V0": (124, 1),
    "VF": (125, 1),
    "VPREV": (126, 1),
    "VMAX": (127, 1),
    "BOUND": (128, 1),
    "DONE": (129, 1),
    "ALIVE": (130, 1),
    "DIV": (131, 1),
    "W": (132, 1),
    "CH": (133, 1),
    "SH": (134, 1),
    "PH": (135, 1),
    "CS": (136, 1),
    "SN": (137, 1),
    "DT": (138, 1),
    "NS": (139, 1),
}
"""Rows of the lane-minor work array: name -> (first row, count)."""

NROWS = 140

NPAR = 30
"""Per-lane parameters, rows of ``P``: ``p_d`` (0-2), ``Q_d`` (3-6), ``Kp`` (7-9), ``Kw``
(10-12), periodic amplitude (13-18), then per law (translation 19-22, rotation 23-26) kind,
gamma, k, use_abs, then compensate_p, compensate_w, periodic (27-29); flags as 0/1."""


@jit(inline="always")
def _eval_lane(x, prm, f):  # type: ignore[no-untyped-def]
    """Controller and ``x_dot`` at the state tuple ``x`` (16) with parameters ``prm`` (NPAR).

    ``f``: the periodic factor ``2 pi f cos(2 pi f t + phase)``. Returns
    ``(dx (16), e_p, Q_e, alpha_p, alpha_w)``.
    """
    u1 = qnormalize((x[3], x[4], x[5], x[6]))
    u2 = qnormalize((x[10], x[11], x[12], x[13]))
    if prm[29] != 0.0:
        lin = (prm[13] * f, prm[14] * f, prm[15] * f)
        ang = (prm[16] * f, prm[17] * f, prm[18] * f)
    else:
        lin = (0.0, 0.0, 0.0)
        ang = (0.0, 0.0, 0.0)
    kind_p = int(prm[19])
    kind_w = int(prm[23])
    v1l, v1w, v2l, v2w, e_p, q_e, c_p, c_w, a_p, a_w = pose_command(
        True, (prm[0], prm[1], prm[2]), (prm[3], prm[4], prm[5], prm[6]),
        (prm[7], prm[8], prm[9]), (prm[10], prm[11], prm[12]), kind_p, kind_w,
        prm[27] != 0.0, prm[28] != 0.0, (x[0], x[1], x[2]), u1, (x[7], x[8], x[9]), u2,
        x[14], x[15], lin, ang, True)
    d = pose_rates(True, (kind_p, prm[20], prm[21], prm[22] != 0.0),
                   (kind_w, prm[24], prm[25], prm[26] != 0.0), v1l, v1w, v2l, v2w, u1, u2,
                   a_p, a_w, c_p, c_w)
    dx = (d[0][0], d[0][1], d[0][2], d[1][0], d[1][1], d[1][2], d[1][3],
          d[2][0], d[2][1], d[2][2], d[3][0], d[3][1], d[3][2], d[3][3], d[4], d[5])
    return dx, e_p, q_e, a_p, a_w


@jit(inline="always")
def _stage1(x, prm, f):  # type: ignore[no-untyped-def]
    """:func:`_eval_lane` plus the step's metric inputs ``(dx, |e_p|, |eps_e|, V, a_p, a_w)``.

    ``V = 1/2 |e_p|^2 + V_p(z_p) + 2 (1 - eta_e) + V_w(z_w)``, as in the one-scenario kernel.
    """
    dx, e, q_e, a_p, a_w = _eval_lane(x, prm, f)
    err_p = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    err_w = math.sqrt(q_e[1] * q_e[1] + q_e[2] * q_e[2] + q_e[3] * q_e[3])
    v = 0.5 * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) \
        + L.lyapunov(int(prm[19]), prm[20], x[14], True)
    v += 2.0 * (1.0 - q_e[0]) + L.lyapunov(int(prm[23]), prm[24], x[15], True)
    return dx, err_p, err_w, v, a_p, a_w


@jit(inline="always")
def _axpy(x, h, k):  # type: ignore[no-untyped-def]
    """``x + h k`` of two 16-tuples."""
    return (x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3],
            x[4] + h * k[4], x[5] + h * k[5], x[6] + h * k[6], x[7] + h * k[7],
            x[8] + h * k[8], x[9] + h * k[9], x[10] + h * k[10], x[11] + h * k[11],
            x[12] + h * k[12], x[13] + h * k[13], x[14] + h * k[14], x[15] + h * k[15])


@jit(inline="always")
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
def _parameters(scs, idx, A):  # type: ignore[no-untyped-def]
    """Fill the parameter rows of the work array ``A`` from the records ``scs[idx[j]]``."""
    for j in range(idx.shape[0]):
        sc = scs[idx[j]]
        for i in range(3):
            A[80 + i, j] = sc.p_d[i]
            A[80 + 7 + i, j] = sc.kp[i]
            A[80 + 10 + i, j] = sc.kw[i]
        for i in range(4):
            A[80 + 3 + i, j] = sc.q_d[i]
        for i in range(6):
            A[80 + 13 + i, j] = sc.amplitude[i]
        for c in range(2):
            law = sc.law_p if c == 0 else sc.law_w
            A[80 + 19 + 4 * c, j] = law.kind
            A[80 + 20 + 4 * c, j] = law.gamma
            A[80 + 21 + 4 * c, j] = law.k
            A[80 + 22 + 4 * c, j] = 1.0 if law.use_abs else 0.0
        A[107, j] = 1.0 if sc.compensate_p else 0.0
        A[108, j] = 1.0 if sc.compensate_w else 0.0
        A[109, j] = 1.0 if sc.relative == PERIODIC else 0.0


@jit
def run_block(scs, idx, x0s, dt, steps, mets):  # type: ignore[no-untyped-def]
    """RK4 runs of the records ``scs[idx]`` in lockstep; metrics into ``mets[idx]``.

    The metrics are those :func:`dualarm.core.loop.run` writes with no trajectory buffer.
    """
    B = idx.shape[0]
    # one lane-minor work array, rows laid out in :data:`ROWS`: a single base pointer and
    # constant row offsets let LLVM prove the lanes independent without run-time checks
    A = np.zeros((NROWS, LANES))
    _parameters(scs, idx, A)
    for j in range(B):
        A[127, j] = -math.inf
        A[130, j] = 1.0
    smax = 0
    for j in range(B):
        sc = scs[idx[j]]
        A[138, j] = dt[idx[j]]
        A[139, j] = steps[idx[j]]
        smax = max(smax, steps[idx[j]])
        A[132, j] = 2.0 * math.pi * sc.frequency
        A[133, j] = math.cos(0.5 * A[132, j] * A[138, j])
        A[134, j] = math.sin(0.5 * A[132, j] * A[138, j])
        A[135, j] = sc.phase
        for i in range(STATE_SIZE):
            A[0 + i, j] = x0s[idx[j], i]
    for s in range(smax + 1):
        if s % 1000 == 0:  # re-seed cos, sin of the periodic task (as the one-lane kernel)
            for j in range(B):
                if A[109, j] != 0.0:
                    t = s * A[138, j]
                    A[136, j] = math.cos(A[132, j] * t + A[135, j])
                    A[137, j] = math.sin(A[132, j] * t + A[135, j])
        # stage 1 at x(t): this step's metrics, then k1 and x + dt/2 k1
        if s == 0:
            for j in range(B):
                x = (A[0, j], A[1, j], A[2, j], A[3, j], A[4, j], A[5, j], A[6, j], A[7, j],
                    A[8, j], A[9, j], A[10, j], A[11, j], A[12, j], A[13, j], A[14, j], A[15, j])
                prm = (A[80, j], A[81, j], A[82, j], A[83, j], A[84, j], A[85, j], A[86, j],
                A[87, j],
                    A[88, j], A[89, j], A[90, j], A[91, j], A[92, j], A[93, j], A[94, j], A[95, j],
                    A[96, j], A[97, j], A[98, j], A[99, j], A[100, j], A[101, j], A[102, j],
                    A[103, j],
                    A[104, j], A[105, j], A[106, j], A[107, j], A[108, j], A[109, j])
                dx, err_p, err_w, v, a_p, a_w = _stage1(x, prm, A[132, j] * A[136, j])
                A[116, j] = SETTLING_FRACTION * err_p
                A[117, j] = SETTLING_FRACTION * err_w
                A[112, j] = 0.0 if err_p == 0.0 else -1.0
                A[113, j] = 0.0 if err_w == 0.0 else -1.0
                A[118, j] = a_p
                A[120, j] = a_p
                A[119, j] = a_w
                A[121, j] = a_w
                A[124, j] = v
                A[128, j] = DIVERGENCE_FACTOR * max(1.0, err_p)
                A[114, j] = err_p
                A[115, j] = err_w
                A[122, j] = a_p
                A[123, j] = a_w
                A[126, j] = v
                A[125, j] = v
                bad = not (math.isfinite(v) and err_p <= A[128, j] and abs(a_p) <= ALPHA_BOUND
                           and abs(a_w) <= ALPHA_BOUND)
                A[131, j] = 1.0 if bad else 0.0
                A[130, j] = 0.0 if (bad or A[139, j] == 0.0) else 1.0
                xt = _axpy(x, 0.5 * A[138, j], dx)
                (A[32, j], A[33, j], A[34, j], A[35, j], A[36, j], A[37, j], A[38, j], A[39, j],
                    A[40, j], A[41, j], A[42, j], A[43, j], A[44, j], A[45, j], A[46, j],
                    A[47, j]) = dx
                (A[16, j], A[17, j], A[18, j], A[19, j], A[20, j], A[21, j], A[22, j], A[23, j],
                    A[24, j], A[25, j], A[26, j], A[27, j], A[28, j], A[29, j], A[30, j],
                    A[31, j]) = xt
        else:
            for j in range(B):
                x = (A[0, j], A[1, j], A[2, j], A[3, j], A[4, j], A[5, j], A[6, j], A[7, j],
                    A[8, j], A[9, j], A[10, j], A[11, j], A[12, j], A[13, j], A[14, j], A[15, j])
                prm = (A[80, j], A[81, j], A[82, j], A[83, j], A[84, j], A[85, j], A[86, j],
                A[87, j],
                    A[88, j], A[89, j], A[90, j], A[91, j], A[92, j], A[93, j], A[94, j], A[95, j],
                    A[96, j], A[97, j], A[98, j], A[99, j], A[100, j], A[101, j], A[102, j],
                    A[103, j],
                    A[104, j], A[105, j], A[106, j], A[107, j], A[108, j], A[109, j])
                dx, err_p, err_w, v, a_p, a_w = _stage1(x, prm, A[132, j] * A[136, j])
                live = A[130, j] == 1.0
                t = s * A[138, j]
                i0, s0 = channel_next(A[110, j], A[112, j], A[114, j], A[116, j], t, A[138, j],
                                      err_p)
                i1, s1 = channel_next(A[111, j], A[113, j], A[115, j], A[117, j], t, A[138, j],
                                      err_w)
                A[110, j] = i0 if live else A[110, j]
                A[112, j] = s0 if live else A[112, j]
                A[111, j] = i1 if live else A[111, j]
                A[113, j] = s1 if live else A[113, j]
                A[118, j] = min(A[118, j], a_p) if live else A[118, j]
                A[120, j] = max(A[120, j], a_p) if live else A[120, j]
                A[119, j] = min(A[119, j], a_w) if live else A[119, j]
                A[121, j] = max(A[121, j], a_w) if live else A[121, j]
                A[127, j] = max(A[127, j], v - A[126, j]) if live else A[127, j]
                A[114, j] = err_p if live else A[114, j]
                A[115, j] = err_w if live else A[115, j]
                A[122, j] = a_p if live else A[122, j]
                A[123, j] = a_w if live else A[123, j]
                A[126, j] = v if live else A[126, j]
                A[125, j] = v if live else A[125, j]
                A[129, j] = s if live else A[129, j]
                bad = not (math.isfinite(v) and err_p <= A[128, j] and abs(a_p) <= ALPHA_BOUND
                           and abs(a_w) <= ALPHA_BOUND)
                A[131, j] = 1.0 if (live and bad) else A[131, j]
                A[130, j] = 0.0 if (bad or s >= A[139, j]) else A[130, j]
                xt = _axpy(x, 0.5 * A[138, j], dx)
                (A[32, j], A[33, j], A[34, j], A[35, j], A[36, j], A[37, j], A[38, j], A[39, j],
                    A[40, j], A[41, j], A[42, j], A[43, j], A[44, j], A[45, j], A[46, j],
                    A[47, j]) = dx
                (A[16, j], A[17, j], A[18, j], A[19, j], A[20, j], A[21, j], A[22, j], A[23, j],
                    A[24, j], A[25, j], A[26, j], A[27, j], A[28, j], A[29, j], A[30, j],
                    A[31, j]) = xt
        if s == smax:
            break
        # stages 2 and 3 at t + dt/2, stage 4 at t + dt
        for j in range(B):
            cm = A[136, j] * A[133, j] - A[137, j] * A[134, j]
            x = (A[16, j], A[17, j], A[18, j], A[19, j], A[20, j], A[21, j], A[22, j],
                A[23, j], A[24, j], A[25, j], A[26, j], A[27, j], A[28, j], A[29, j],
                A[30, j], A[31, j])
            prm = (A[80, j], A[81, j], A[82, j], A[83, j], A[84, j], A[85, j], A[86, j], A[87, j],
                A[88, j], A[89, j], A[90, j], A[91, j], A[92, j], A[93, j], A[94, j], A[95, j],
                A[96, j], A[97, j], A[98, j], A[99, j], A[100, j], A[101, j], A[102, j], A[103, j],
                A[104, j], A[105, j], A[106, j], A[107, j], A[108, j], A[109, j])
            dx, e, q_e, a_p, a_w = _eval_lane(x, prm, A[132, j] * cm)
            x = (A[0, j], A[1, j], A[2, j], A[3, j], A[4, j], A[5, j], A[6, j], A[7, j],
                A[8, j], A[9, j], A[10, j], A[11, j], A[12, j], A[13, j], A[14, j], A[15, j])
            xt = _axpy(x, 0.5 * A[138, j], dx)
            (A[48, j], A[49, j], A[50, j], A[51, j], A[52, j], A[53, j], A[54, j], A[55, j],
                A[56, j], A[57, j], A[58, j], A[59, j], A[60, j], A[61, j], A[62, j],
                A[63, j]) = dx
            (A[16, j], A[17, j], A[18, j], A[19, j], A[20, j], A[21, j], A[22, j], A[23, j],
                A[24, j], A[25, j], A[26, j], A[27, j], A[28, j], A[29, j], A[30, j],
                A[31, j]) = xt
        for j in range(B):
            cm = A[136, j] * A[133, j] - A[137, j] * A[134, j]
            sm = A[137, j] * A[133, j] + A[136, j] * A[134, j]
            x = (A[16, j], A[17, j], A[18, j], A[19, j], A[20, j], A[21, j], A[22, j],
                A[23, j], A[24, j], A[25, j], A[26, j], A[27, j], A[28, j], A[29, j],
                A[30, j], A[31, j])
            prm = (A[80, j], A[81, j], A[82, j], A[83, j], A[84, j], A[85, j], A[86, j], A[87, j],
                A[88, j], A[89, j], A[90, j], A[91, j], A[92, j], A[93, j], A[94, j], A[95, j],
                A[96, j], A[97, j], A[98, j], A[99, j], A[100, j], A[101, j], A[102, j], A[103, j],
                A[104, j], A[105, j], A[106, j], A[107, j], A[108, j], A[109, j])
            dx, e, q_e, a_p, a_w = _eval_lane(x, prm, A[132, j] * cm)
            x = (A[0, j], A[1, j], A[2, j], A[3, j], A[4, j], A[5, j], A[6, j], A[7, j],
                A[8, j], A[9, j], A[10, j], A[11, j], A[12, j], A[13, j], A[14, j], A[15, j])
            xt = _axpy(x, A[138, j], dx)
            (A[64, j], A[65, j], A[66, j], A[67, j], A[68, j], A[69, j], A[70, j], A[71, j],
                A[72, j], A[73, j], A[74, j], A[75, j], A[76, j], A[77, j], A[78, j],
                A[79, j]) = dx
            (A[16, j], A[17, j], A[18, j], A[19, j], A[20, j], A[21, j], A[22, j], A[23, j],
                A[24, j], A[25, j], A[26, j], A[27, j], A[28, j], A[29, j], A[30, j],
                A[31, j]) = xt
            A[136, j] = cm * A[133, j] - sm * A[134, j]
            A[137, j] = sm * A[133, j] + cm * A[134, j]
        for j in range(B):
            x = (A[16, j], A[17, j], A[18, j], A[19, j], A[20, j], A[21, j], A[22, j],
                A[23, j], A[24, j], A[25, j], A[26, j], A[27, j], A[28, j], A[29, j],
                A[30, j], A[31, j])
            prm = (A[80, j], A[81, j], A[82, j], A[83, j], A[84, j], A[85, j], A[86, j], A[87, j],
                A[88, j], A[89, j], A[90, j], A[91, j], A[92, j], A[93, j], A[94, j], A[95, j],
                A[96, j], A[97, j], A[98, j], A[99, j], A[100, j], A[101, j], A[102, j], A[103, j],
                A[104, j], A[105, j], A[106, j], A[107, j], A[108, j], A[109, j])
            dx, e, q_e, a_p, a_w = _eval_lane(x, prm, A[132, j] * A[136, j])
            x = (A[0, j], A[1, j], A[2, j], A[3, j], A[4, j], A[5, j], A[6, j], A[7, j],
                A[8, j], A[9, j], A[10, j], A[11, j], A[12, j], A[13, j], A[14, j], A[15, j])
            k1 = (A[32, j], A[33, j], A[34, j], A[35, j], A[36, j], A[37, j], A[38, j],
                A[39, j], A[40, j], A[41, j], A[42, j], A[43, j], A[44, j], A[45, j],
                A[46, j], A[47, j])
            k2 = (A[48, j], A[49, j], A[50, j], A[51, j], A[52, j], A[53, j], A[54, j],
                A[55, j], A[56, j], A[57, j], A[58, j], A[59, j], A[60, j], A[61, j],
                A[62, j], A[63, j])
            k3 = (A[64, j], A[65, j], A[66, j], A[67, j], A[68, j], A[69, j], A[70, j],
                A[71, j], A[72, j], A[73, j], A[74, j], A[75, j], A[76, j], A[77, j],
                A[78, j], A[79, j])
            y = _rk4_combine(x, A[138, j] / 6.0, k1, k2, k3, dx)
            live = A[130, j] == 1.0
            xn = (y[0] if live else x[0], y[1] if live else x[1], y[2] if live else x[2],
                  y[3] if live else x[3], y[4] if live else x[4], y[5] if live else x[5],
                  y[6] if live else x[6], y[7] if live else x[7], y[8] if live else x[8],
                  y[9] if live else x[9], y[10] if live else x[10], y[11] if live else x[11],
                  y[12] if live else x[12], y[13] if live else x[13],
                  y[14] if live else x[14], y[15] if live else x[15])
            (A[0, j], A[1, j], A[2, j], A[3, j], A[4, j], A[5, j], A[6, j], A[7, j], A[8, j],
                A[9, j], A[10, j], A[11, j], A[12, j], A[13, j], A[14, j], A[15, j]) = xn
    for j in range(B):
        m = mets[idx[j]]
        m.position.iae = A[110, j]
        m.position.settling_time = A[112, j]
        m.position.final_error = A[114, j]
        m.position.threshold = A[116, j]
        m.orientation.iae = A[111, j]
        m.orientation.settling_time = A[113, j]
        m.orientation.final_error = A[115, j]
        m.orientation.threshold = A[117, j]
        m.alpha_p_min = A[118, j]
        m.alpha_p_max = A[120, j]
        m.alpha_p_final = A[122, j]
        m.alpha_w_min = A[119, j]
        m.alpha_w_max = A[121, j]
        m.alpha_w_final = A[123, j]
        m.V_initial = A[124, j]
        m.V_final = A[125, j]
        m.V_max_increase = A[127, j]
        m.steps = int(A[129, j])
        m.samples = 0
        m.diverged = A[131, j] == 1.0


@jit
def lane_eligible(scs):  # type: ignore[no-untyped-def]
    """``True`` for the records :func:`run_block` runs (frame plant, no feedback task)."""
    out = np.empty(scs.shape[0], np.bool_)
    for i in range(scs.shape[0]):
        out[i] = scs[i].plant == FRAMES and scs[i].relative != FEEDBACK
    return out


@jit
def run_lanes(scs, idx, x0s, dt, steps, mets):  # type: ignore[no-untyped-def]
    """:func:`run_block` over the records ``idx`` in blocks of :data:`LANES`."""
    for b in range(0, idx.shape[0], LANES):
        run_block(scs, idx[b:b + LANES], x0s, dt, steps, mets)


@jit(parallel=True)
def run_lanes_parallel(scs, idx, x0s, dt, steps, mets):  # type: ignore[no-untyped-def]
    """:func:`run_lanes` with the blocks spread over numba's thread pool; same results."""
    nb = (idx.shape[0] + LANES - 1) // LANES
    for j in prange(nb):
        b = j * LANES
        run_block(scs, idx[b:min(b + LANES, idx.shape[0])], x0s, dt, steps, mets)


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
           np.zeros(1, METRICS))


def compiled(kernel: Any) -> Any:
    """``kernel`` (:func:`run_lanes` or :func:`run_lanes_parallel`), compiled for this process.

    The first time in a process, the kernel is compiled (or loaded from numba's cache) on a
    one-record batch. Where the processor has AVX-512 it is compiled with 8 lanes a vector:
    LLVM's cost model prefers 256-bit vectors on these processors, while the lane loops,
    arithmetic only, run about 1.4x faster at width 8 (measured: 129 -> 90 ns a step). The
    LLVM option is set only during that compilation (once per install: the result is cached)
    and reset after it, so no other code is affected; LLVM's note about the few small loops
    that cannot take the forced width (the parameter copies) is dropped from stderr, any
    other output is passed on.
    """
    if kernel.signatures:
        return kernel
    import os
    import sys
    import tempfile

    try:
        usable = sys.stderr is not None and os.fstat(2) is not None
    except OSError:
        usable = False
    if not (_has_avx512() and usable):
        _warm_up(kernel)
        return kernel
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
    return kernel
