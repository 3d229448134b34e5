"""Compiled (numba) fixed-step RK4 closed loops for the paper's task-space plants.

These kernels integrate exactly the same equations as :mod:`dualarm.sim` (which is the
readable numpy reference and is tested against them) with classical RK4 at a fixed step,
computing the metrics at full step resolution on the fly and storing a decimated
trajectory. Quaternions are integrated as 4-vectors and projected back to unit norm after
every step (projected RK4; the projection error is of the order of the local error).

Law codes: 0 fixed, 1 compensated, 2 asymmetric (laws 1/3), 3 barrier (laws 2/4, in
``z = logit(alpha)``). Relative codes: 0 feedback ``Kr [p1 + R1 off - p2; eps_r]``,
1 periodic ``A w cos(w t + phase)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

FIXED, COMPENSATED, ASYMMETRIC, BARRIER = 0, 1, 2, 3
FEEDBACK, PERIODIC = 0, 1


@njit(cache=True, inline="always")
def _alpha(code: int, z: float) -> float:
    if code == BARRIER:
        if z >= 0.0:
            return 1.0 / (1.0 + math.exp(-z))
        e = math.exp(z)
        return e / (1.0 + e)
    return z


@njit(cache=True, inline="always")
def _zrate(code: int, gamma: float, k: float, use_abs: bool, a: float, c: float) -> float:
    if code < ASYMMETRIC:
        return 0.0
    d = k + abs(c) if use_abs else k
    return gamma * (c - (a - 0.5) * d)


@njit(cache=True, inline="always")
def _lyap(code: int, gamma: float, z: float) -> float:
    if code == ASYMMETRIC:
        return 0.5 * (z - 0.5) ** 2 / gamma
    if code == BARRIER:
        az = abs(z)
        # 1/2 (softplus(z) + softplus(-z)) - log 2, overflow-free
        sp = az + 2.0 * math.log1p(math.exp(-az))
        return (0.5 * sp - math.log(2.0)) / gamma
    return 0.0


@njit(cache=True)
def _points_rhs(t, x, n, pd, kp, law, rel, relp, out):  # noqa: D103
    # x = [p1 (n), p2 (n), z]; law = (code, gamma, k, use_abs); relp: kr (n), offset (n)
    # for feedback, amplitude (n), frequency, phase for periodic
    code = int(law[0])
    z = x[2 * n]
    a = _alpha(code, z)
    c = 0.0
    if rel == PERIODIC:
        w = 2.0 * math.pi * relp[n]
        cs = w * math.cos(w * t + relp[n + 1])
    for i in range(n):
        pa = 0.5 * (x[i] + x[n + i])
        e = pd[i] - pa
        if rel == FEEDBACK:
            vr = relp[i] * (x[i] + relp[n + i] - x[n + i])
        else:
            vr = relp[i] * cs
        c += e * vr
        vad = kp[i] * e
        if code == COMPENSATED:
            vad -= (a - 0.5) * vr
        out[i] = vad - (1.0 - a) * vr
        out[n + i] = vad + a * vr
    out[2 * n] = _zrate(code, law[1], law[2], law[3] > 0.5, a, c)
    return c


@njit(cache=True)
def _points_diag(x, n, pd, law):  # noqa: D103
    e2 = 0.0
    for i in range(n):
        e = pd[i] - 0.5 * (x[i] + x[n + i])
        e2 += e * e
    z = x[2 * n]
    code = int(law[0])
    return math.sqrt(e2), _alpha(code, z), 0.5 * e2 + _lyap(code, law[1], z)


@njit(cache=True)
def simulate_points(x0, pd, kp, law, rel, relp, duration, dt, out_every):
    """RK4 closed loop of the n-D point pair; returns (traj, metrics).

    traj columns: t, p1 (n), p2 (n), alpha_p, |e_p|, V. metrics: settling, iae, final,
    a_min, a_max, a_final.
    """
    n = pd.shape[0]
    m = x0.shape[0]
    steps = int(round(duration / dt))
    n_out = steps // out_every + 1
    traj = np.empty((n_out, 4 + 2 * n))
    x = x0.copy()
    k1 = np.empty(m)
    k2 = np.empty(m)
    k3 = np.empty(m)
    k4 = np.empty(m)
    xt = np.empty(m)
    err, a, v = _points_diag(x, n, pd, law)
    thr = 0.02 * err
    settle = 0.0 if err == 0.0 else -1.0
    iae = 0.0
    amin = a
    amax = a
    j = 0
    for s in range(steps + 1):
        t = s * dt
        if s % out_every == 0:
            traj[j, 0] = t
            traj[j, 1:1 + 2 * n] = x[:2 * n]
            traj[j, 1 + 2 * n] = a
            traj[j, 2 + 2 * n] = err
            traj[j, 3 + 2 * n] = v
            j += 1
        if s == steps:
            break
        _points_rhs(t, x, n, pd, kp, law, rel, relp, k1)
        for i in range(m):
            xt[i] = x[i] + 0.5 * dt * k1[i]
        _points_rhs(t + 0.5 * dt, xt, n, pd, kp, law, rel, relp, k2)
        for i in range(m):
            xt[i] = x[i] + 0.5 * dt * k2[i]
        _points_rhs(t + 0.5 * dt, xt, n, pd, kp, law, rel, relp, k3)
        for i in range(m):
            xt[i] = x[i] + dt * k3[i]
        _points_rhs(t + dt, xt, n, pd, kp, law, rel, relp, k4)
        for i in range(m):
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        e_new, a, v = _points_diag(x, n, pd, law)
        iae += 0.5 * dt * (err + e_new)
        if thr > 0.0 and e_new >= thr:
            settle = -1.0
        elif settle < 0.0:
            settle = t + dt * (err - thr) / (err - e_new)
        err = e_new
        amin = min(amin, a)
        amax = max(amax, a)
    metrics = np.array([settle, iae, err, amin, amax, a])
    return traj, metrics


# --- frames ------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _qmul(a0, a1, a2, a3, b0, b1, b2, b3):
    return (
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    )


@njit(cache=True, inline="always")
def _qrot(q0, q1, q2, q3, v0, v1, v2):
    # v + 2 w (e x v) + 2 e x (e x v)
    t0 = 2.0 * (q2 * v2 - q3 * v1)
    t1 = 2.0 * (q3 * v0 - q1 * v2)
    t2 = 2.0 * (q1 * v1 - q2 * v0)
    return (
        v0 + q0 * t0 + q2 * t2 - q3 * t1,
        v1 + q0 * t1 + q3 * t0 - q1 * t2,
        v2 + q0 * t2 + q1 * t1 - q2 * t0,
    )


@njit(cache=True)
def _frames_common(x, pd, qd):  # noqa: D103
    # returns normalised q1, q2, e_p, Q_e (eta >= 0)
    n1 = math.sqrt(x[6] ** 2 + x[7] ** 2 + x[8] ** 2 + x[9] ** 2)
    n2 = math.sqrt(x[10] ** 2 + x[11] ** 2 + x[12] ** 2 + x[13] ** 2)
    a0, a1, a2, a3 = x[6] / n1, x[7] / n1, x[8] / n1, x[9] / n1
    b0, b1, b2, b3 = x[10] / n2, x[11] / n2, x[12] / n2, x[13] / n2
    # relative rotation r = q1^-1 q2, shortest path, half power sqrt(r) = (1 + r)/|1 + r|
    r0, r1, r2, r3 = _qmul(a0, -a1, -a2, -a3, b0, b1, b2, b3)
    if r0 < 0.0:
        r0, r1, r2, r3 = -r0, -r1, -r2, -r3
    r0 += 1.0
    nr = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
    h0, h1, h2, h3 = _qmul(a0, a1, a2, a3, r0 / nr, r1 / nr, r2 / nr, r3 / nr)
    e0, e1, e2, e3 = _qmul(qd[0], qd[1], qd[2], qd[3], h0, -h1, -h2, -h3)
    if e0 < 0.0:
        e0, e1, e2, e3 = -e0, -e1, -e2, -e3
    ep0 = pd[0] - 0.5 * (x[0] + x[3])
    ep1 = pd[1] - 0.5 * (x[1] + x[4])
    ep2 = pd[2] - 0.5 * (x[2] + x[5])
    return (a0, a1, a2, a3), (b0, b1, b2, b3), (ep0, ep1, ep2), (e0, e1, e2, e3)


@njit(cache=True)
def _frames_rhs(t, x, pd, qd, kp, kw, lawp, laww, rel, relp, out):  # noqa: D103
    qa, qb, ep, qe = _frames_common(x, pd, qd)
    zp = x[14]
    zw = x[15]
    cp_code = int(lawp[0])
    cw_code = int(laww[0])
    ap = _alpha(cp_code, zp)
    aw = _alpha(cw_code, zw)
    if rel == FEEDBACK:
        # relp = kr (6), offset (3), q_rd (4)
        o0, o1, o2 = _qrot(qa[0], qa[1], qa[2], qa[3], relp[6], relp[7], relp[8])
        s0, s1, s2, s3 = _qmul(qa[0], qa[1], qa[2], qa[3], relp[9], relp[10], relp[11],
                               relp[12])
        f0, f1, f2, f3 = _qmul(s0, s1, s2, s3, qb[0], -qb[1], -qb[2], -qb[3])
        sg = 1.0 if f0 >= 0.0 else -1.0
        r0 = relp[0] * (x[0] + o0 - x[3])
        r1 = relp[1] * (x[1] + o1 - x[4])
        r2 = relp[2] * (x[2] + o2 - x[5])
        r3 = relp[3] * sg * f1
        r4 = relp[4] * sg * f2
        r5 = relp[5] * sg * f3
    else:
        w = 2.0 * math.pi * relp[6]
        cs = w * math.cos(w * t + relp[7])
        r0, r1, r2 = relp[0] * cs, relp[1] * cs, relp[2] * cs
        r3, r4, r5 = relp[3] * cs, relp[4] * cs, relp[5] * cs
    cp = ep[0] * r0 + ep[1] * r1 + ep[2] * r2
    cw = qe[1] * r3 + qe[2] * r4 + qe[3] * r5
    # translation: v1 = v_ad - (1 - a) v_r, v2 = v_ad + a v_r (written into out directly)
    cpp = (ap - 0.5) if cp_code == COMPENSATED else 0.0
    cww = (aw - 0.5) if cw_code == COMPENSATED else 0.0
    out[0] = kp[0] * ep[0] - cpp * r0 - (1.0 - ap) * r0
    out[1] = kp[1] * ep[1] - cpp * r1 - (1.0 - ap) * r1
    out[2] = kp[2] * ep[2] - cpp * r2 - (1.0 - ap) * r2
    out[3] = kp[0] * ep[0] - cpp * r0 + ap * r0
    out[4] = kp[1] * ep[1] - cpp * r1 + ap * r1
    out[5] = kp[2] * ep[2] - cpp * r2 + ap * r2
    wa0 = kw[0] * qe[1] - cww * r3
    wa1 = kw[1] * qe[2] - cww * r4
    wa2 = kw[2] * qe[3] - cww * r5
    w10, w11, w12 = wa0 - (1.0 - aw) * r3, wa1 - (1.0 - aw) * r4, wa2 - (1.0 - aw) * r5
    w20, w21, w22 = wa0 + aw * r3, wa1 + aw * r4, wa2 + aw * r5
    d0, d1, d2, d3 = _qmul(0.0, w10, w11, w12, qa[0], qa[1], qa[2], qa[3])
    out[6], out[7], out[8], out[9] = 0.5 * d0, 0.5 * d1, 0.5 * d2, 0.5 * d3
    d0, d1, d2, d3 = _qmul(0.0, w20, w21, w22, qb[0], qb[1], qb[2], qb[3])
    out[10], out[11], out[12], out[13] = 0.5 * d0, 0.5 * d1, 0.5 * d2, 0.5 * d3
    out[14] = _zrate(cp_code, lawp[1], lawp[2], lawp[3] > 0.5, ap, cp)
    out[15] = _zrate(cw_code, laww[1], laww[2], laww[3] > 0.5, aw, cw)


@njit(cache=True)
def _frames_diag(x, pd, qd, lawp, laww):  # noqa: D103
    qa, qb, ep, qe = _frames_common(x, pd, qd)
    e_p = math.sqrt(ep[0] ** 2 + ep[1] ** 2 + ep[2] ** 2)
    ne = math.sqrt(qe[1] ** 2 + qe[2] ** 2 + qe[3] ** 2)
    ang = 2.0 * math.atan2(ne, qe[0])
    ap = _alpha(int(lawp[0]), x[14])
    aw = _alpha(int(laww[0]), x[15])
    v = (0.5 * e_p * e_p + 2.0 * (1.0 - qe[0]) + _lyap(int(lawp[0]), lawp[1], x[14])
         + _lyap(int(laww[0]), laww[1], x[15]))
    return e_p, ne, ang, ap, aw, v


@njit(cache=True)
def simulate_frames(x0, pd, qd, kp, kw, lawp, laww, rel, relp, duration, dt, out_every):
    """RK4 closed loop of two rigid frames; returns (traj, metrics).

    traj columns: t, p1 (3), p2 (3), q1 (4), q2 (4), a_p, a_w, |e_p|, |eps_e|, angle, V.
    metrics: settle_p, iae_p, final_p, settle_w, iae_w, final_w, ap min/max/final,
    aw min/max/final (settling time -1 when not settled at T).
    """
    m = 16
    steps = int(round(duration / dt))
    n_out = steps // out_every + 1
    traj = np.empty((n_out, 21))
    x = x0.copy()
    k1 = np.empty(m)
    k2 = np.empty(m)
    k3 = np.empty(m)
    k4 = np.empty(m)
    xt = np.empty(m)
    ep, ew, ang, ap, aw, v = _frames_diag(x, pd, qd, lawp, laww)
    thr_p = 0.02 * ep
    thr_w = 0.02 * ew
    st_p = 0.0 if ep == 0.0 else -1.0
    st_w = 0.0 if ew == 0.0 else -1.0
    iae_p = 0.0
    iae_w = 0.0
    stats = np.array([ap, ap, aw, aw])
    j = 0
    for s in range(steps + 1):
        t = s * dt
        if s % out_every == 0:
            traj[j, 0] = t
            traj[j, 1:15] = x[:14]
            traj[j, 15] = ap
            traj[j, 16] = aw
            traj[j, 17] = ep
            traj[j, 18] = ew
            traj[j, 19] = ang
            traj[j, 20] = v
            j += 1
        if s == steps:
            break
        _frames_rhs(t, x, pd, qd, kp, kw, lawp, laww, rel, relp, k1)
        for i in range(m):
            xt[i] = x[i] + 0.5 * dt * k1[i]
        _frames_rhs(t + 0.5 * dt, xt, pd, qd, kp, kw, lawp, laww, rel, relp, k2)
        for i in range(m):
            xt[i] = x[i] + 0.5 * dt * k2[i]
        _frames_rhs(t + 0.5 * dt, xt, pd, qd, kp, kw, lawp, laww, rel, relp, k3)
        for i in range(m):
            xt[i] = x[i] + dt * k3[i]
        _frames_rhs(t + dt, xt, pd, qd, kp, kw, lawp, laww, rel, relp, k4)
        for i in range(m):
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        for b in (6, 10):
            nq = math.sqrt(x[b] ** 2 + x[b + 1] ** 2 + x[b + 2] ** 2 + x[b + 3] ** 2)
            for i in range(4):
                x[b + i] /= nq
        ep_n, ew_n, ang, ap, aw, v = _frames_diag(x, pd, qd, lawp, laww)
        iae_p += 0.5 * dt * (ep + ep_n)
        iae_w += 0.5 * dt * (ew + ew_n)
        if thr_p > 0.0 and ep_n >= thr_p:
            st_p = -1.0
        elif st_p < 0.0:
            st_p = t + dt * (ep - thr_p) / (ep - ep_n)
        if thr_w > 0.0 and ew_n >= thr_w:
            st_w = -1.0
        elif st_w < 0.0:
            st_w = t + dt * (ew - thr_w) / (ew - ew_n)
        ep, ew = ep_n, ew_n
        stats[0] = min(stats[0], ap)
        stats[1] = max(stats[1], ap)
        stats[2] = min(stats[2], aw)
        stats[3] = max(stats[3], aw)
    metrics = np.array([st_p, iae_p, ep, st_w, iae_w, ew, stats[0], stats[1], ap,
                        stats[2], stats[3], aw])
    return traj, metrics
