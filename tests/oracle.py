"""Independent reference implementation of the task-space closed loop (numpy / scipy only).

Written from the equations of ``docs/math.md``, not from the package: nothing here imports
``dualarm``. It is deliberately plain and slow (small numpy arrays, trigonometric Exp/Log,
``scipy.integrate.solve_ivp``), so that an agreement with the compiled core is evidence that
both implement the same mathematics.

Conventions (docs/math.md#conventions): quaternions ``(w, x, y, z)``, Hamilton product,
world-frame twists ``[p_dot; omega]``, ``Q_dot = 1/2 [0, omega] (x) Q``.

Closed loop at one instant:

* CTS frame ``p_a = (p1 + p2)/2``, ``Q_a = Q1 (x) Exp(Log(Q_r)/2)``, ``Q_r = Q1^-1 (x) Q2``
  flipped to ``w >= 0`` (shortest path);
* errors ``e_p = p_d - p_a``, ``Q_e = Q_d (x) Q_a^-1`` flipped to ``eta_e >= 0``;
* relative task: feedback (points ``Kr (p1 + offset - p2)``; frames
  ``Kr [p1 + R1 offset - p2; eps_r]``, ``eps_r`` the vector part of
  ``Q1 (x) Q_rd (x) Q2^-1`` flipped to ``w >= 0``, ``Q_rd`` normalised) or periodic
  (``A 2 pi f cos(2 pi f t + phase)``);
* couplings ``c_p = e_p . p_rd``, ``c_w = eps_e . w_rd``;
* absolute command ``K e`` (``- (alpha - 1/2) v_rd`` when the channel is compensated);
* resolution ``v1 = v_ad - (1 - a) v_rd``, ``v2 = v_ad + a v_rd``;
* laws: fixed (``z = alpha``), asymmetric (``z = alpha``), barrier (``z = logit(alpha)``),
  ``z_dot = gamma (c - (alpha - 1/2) d)``, ``d = k + |c|`` (``use_abs``) or ``k``;
* ``V = 1/2 |e_p|^2 + 2 (1 - eta_e) + V_law(a_p)/g_p + V_law(a_w)/g_w``.

State layout of the oracle (its own, unlike the package's):
points ``[p1 (n), p2 (n), z_p]``; frames ``[p1 (3), p2 (3), q1 (4), q2 (4), z_p, z_w]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.special import expit

SETTLING_FRACTION = 0.02


# ----------------------------------------------------------------------- quaternions
# All functions act on the last axis and broadcast over leading ones, so the same code
# evaluates one state (inside the integrator) or all recorded samples at once.
def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a (x) b = L(a) b`` with the left-multiplication matrix ``L(a)``."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    w, x, y, z = (a[..., i] for i in range(4))
    left = np.stack([w, -x, -y, -z, x, w, -z, y, y, z, w, -x, z, -y, x, w], -1)
    left = left.reshape(a.shape[:-1] + (4, 4))
    return np.einsum("...ij,...j->...i", left, b)


def qconj(q: np.ndarray) -> np.ndarray:
    return np.asarray(q, dtype=float) * np.array([1.0, -1.0, -1.0, -1.0])


def qunit(q: Sequence[float] | np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def qflip(q: np.ndarray) -> np.ndarray:
    """The representative with ``w >= 0``."""
    return np.where(q[..., :1] < 0, -q, q)


def qexp(phi: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) to unit quaternion ``{cos(t/2), sin(t/2) u}``."""
    phi = np.asarray(phi, dtype=float)
    t = np.linalg.norm(phi, axis=-1, keepdims=True)
    # sin(t/2)/t = 1/2 sinc(t / (2 pi)) with numpy's normalised sinc (exact at t = 0)
    return np.concatenate((np.cos(0.5 * t), 0.5 * np.sinc(t / (2 * np.pi)) * phi), -1)


def qlog(q: np.ndarray) -> np.ndarray:
    """Unit quaternion to the shortest rotation vector (``q`` flipped to ``w >= 0``)."""
    q = qflip(np.asarray(q, dtype=float))
    n = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    safe = np.where(n > 0, n, 1.0)
    k = np.where(n > 0, 2.0 * np.arctan2(n, q[..., :1]) / safe, 2.0)
    return k * q[..., 1:]


def qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R(q) v = vec(q (x) [0, v] (x) q^-1)``."""
    v = np.asarray(v, dtype=float)
    pure = np.concatenate((np.zeros(v.shape[:-1] + (1,)), v), -1)
    return qmul(qmul(q, pure), qconj(q))[..., 1:]


# ----------------------------------------------------------------------- scenario
@dataclass(frozen=True)
class Law:
    """``kind``: ``"fixed"``, ``"asymmetric"`` or ``"barrier"``."""

    kind: str
    alpha0: float = 0.5
    gamma: float = 1.0
    k: float = 0.0
    use_abs: bool = True


@dataclass(frozen=True)
class Feedback:
    kr: Sequence[float]          # n (points) or 6 (frames)
    offset: Sequence[float]      # n (points, world) or 3 (frames, frame 1)
    q_rd: Sequence[float] = (1.0, 0.0, 0.0, 0.0)  # normalised by the oracle


@dataclass(frozen=True)
class Periodic:
    amplitude: Sequence[float]   # n or 6
    frequency: float
    phase: float


@dataclass(frozen=True)
class Scenario:
    plant: str                   # "points" or "frames"
    p_d: Sequence[float]
    kp: Sequence[float]
    law_p: Law
    relative: Feedback | Periodic
    p1: Sequence[float]
    p2: Sequence[float]
    duration: float
    q_d: Sequence[float] = (1.0, 0.0, 0.0, 0.0)
    kw: Sequence[float] = (1.0, 1.0, 1.0)
    law_w: Law = Law("fixed")
    q1: Sequence[float] = (1.0, 0.0, 0.0, 0.0)
    q2: Sequence[float] = (1.0, 0.0, 0.0, 0.0)
    compensate_p: bool = False
    compensate_w: bool = False

    @property
    def frames(self) -> bool:
        return self.plant == "frames"

    @property
    def dim(self) -> int:
        return len(self.p_d)


# ----------------------------------------------------------------------- laws
def alpha_of(law: Law, z: np.ndarray | float) -> np.ndarray:
    return expit(z) if law.kind == "barrier" else np.asarray(z, dtype=float)


def state_of(law: Law, alpha: float) -> float:
    return math.log(alpha / (1.0 - alpha)) if law.kind == "barrier" else alpha


def z_rate(law: Law, alpha: np.ndarray | float, c: np.ndarray | float) -> np.ndarray:
    """``gamma (c - (alpha - 1/2) d)``, ``d = k + |c|`` or ``k``; 0 for a fixed law."""
    c = np.asarray(c, dtype=float)
    if law.kind == "fixed":
        return np.zeros_like(c)
    d = law.k + np.abs(c) if law.use_abs else law.k
    return law.gamma * (c - (np.asarray(alpha) - 0.5) * d)


def law_lyapunov(law: Law, z: np.ndarray | float) -> np.ndarray:
    z = np.asarray(z, dtype=float)
    if law.kind == "asymmetric":
        return 0.5 * (z - 0.5) ** 2 / law.gamma
    if law.kind == "barrier":
        # -1/2 log(4 a (1 - a)) with log a = -softplus(-z), log(1 - a) = -softplus(z)
        return (0.5 * (np.logaddexp(0.0, z) + np.logaddexp(0.0, -z)) - math.log(2.0)) \
            / law.gamma
    return np.zeros_like(z)


# ----------------------------------------------------------------------- controller
def cts(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray
        ) -> tuple[np.ndarray, np.ndarray]:
    """CTS absolute frame ``(p_a, Q_a)``."""
    q_r = qmul(qconj(q1), q2)
    return 0.5 * (p1 + p2), qmul(q1, qexp(0.5 * qlog(q_r)))


def relative_twist(sc: Scenario, t: np.ndarray | float, p1: np.ndarray, q1: np.ndarray,
                   p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """``v_rd``: ``n`` numbers (points) or 6 (frames) on the last axis."""
    rel = sc.relative
    if isinstance(rel, Periodic):
        w = 2.0 * math.pi * rel.frequency
        f = w * np.cos(w * np.asarray(t, dtype=float) + rel.phase)
        return np.asarray(rel.amplitude, dtype=float) * f[..., None] \
            * np.ones(p1.shape[:-1] + (1,))
    kr = np.asarray(rel.kr, dtype=float)
    off = np.asarray(rel.offset, dtype=float)
    if not sc.frames:
        return kr * (p1 + off - p2)
    eps_r = qflip(qmul(qmul(q1, qunit(rel.q_rd)), qconj(q2)))[..., 1:]
    return kr * np.concatenate((p1 + qrot(q1, off * np.ones_like(p1)) - p2, eps_r), -1)


@dataclass
class Control:
    v1: np.ndarray       # n or 6
    v2: np.ndarray
    v_rd: np.ndarray
    e_p: np.ndarray
    q_e: np.ndarray      # (1, 0, 0, 0) for points
    c_p: np.ndarray
    c_w: np.ndarray
    zdot_p: np.ndarray
    zdot_w: np.ndarray
    V: np.ndarray


def controller(sc: Scenario, t: np.ndarray | float, p1: Sequence[float] | np.ndarray,
               p2: Sequence[float] | np.ndarray, alpha_p: np.ndarray | float,
               alpha_w: np.ndarray | float = 0.5, q1: Sequence[float] | np.ndarray | None = None,
               q2: Sequence[float] | np.ndarray | None = None,
               z_p: np.ndarray | float | None = None,
               z_w: np.ndarray | float | None = None) -> Control:
    """The closed loop at one instant, or at many (leading axes of the inputs).

    ``z_*`` (the law states) only enter ``V``; by default they are taken from the alphas.
    """
    p1 = np.asarray(p1, dtype=float)
    p2 = np.asarray(p2, dtype=float)
    alpha_p = np.asarray(alpha_p, dtype=float)
    alpha_w = np.asarray(alpha_w, dtype=float)
    z_p = state_of(sc.law_p, float(alpha_p)) if z_p is None else z_p
    if sc.frames:
        z_w = state_of(sc.law_w, float(alpha_w)) if z_w is None else z_w
        q1 = qunit(q1)  # type: ignore[arg-type]
        q2 = qunit(q2)  # type: ignore[arg-type]
        p_a, q_a = cts(p1, q1, p2, q2)
        q_e = qflip(qmul(qunit(sc.q_d), qconj(q_a)))
    else:
        p_a = 0.5 * (p1 + p2)
        q_e = np.array([1.0, 0.0, 0.0, 0.0]) * np.ones(p1.shape[:-1] + (1,))
    e_p = np.asarray(sc.p_d, dtype=float) - p_a
    v_rd = relative_twist(sc, t, p1, q1, p2, q2)  # type: ignore[arg-type]
    n = sc.dim
    a_p = alpha_p[..., None]
    p_rd = v_rd[..., :n]
    c_p = _dot(e_p, p_rd)
    v_ap = np.asarray(sc.kp, dtype=float) * e_p
    if sc.compensate_p:
        v_ap = v_ap - (a_p - 0.5) * p_rd
    v1 = v_ap - (1.0 - a_p) * p_rd
    v2 = v_ap + a_p * p_rd
    V = 0.5 * _dot(e_p, e_p) + law_lyapunov(sc.law_p, z_p)
    c_w = np.zeros_like(c_p)
    zdot_w = np.zeros_like(c_p)
    if sc.frames:
        a_w = alpha_w[..., None]
        eps = q_e[..., 1:]
        w_rd = v_rd[..., 3:]
        c_w = _dot(eps, w_rd)
        v_aw = np.asarray(sc.kw, dtype=float) * eps
        if sc.compensate_w:
            v_aw = v_aw - (a_w - 0.5) * w_rd
        v1 = np.concatenate((v1, v_aw - (1.0 - a_w) * w_rd), -1)
        v2 = np.concatenate((v2, v_aw + a_w * w_rd), -1)
        zdot_w = z_rate(sc.law_w, alpha_w, c_w)
        V = V + 2.0 * (1.0 - q_e[..., 0]) + law_lyapunov(sc.law_w, z_w)
    return Control(v1, v2, v_rd, e_p, q_e, c_p, c_w, z_rate(sc.law_p, alpha_p, c_p), zdot_w, V)


# ----------------------------------------------------------------------- closed loop
def initial_state(sc: Scenario) -> np.ndarray:
    zp = state_of(sc.law_p, sc.law_p.alpha0)
    if not sc.frames:
        return np.concatenate((sc.p1, sc.p2, [zp])).astype(float)
    zw = state_of(sc.law_w, sc.law_w.alpha0)
    return np.concatenate((sc.p1, sc.p2, qunit(sc.q1), qunit(sc.q2), [zp, zw]))


def _control_at(sc: Scenario, t: np.ndarray | float, y: np.ndarray) -> Control:
    """:func:`controller` at oracle state(s) ``y`` (last axis)."""
    n = sc.dim
    if not sc.frames:
        zp = y[..., 2 * n]
        return controller(sc, t, y[..., :n], y[..., n:2 * n], alpha_of(sc.law_p, zp), z_p=zp)
    zp, zw = y[..., 14], y[..., 15]
    return controller(sc, t, y[..., 0:3], y[..., 3:6], alpha_of(sc.law_p, zp),
                      alpha_of(sc.law_w, zw), y[..., 6:10], y[..., 10:14], zp, zw)


def _pure(w: np.ndarray) -> np.ndarray:
    return np.concatenate((np.zeros(w.shape[:-1] + (1,)), w), -1)


def rhs(sc: Scenario, t: float, y: np.ndarray) -> np.ndarray:
    """Closed-loop ``y_dot``: each end effector moves with its commanded twist."""
    u = _control_at(sc, t, y)
    n = sc.dim
    if not sc.frames:
        return np.concatenate((u.v1, u.v2, [u.zdot_p]))
    dq1 = 0.5 * qmul(_pure(u.v1[3:]), qunit(y[6:10]))
    dq2 = 0.5 * qmul(_pure(u.v2[3:]), qunit(y[10:14]))
    return np.concatenate((u.v1[:n], u.v2[:n], dq1, dq2, [u.zdot_p, u.zdot_w]))


# ----------------------------------------------------------------------- metrics
def iae(t: np.ndarray, e: np.ndarray) -> float:
    """``integral |e| dt`` by the trapezoidal rule."""
    e = np.abs(np.asarray(e, dtype=float))
    return float(np.sum(0.5 * np.diff(t) * (e[1:] + e[:-1])))


def settling_time(t: np.ndarray, e: np.ndarray, frac: float = SETTLING_FRACTION
                  ) -> float | None:
    """First time after which ``|e|`` stays below ``frac |e(0)|`` (linear interpolation).

    ``None`` if ``|e(T)|`` is not below the band; ``0`` if ``e(0) = 0``.
    """
    e = np.abs(np.asarray(e, dtype=float))
    thr = frac * e[0]
    if e[0] == 0.0:
        return 0.0
    above = np.nonzero(e >= thr)[0]
    if above.size == 0:  # (only for frac > 1: a band above the initial error)
        return 0.0
    k = int(above[-1])
    if k == e.size - 1:
        return None
    return float(t[k] + (t[k + 1] - t[k]) * (e[k] - thr) / (e[k] - e[k + 1]))


def channel_metrics(t: np.ndarray, e: np.ndarray) -> dict[str, float | None]:
    return {"settling_time": settling_time(t, e), "iae": iae(t, e),
            "final_error": float(abs(e[-1]))}


@dataclass
class Reference:
    t: np.ndarray
    alpha_p: np.ndarray
    alpha_w: np.ndarray | None
    error_p: np.ndarray         # |e_p|
    error_w: np.ndarray | None  # |eps_e|
    V: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    q1: np.ndarray | None       # normalised
    q2: np.ndarray | None
    flip_margin: np.ndarray     # min |w| of the sign-chosen quaternions (inf for points)
    metrics: dict[str, object]
    nfev: int


def simulate(sc: Scenario, dt: float = 2.5e-4, rtol: float = 1e-12, atol: float = 1e-13
             ) -> Reference:
    """Integrate with DOP853 (tight tolerances), sampled every ``dt`` on ``[0, T]``.

    Metrics (IAE, 2 % settling time, final error) are taken on these samples.
    """
    steps = int(round(sc.duration / dt))
    t_eval = np.arange(steps + 1) * dt
    sol = solve_ivp(lambda t, y: rhs(sc, t, y), (0.0, float(t_eval[-1])), initial_state(sc),
                    method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval)
    if not sol.success:  # pragma: no cover - reported by the test that calls it
        raise RuntimeError(f"oracle integration failed: {sol.message}")
    ys = sol.y.T
    u = _control_at(sc, sol.t, ys)
    err_p = np.linalg.norm(u.e_p, axis=-1)
    n = sc.dim
    if not sc.frames:
        return Reference(sol.t, alpha_of(sc.law_p, ys[:, 2 * n]), None, err_p, None, u.V,
                         ys[:, :n], ys[:, n:2 * n], None, None, np.full(sol.t.size, np.inf),
                         dict(channel_metrics(sol.t, err_p)), sol.nfev)
    err_w = np.linalg.norm(u.q_e[:, 1:], axis=-1)
    q1, q2 = qunit(ys[:, 6:10]), qunit(ys[:, 10:14])
    metrics = {"position": channel_metrics(sol.t, err_p),
               "orientation": channel_metrics(sol.t, err_w)}
    return Reference(sol.t, alpha_of(sc.law_p, ys[:, 14]), alpha_of(sc.law_w, ys[:, 15]),
                     err_p, err_w, u.V, ys[:, 0:3], ys[:, 3:6], q1, q2,
                     flip_margin(sc, q1, q2), metrics, sol.nfev)


def flip_margin(sc: Scenario, q1: Sequence[float] | np.ndarray,
                q2: Sequence[float] | np.ndarray) -> np.ndarray:
    """Smallest ``|w|`` of the quaternions whose sign the controller chooses (frames).

    ``Q_r = Q1^-1 Q2`` (CTS), ``Q_e`` and, for the feedback task, ``Q1 Q_rd Q2^-1``: at
    ``w = 0`` the shortest path is ambiguous and the controller is discontinuous, so two
    correct implementations may pick opposite representatives within round-off of it, and
    a trajectory crossing it has a jump in its vector field.
    """
    a, b = qunit(q1), qunit(q2)
    _, q_a = cts(a[..., :3], a, a[..., :3], b)
    ws = [qmul(qconj(a), b)[..., 0], qmul(qunit(sc.q_d), qconj(q_a))[..., 0]]
    if isinstance(sc.relative, Feedback):
        ws.append(qmul(qmul(a, qunit(sc.relative.q_rd)), qconj(b))[..., 0])
    return np.min(np.abs(np.stack(ws)), axis=0)
