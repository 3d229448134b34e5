"""Task-space closed loops of the paper: two points or two frames under one law per channel.

Each loop has an absolute feedback, a relative task and one cooperation law per channel.

The closed loop (world frame) at each instant:

1. ``p_a, Q_a`` from the plant (:func:`dualarm.frames.absolute_frame`);
2. errors ``e_p = p_d - p_a``, ``Q_e = Q_d (x) Q_a^-1`` (``eta_e >= 0``);
3. ``v_rd = relative(t, state)``; couplings ``c_p = e_p . p_rd``, ``c_w = eps_e . w_rd``;
4. ``v_ad = [Kp e_p; Kw eps_e]`` (compensated laws add ``-(a - 1/2) v_rd``);
5. resolution ``v1 = v_ad - (I - Lambda) v_rd``, ``v2 = v_ad + Lambda v_rd``;
6. the plant moves with ``v1, v2``; the law states move with ``z_dot``.

``V = 1/2 |e_p|^2 + 2 (1 - eta_e) + V_p(z_p) + V_w(z_w)`` (points: no orientation term).

Integrators:

* ``"rk4"``: compiled fixed-step RK4 (:mod:`dualarm._kernels`), default ``dt = 1e-4`` s;
  for the shipped relative tasks (feedback, periodic). Used by ``dualarm paper``.
* ``"adaptive"``: ``scipy.integrate.solve_ivp`` DOP853 on the numpy right-hand side below,
  any relative task (including user callables); slow but tolerance-controlled.
* ``"discrete"``: a controller at a control rate (``dt = 1/rate``): commands held over each
  tick (zero-order hold), plant advanced exactly for constant twists, laws advanced with
  :meth:`dualarm.laws.CooperationLaw.step`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from dualarm import _kernels
from dualarm.control import absolute_command, orientation_angle, orientation_error
from dualarm.errors import InvalidInputError
from dualarm.frames import absolute_frame, resolve
from dualarm.laws import CooperationLaw, symmetric
from dualarm.metrics import alpha_metrics, channel_metrics
from dualarm.plants import FramePair, PointPair
from dualarm.relative import PairState, PeriodicRelative, RelativeFeedback, RelativeTask
from dualarm.rotations import Array, quat_normalize

Integrator = Literal["rk4", "adaptive", "discrete"]
INTEGRATORS: tuple[str, ...] = ("rk4", "adaptive", "discrete")
_LAW_CODES = {"symmetric": 0, "constant": 0, "compensated": 1, "asymmetric": 2, "barrier": 3}


def _vec(x: Any, name: str, n: int | None = None) -> Array:
    try:
        a = np.atleast_1d(np.array(x, dtype=np.float64))  # a copy: the problem is frozen
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be numbers, got {x!r}") from None
    if a.ndim != 1 or (n is not None and a.size != n) or not np.all(np.isfinite(a)):
        want = f"{n} finite numbers" if n is not None else "finite numbers"
        raise InvalidInputError(f"{name} must be {want}, got {x!r}")
    return a


def _diagonal(x: Any, name: str, n: int) -> Array:
    """A gain given as a scalar or ``n`` numbers, as ``n`` numbers."""
    g = _vec(x, name)
    if g.size not in (1, n):
        raise InvalidInputError(f"{name} must be a scalar or {n} numbers, got {x!r}")
    return np.broadcast_to(g, (n,)).copy()


@dataclass(frozen=True)
class TaskSpaceProblem:
    """A closed-loop task-space scenario (immutable).

    Attributes:
        plant: ``"points"`` (n-D point pair) or ``"frames"`` (two rigid frames, n = 3).
        p1, p2: initial positions (m). q1, q2: initial orientations ``(w, x, y, z)``
            (frames only; normalised here).
        p_d: desired absolute position (m); q_d: desired absolute orientation.
        kp, kw: diagonal absolute gains (1/s), one per component.
        law_p, law_w: cooperation laws of the translation and rotation channels.
        relative: the relative task ``f(t, PairState) -> v_rd``.
        duration: horizon ``T`` (s).

    """

    plant: Literal["points", "frames"]
    p1: Any
    p2: Any
    p_d: Any
    law_p: CooperationLaw = field(default_factory=symmetric)
    law_w: CooperationLaw = field(default_factory=symmetric)
    relative: RelativeTask = field(default_factory=RelativeFeedback)
    kp: Any = 1.0
    kw: Any = 1.0
    q1: Any = None
    q2: Any = None
    q_d: Any = None
    duration: float = 10.0

    def __post_init__(self) -> None:
        if self.plant not in ("points", "frames"):
            raise InvalidInputError(f"plant must be 'points' or 'frames', got {self.plant!r}")
        n = 3 if self.plant == "frames" else None
        p1 = _vec(self.p1, "p1", n)
        n = p1.size
        object.__setattr__(self, "p1", p1)
        object.__setattr__(self, "p2", _vec(self.p2, "p2", n))
        object.__setattr__(self, "p_d", _vec(self.p_d, "p_d", n))
        kp = _diagonal(self.kp, "kp", n)
        kw = _diagonal(self.kw, "kw", 3)
        if np.any(kp <= 0) or np.any(kw <= 0):
            raise InvalidInputError(f"gains kp, kw must be > 0, got kp={self.kp}, kw={self.kw}")
        object.__setattr__(self, "kp", kp)
        object.__setattr__(self, "kw", kw)
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise InvalidInputError(f"duration must be > 0 s, got {self.duration!r}")
        if self.plant == "frames":
            for name in ("q1", "q2", "q_d"):
                q = getattr(self, name)
                q = np.array([1.0, 0, 0, 0]) if q is None else quat_normalize(q, name)
                object.__setattr__(self, name, q)

    @property
    def dim(self) -> int:
        """Spatial dimension ``n`` of the positions."""
        return int(np.asarray(self.p1).size)


@dataclass(frozen=True)
class Trajectory:
    """A recorded closed loop. Arrays are sampled at times ``t`` (s).

    ``error_p = |e_p|`` (m), ``error_w = |eps_e|`` and ``angle`` (rad) of ``Q_e``, ``V``
    the total Lyapunov function; ``q1, q2, error_w, angle`` are ``None`` for points.
    """

    t: Array
    p1: Array
    p2: Array
    alpha_p: Array
    error_p: Array
    V: Array
    q1: Array | None = None
    q2: Array | None = None
    alpha_w: Array | None = None
    error_w: Array | None = None
    angle: Array | None = None
    metrics: dict[str, Any] = field(default_factory=dict)

    def arrays(self) -> dict[str, Array]:
        """All recorded arrays by name (for ``npz`` output)."""
        out = {}
        for k in ("t", "p1", "p2", "q1", "q2", "alpha_p", "alpha_w", "error_p", "error_w",
                  "angle", "V"):
            v = getattr(self, k)
            if v is not None:
                out[k] = np.asarray(v)
        return out


# ---------------------------------------------------------------------------- numpy loop


@dataclass(frozen=True)
class Commands:
    """Everything the controller computes at one instant."""

    v1: Array
    v2: Array
    zp_dot: float
    zw_dot: float
    c_p: float
    c_w: float
    v_rd: Array
    error_p: Array
    q_e: Array | None


def commands(
    pb: TaskSpaceProblem,
    t: float,
    p1: Array,
    p2: Array,
    q1: Array | None,
    q2: Array | None,
    zp: float,
    zw: float,
) -> Commands:
    """The controller of the module docstring, steps 1-5, at one instant."""
    ap = float(pb.law_p.alpha(zp))
    if pb.plant == "points":
        e = pb.p_d - 0.5 * (p1 + p2)
        vr = np.asarray(pb.relative(t, PairState(p1, p2)), dtype=np.float64)
        cp = float(e @ vr)
        vad = absolute_command(e, pb.kp, ap, vr, pb.law_p.compensates)
        v1, v2 = resolve(vad, vr, ap)
        return Commands(v1, v2, float(pb.law_p.z_rate(zp, cp)), 0.0, cp, 0.0, vr, e, None)
    if q1 is None or q2 is None:
        raise InvalidInputError("a frames plant needs both orientations q1 and q2")
    aw = float(pb.law_w.alpha(zw))
    pa, qa = absolute_frame(p1, q1, p2, q2)
    e = pb.p_d - pa
    qe = orientation_error(pb.q_d, qa)
    vr = np.asarray(pb.relative(t, PairState(p1, p2, q1, q2)), dtype=np.float64)
    cp = float(e @ vr[:3])
    cw = float(qe[1:] @ vr[3:])
    vad = np.concatenate([absolute_command(e, pb.kp, ap, vr[:3], pb.law_p.compensates),
                          absolute_command(qe[1:], pb.kw, aw, vr[3:], pb.law_w.compensates)])
    v1, v2 = resolve(vad, vr, ap, aw)
    return Commands(v1, v2, float(pb.law_p.z_rate(zp, cp)), float(pb.law_w.z_rate(zw, cw)),
                    cp, cw, vr, e, qe)


_POINTS = PointPair()
_FRAMES = FramePair()


def _unpack(pb: TaskSpaceProblem, x: Array) -> tuple[Array, Array, Any, Any, float, float]:
    n = pb.dim
    if pb.plant == "points":
        return x[:n], x[n:2 * n], None, None, float(x[2 * n]), pb.law_w.initial_state()
    q1 = x[6:10] / np.linalg.norm(x[6:10])
    q2 = x[10:14] / np.linalg.norm(x[10:14])
    return x[:3], x[3:6], q1, q2, float(x[14]), float(x[15])


def initial_state(pb: TaskSpaceProblem) -> Array:
    """The closed-loop state vector ``[p1, p2, (q1, q2,) z_p, (z_w)]`` at ``t = 0``."""
    parts: list[Any] = [pb.p1, pb.p2]
    if pb.plant == "frames":
        parts += [np.asarray(pb.q1), np.asarray(pb.q2), [pb.law_p.initial_state()],
                  [pb.law_w.initial_state()]]
    else:
        parts += [[pb.law_p.initial_state()]]
    return np.concatenate(parts).astype(np.float64)


def rhs(pb: TaskSpaceProblem, t: float, x: Array) -> Array:
    """Closed-loop state derivative (numpy reference of the compiled kernels)."""
    p1, p2, q1, q2, zp, zw = _unpack(pb, x)
    cmd = commands(pb, t, p1, p2, q1, q2, zp, zw)
    if pb.plant == "points":
        return np.concatenate([*_POINTS.derivative(cmd.v1, cmd.v2), [cmd.zp_dot]])
    return np.concatenate([*_FRAMES.derivative(q1, q2, cmd.v1, cmd.v2),
                           [cmd.zp_dot, cmd.zw_dot]])


def _record(pb: TaskSpaceProblem, t: Array, xs: Array) -> Trajectory:
    """Diagnostics (alphas, errors, V) of sampled states ``xs`` (rows)."""
    n = pb.dim
    if pb.plant == "points":
        p1, p2, zp = xs[:, :n], xs[:, n:2 * n], xs[:, 2 * n]
        e = np.linalg.norm(pb.p_d - 0.5 * (p1 + p2), axis=-1)
        v = 0.5 * e**2 + pb.law_p.lyapunov(zp)
        return Trajectory(t, p1, p2, pb.law_p.alpha(zp), e, v)
    p1, p2 = xs[:, :3], xs[:, 3:6]
    q1 = xs[:, 6:10] / np.linalg.norm(xs[:, 6:10], axis=-1, keepdims=True)
    q2 = xs[:, 10:14] / np.linalg.norm(xs[:, 10:14], axis=-1, keepdims=True)
    zp, zw = xs[:, 14], xs[:, 15]
    pa, qa = absolute_frame(p1, q1, p2, q2)
    qe = orientation_error(pb.q_d, qa)
    ep = np.linalg.norm(pb.p_d - pa, axis=-1)
    v = 0.5 * ep**2 + 2.0 * (1.0 - qe[:, 0]) + pb.law_p.lyapunov(zp) + pb.law_w.lyapunov(zw)
    return Trajectory(t, p1, p2, pb.law_p.alpha(zp), ep, v, q1, q2, pb.law_w.alpha(zw),
                      np.linalg.norm(qe[:, 1:], axis=-1), orientation_angle(qe))


def trajectory_metrics(tr: Trajectory) -> dict[str, Any]:
    """The issue's metric record (``M`` for points, ``P`` for frames) from samples."""
    if tr.error_w is None or tr.alpha_w is None:
        return {**channel_metrics(tr.t, tr.error_p), **alpha_metrics(tr.alpha_p, "alpha_p")}
    return {
        "position": channel_metrics(tr.t, tr.error_p),
        "orientation": channel_metrics(tr.t, tr.error_w),
        **alpha_metrics(tr.alpha_p, "alpha_p"),
        **alpha_metrics(tr.alpha_w, "alpha_w"),
    }


def _with_metrics(tr: Trajectory, metrics: dict[str, Any]) -> Trajectory:
    return Trajectory(**{**tr.__dict__, "metrics": metrics})


def _grid(duration: float, dt: float) -> Array:
    steps = int(round(duration / dt))
    return np.linspace(0.0, steps * dt, steps + 1)


def simulate_adaptive(
    pb: TaskSpaceProblem, rtol: float = 1e-10, atol: float = 1e-12, output_dt: float = 1e-3
) -> Trajectory:
    """Integrate with DOP853 (tolerance-controlled), sampled every ``output_dt`` seconds."""
    from scipy.integrate import solve_ivp  # imported here: it costs 0.7 s at start-up

    _check_sizes(pb, output_dt, output_dt)
    t_eval = _grid(pb.duration, output_dt)
    sol = solve_ivp(lambda t, x: rhs(pb, t, x), (0.0, float(t_eval[-1])), initial_state(pb),
                    method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval)
    if not sol.success:
        raise InvalidInputError(f"adaptive integration failed: {sol.message}")
    tr = _check_finite(_record(pb, sol.t, sol.y.T), "adaptive")
    return _with_metrics(tr, trajectory_metrics(tr))


def simulate_discrete(pb: TaskSpaceProblem, rate_hz: float = 1000.0) -> Trajectory:
    """A digital controller at ``rate_hz``: ZOH commands, exact plant and law steps."""
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise InvalidInputError(f"control rate must be > 0 Hz, got {rate_hz!r}")
    dt = 1.0 / rate_hz
    _check_sizes(pb, dt, dt)
    t = _grid(pb.duration, dt)
    x = initial_state(pb)
    xs = np.empty((t.size, x.size))
    xs[0] = x
    for i in range(t.size - 1):
        p1, p2, q1, q2, zp, zw = _unpack(pb, x)
        cmd = commands(pb, float(t[i]), p1, p2, q1, q2, zp, zw)
        zp_next = pb.law_p.step_scalar(zp, cmd.c_p, dt)
        if pb.plant == "points":
            x = np.concatenate([*_POINTS.step(p1, p2, cmd.v1, cmd.v2, dt), [zp_next]])
        else:
            p1n, q1n, p2n, q2n = _FRAMES.step(p1, q1, p2, q2, cmd.v1, cmd.v2, dt)
            x = np.concatenate([p1n, p2n, q1n, q2n,
                                [zp_next, pb.law_w.step_scalar(zw, cmd.c_w, dt)]])
        xs[i + 1] = x
    tr = _check_finite(_record(pb, t, xs), "discrete")
    return _with_metrics(tr, trajectory_metrics(tr))


def _law_vec(law: CooperationLaw) -> Array:
    return np.array([_LAW_CODES[law.kind], law.gamma, law.k, 1.0 if law.use_abs else 0.0])


def _gain(kr: Any, m: int) -> Array:
    g = np.atleast_1d(np.asarray(kr, dtype=np.float64))
    if g.ndim != 1 or g.size not in (1, m):
        raise InvalidInputError(f"relative gain kr must be a scalar or {m} numbers, got {kr!r}")
    return np.broadcast_to(g, (m,)).copy()


def _relative_params(pb: TaskSpaceProblem) -> tuple[int, Array]:
    rel = pb.relative
    n = pb.dim
    if isinstance(rel, RelativeFeedback):
        off = np.zeros(n) if rel.offset is None else _vec(rel.offset, "offset", n)
        if pb.plant == "points":
            return _kernels.FEEDBACK, np.concatenate([_gain(rel.kr, n), off])
        return _kernels.FEEDBACK, np.concatenate([_gain(rel.kr, 6), off,
                                                  quat_normalize(rel.q_rd, "q_rd")])
    if isinstance(rel, PeriodicRelative):
        m = n if pb.plant == "points" else 6
        amp = _vec(rel.amplitude, "amplitude", m)
        return _kernels.PERIODIC, np.concatenate([amp, [rel.frequency, rel.phase]])
    raise InvalidInputError(
        "integrator 'rk4' supports the shipped relative tasks (RelativeFeedback, "
        "PeriodicRelative); use integrator 'adaptive' or 'discrete' for a user callable"
    )


MAX_STEPS = 200_000_000  # integration steps of one run
MAX_SAMPLES = 5_000_000  # recorded samples of one run (about 0.8 GB for frames)
RK4_STIFFNESS = 2.5  # RK4 is stable for gamma d dt < 2.78 on the law's linear part


def _check_sizes(pb: TaskSpaceProblem, dt: float, output_dt: float) -> None:
    if not (math.isfinite(dt) and dt > 0 and math.isfinite(output_dt) and output_dt >= dt):
        raise InvalidInputError(f"need 0 < dt <= output_dt, got dt={dt}, output_dt={output_dt}")
    if pb.duration / dt > MAX_STEPS or pb.duration / output_dt > MAX_SAMPLES:
        raise InvalidInputError(
            f"duration {pb.duration} s is too long for dt = {dt} s and output_dt = "
            f"{output_dt} s: at most {MAX_STEPS:.0e} steps and {MAX_SAMPLES:.0e} samples")


def _check_rk4_step(pb: TaskSpaceProblem, dt: float) -> None:
    """Reject a step at which RK4 is unstable on the law's dynamics at the start."""
    p1, p2, q1, q2, zp, zw = _unpack(pb, initial_state(pb))
    cmd = commands(pb, 0.0, p1, p2, q1, q2, zp, zw)
    for law, c, name in ((pb.law_p, cmd.c_p, "translation"), (pb.law_w, cmd.c_w, "rotation")):
        if not law.adaptive:
            continue
        stiff = law.gamma * float(law.damping(c)) * dt
        if stiff > RK4_STIFFNESS:
            limit = RK4_STIFFNESS / (law.gamma * float(law.damping(c)))
            raise InvalidInputError(
                f"dt = {dt} s is too large for RK4 with the {name} law: gamma (k + |c|) dt = "
                f"{stiff:.3g} > {RK4_STIFFNESS}; use dt <= {limit:.2g} s or integrator "
                "'adaptive' or 'discrete'")


def _check_finite(tr: Trajectory, integrator: str) -> Trajectory:
    """A diverged run is an error, not a result."""
    for name, v in tr.arrays().items():
        if not np.all(np.isfinite(v)):
            raise InvalidInputError(
                f"the {integrator} integration diverged ({name} is not finite); use a smaller "
                "step, or integrator 'adaptive'")
    bound = 1e6 * max(1.0, float(tr.error_p[0]))
    if np.max(tr.error_p) > bound or np.max(np.abs(tr.alpha_p)) > 1e6:
        raise InvalidInputError(
            f"the {integrator} integration diverged (|e_p| up to {np.max(tr.error_p):.3g} m, "
            f"|alpha_p| up to {np.max(np.abs(tr.alpha_p)):.3g}); use a smaller step, or "
            "integrator 'adaptive'")
    return tr


def simulate_rk4(pb: TaskSpaceProblem, dt: float = 5e-4, output_dt: float = 1e-3) -> Trajectory:
    """Compiled fixed-step RK4 with metrics at full resolution (see :mod:`dualarm._kernels`).

    The default step (0.5 ms) is the one of ``dualarm paper``; steps at which RK4 would be
    unstable on the cooperation law are rejected, and a diverged run raises.
    """
    _check_sizes(pb, dt, output_dt)
    rel, relp = _relative_params(pb)
    _check_rk4_step(pb, dt)
    every = max(1, int(round(output_dt / dt)))
    x0 = initial_state(pb)
    if pb.plant == "points":
        traj, m = _kernels.simulate_points(x0, pb.p_d, np.asarray(pb.kp), _law_vec(pb.law_p),
                                           rel, relp, pb.duration, dt, every)
        n = pb.dim
        tr = Trajectory(traj[:, 0], traj[:, 1:1 + n], traj[:, 1 + n:1 + 2 * n],
                        traj[:, 1 + 2 * n], traj[:, 2 + 2 * n], traj[:, 3 + 2 * n])
        st = None if m[0] < 0 else float(m[0])
        metrics: dict[str, Any] = {"settling_time": st, "iae": float(m[1]),
                                   "final_error": float(m[2]), "alpha_p_min": float(m[3]),
                                   "alpha_p_max": float(m[4]), "alpha_p_final": float(m[5])}
        return _check_finite(_with_metrics(tr, metrics), "rk4")
    traj, m = _kernels.simulate_frames(x0, pb.p_d, np.asarray(pb.q_d), np.asarray(pb.kp),
                                       np.asarray(pb.kw), _law_vec(pb.law_p),
                                       _law_vec(pb.law_w), rel, relp, pb.duration, dt, every)
    tr = Trajectory(traj[:, 0], traj[:, 1:4], traj[:, 4:7], traj[:, 15], traj[:, 17],
                    traj[:, 20], traj[:, 7:11], traj[:, 11:15], traj[:, 16], traj[:, 18],
                    traj[:, 19])

    def ch(i: int) -> dict[str, float | None]:
        return {"settling_time": None if m[i] < 0 else float(m[i]), "iae": float(m[i + 1]),
                "final_error": float(m[i + 2])}

    metrics = {"position": ch(0), "orientation": ch(3), "alpha_p_min": float(m[6]),
               "alpha_p_max": float(m[7]), "alpha_p_final": float(m[8]),
               "alpha_w_min": float(m[9]), "alpha_w_max": float(m[10]),
               "alpha_w_final": float(m[11])}
    return _check_finite(_with_metrics(tr, metrics), "rk4")


def simulate(pb: TaskSpaceProblem, integrator: str = "rk4", **options: Any) -> Trajectory:
    """Run ``pb`` with the named integrator (``rk4``, ``adaptive``, ``discrete``).

    Options are passed on: ``dt``, ``output_dt`` (rk4); ``rtol``, ``atol``, ``output_dt``
    (adaptive); ``rate_hz`` (discrete).
    """
    if integrator == "rk4":
        return simulate_rk4(pb, **options)
    if integrator == "adaptive":
        return simulate_adaptive(pb, **options)
    if integrator == "discrete":
        return simulate_discrete(pb, **options)
    raise InvalidInputError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
