"""Moving goals: reference trajectories of a pose with their twist.

A reference is a motion ``(P(t), Q_m(t))`` with its world-frame twist ``(v(t), omega(t))``
(m, rad, s). Given to a :class:`~dualarm.controller.Controller` (``reference=``) it displaces
the controller's goal, ``p_d(t) = p_d + P(t)``, ``Q_d(t) = Q_m(t) (x) Q_d``, and the absolute
command feeds its twist forward, ``v_ad = v + Kp e_p``, ``omega_ad = omega + Kw eps_e``, so that
a moving goal is tracked without the ``v / Kp`` lag (``docs/math.md#tracking``). Given to a
:class:`~dualarm.relative.RelativeFeedback` (``trajectory=``) it moves the relative pose the
same way, in frame 1: ``offset(t) = offset + P(t)``, ``Q_rd(t) = Q_m(t) (x) Q_rd``.

* :class:`Waypoints`: knots with minimum-jerk segments (stop at every knot) or a cubic
  spline through them (zero velocity at the ends); holds after the last knot;
* :class:`PeriodicPath`: sinusoids per component (a circle, a figure eight, a wobble);
* :class:`FunctionReference`: any Python function of time returning pose and twist (task
  space runs it in Python steps; the robot tick calls it once per tick).

The first two run inside the compiled kernels (the integrators, batches and the robot tick)
through their :data:`~dualarm.core.reference.REFERENCE` record.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dualarm.core import quat as _q
from dualarm.core import reference as _core
from dualarm.errors import InvalidInputError

INTERPOLATIONS = ("minimum-jerk", "spline")


def _matrix(x: Any, name: str, rows: int | None, cols: int) -> np.ndarray:
    try:
        a = np.array(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be numbers, got {x!r}") from None
    if a.ndim == 1 and cols == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[1] != cols or (rows is not None and a.shape[0] != rows):
        want = f"{rows if rows is not None else 'N'} x {cols}"
        raise InvalidInputError(f"{name} must be a {want} array, got shape {a.shape}: {x!r}")
    if not np.all(np.isfinite(a)):
        raise InvalidInputError(f"{name} must be finite, got {x!r}")
    return a


class Reference:
    """Base of the references: a pose motion with its twist, evaluated at time ``t``."""

    compiled: bool = True

    def record(self) -> np.void:
        """The :data:`~dualarm.core.reference.REFERENCE` record the kernels evaluate."""
        raise NotImplementedError

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(P, Q_m, v, omega)`` at ``t`` (s): m, unit quaternion, m/s, rad/s (world)."""
        p, q, v, w = _core.reference_at(self.record(), float(t))
        return np.array(p), np.array(q), np.array(v), np.array(w)

    def sample(self, ts: Any, p_d: Any = (0.0, 0.0, 0.0),
               q_d: Any = (1.0, 0.0, 0.0, 0.0)) -> np.ndarray:
        """The displaced goal at the times ``ts``: rows ``[p (3), Q (4), v (3), omega (3)]``."""
        ts = np.ascontiguousarray(ts, dtype=np.float64).ravel()
        out = np.zeros((ts.size, 13))
        _core.goals_along(self.record(), ts, np.asarray(p_d, np.float64),
                          np.asarray(q_d, np.float64), out)
        return out

    @property
    def duration(self) -> float:
        """Time (s) after which the reference holds (``inf`` if it never does)."""
        return math.inf


def _fixed() -> np.void:
    r = np.zeros((), _core.REFERENCE)
    r["kind"] = _core.FIXED
    return r[()]  # type: ignore[no-any-return,return-value]


FIXED_RECORD = _fixed()
"""The record of a goal that stands still (row 0 of every reference table)."""


@dataclass(frozen=True, eq=False)
class Waypoints(Reference):
    """Knots ``(t_k, P_k, r_k)`` joined by minimum-jerk segments or a cubic spline.

    Attributes:
        t: knot times (s), increasing, the first 0 (2 to 17 knots).
        position: ``N x 3`` displacements ``P_k`` of the goal's position (m, world frame).
        rotation: ``N x 3`` rotation vectors ``r_k`` (rad, world frame): the goal's
            orientation at knot ``k`` is ``Exp(r_k) (x) Q_d``; zeros if omitted. Between two
            knots the orientation moves along the geodesic from one to the next, so two
            consecutive knots must differ by less than pi rad (put knots in between for more).
        interpolation: ``"minimum-jerk"`` (``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` per segment,
            at rest at every knot) or ``"spline"`` (the C2 cubic spline of the positions with
            zero end velocities; the orientation's rate at an inner knot is the mean of the
            two segments' rates, at the ends zero).

    """

    t: Any
    position: Any
    rotation: Any = None
    interpolation: str = "minimum-jerk"
    _rec: Any = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=np.float64).ravel() if _is_numbers(self.t) else None
        if t is None or t.size < 2 or t.size > _core.MAX_SEGMENTS + 1 or not np.all(
                np.isfinite(t)) or t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise InvalidInputError(
                f"waypoint times t must be 2 to {_core.MAX_SEGMENTS + 1} increasing numbers "
                f"(s) starting at 0, got {self.t!r}")
        n = t.size
        p = _matrix(self.position, "waypoint position", n, 3)
        r = (np.zeros((n, 3)) if self.rotation is None
             else _matrix(self.rotation, "waypoint rotation", n, 3))
        if self.interpolation not in INTERPOLATIONS:
            raise InvalidInputError(f"interpolation must be one of {INTERPOLATIONS}, got "
                                    f"{self.interpolation!r}")
        qk = np.array([_q.qexp((float(a), float(b), float(c))) for a, b, c in r])
        seg = np.zeros((n - 1, 3))
        for k in range(n - 1):
            rel = _q.qmul(tuple(qk[k + 1]), _q.qconj(tuple(qk[k])))
            ang = 2.0 * math.atan2(math.sqrt(rel[1] ** 2 + rel[2] ** 2 + rel[3] ** 2),
                                   abs(rel[0]))
            step = float(np.linalg.norm(r[k + 1] - r[k]))
            if max(ang, step) >= math.pi - 1e-9:
                raise InvalidInputError(
                    f"waypoint rotations {k} and {k + 1} differ by {max(ang, step):.4f} rad; "
                    "consecutive knots must differ by less than pi (add knots in between)")
            seg[k] = _q.qlog(rel)
        rec = np.zeros((), _core.REFERENCE)
        rec["kind"] = _core.SEGMENTS
        rec["count"] = n - 1
        rec["t"][:n] = t
        rec["p"][:n] = p
        rec["q"][:n] = qk
        rec["q"][n:] = (1.0, 0.0, 0.0, 0.0)
        rec["r"][:n - 1] = seg
        if self.interpolation == "minimum-jerk":
            rec["blend"] = _core.MINIMUM_JERK
        else:
            from scipy.interpolate import CubicSpline

            rec["blend"] = _core.HERMITE
            rec["m"][:n] = CubicSpline(t, p, bc_type="clamped")(t, 1)
            dt = np.diff(t)
            w = np.zeros((n, 3))  # knot angular velocities (world), zero at the ends
            for k in range(1, n - 1):
                w[k] = 0.5 * (seg[k - 1] / dt[k - 1] + seg[k] / dt[k])
            for k in range(n - 1):
                rec["n0"][k] = w[k]
                jinv = np.array(_q.left_jacobian_inv(tuple(seg[k]))).reshape(3, 3)
                rec["n1"][k] = jinv @ w[k + 1]
        rec.setflags(write=False)
        object.__setattr__(self, "t", tuple(t.tolist()))
        object.__setattr__(self, "position", tuple(map(tuple, p.tolist())))
        object.__setattr__(self, "rotation", tuple(map(tuple, r.tolist())))
        object.__setattr__(self, "_rec", rec[()])

    def record(self) -> np.void:
        """The :data:`~dualarm.core.reference.REFERENCE` record (built once)."""
        return self._rec  # type: ignore[no-any-return]

    @property
    def duration(self) -> float:
        """The last knot's time (s): the reference holds after it."""
        return float(self.t[-1])


def _is_numbers(x: Any) -> bool:
    try:
        np.array(x, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return True


@dataclass(frozen=True, eq=False)
class PeriodicPath(Reference):
    """``P = A_p sin(2 pi f t + phi_p)``, ``Q_m = Exp(A_r sin(2 pi f t + phi_r))`` per component.

    Attributes:
        amplitude: 3 position amplitudes (m) or 6 (then 3 rotation amplitudes, rad).
        frequency: Hz (> 0).
        phase: one phase (rad) for all components or one per component (3 or 6).

    A circle of radius ``R`` in the x-y plane: ``amplitude = (R, R, 0)``, ``phase = (pi/2, 0,
    0)`` (it starts at ``P = (R, 0, 0)``; add ``-R`` to ``p_d`` to start at the goal).
    """

    amplitude: Any
    frequency: float
    phase: Any = 0.0
    _rec: Any = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        a = np.array(self.amplitude, dtype=np.float64).ravel() if _is_numbers(
            self.amplitude) else np.zeros(0)
        if a.size not in (3, 6) or not np.all(np.isfinite(a)):
            raise InvalidInputError(f"amplitude must be 3 (m) or 6 (m, rad) finite numbers, "
                                    f"got {self.amplitude!r}")
        f = self.frequency
        if isinstance(f, (bool, np.bool_)) or not isinstance(f, (int, float, np.floating,
                                                                 np.integer)) or not (
                math.isfinite(f) and f > 0):
            raise InvalidInputError(f"frequency must be a finite number > 0 Hz, got {f!r}")
        ph = np.array(self.phase, dtype=np.float64).ravel() if _is_numbers(
            self.phase) else np.zeros(0)
        if ph.size not in (1, a.size, 6) or not np.all(np.isfinite(ph)):
            raise InvalidInputError(f"phase must be one number or one per component (rad), "
                                    f"got {self.phase!r}")
        rec = np.zeros((), _core.REFERENCE)
        rec["kind"] = _core.PERIODIC_PATH
        rec["amplitude"][:a.size] = a
        rec["frequency"] = float(f)
        object.__setattr__(self, "frequency", float(f))
        rec["phase"][:] = ph[0] if ph.size == 1 else np.resize(ph, 6) if ph.size == 3 else ph
        rec.setflags(write=False)
        object.__setattr__(self, "amplitude", tuple(a.tolist()))
        object.__setattr__(self, "phase", tuple(ph.tolist()))
        object.__setattr__(self, "_rec", rec[()])

    def record(self) -> np.void:
        """The :data:`~dualarm.core.reference.REFERENCE` record (built once)."""
        return self._rec  # type: ignore[no-any-return]


@dataclass(frozen=True, eq=False)
class FunctionReference(Reference):
    """A user function ``fn(t) -> (P, Q_m, v, omega)`` (3, 4, 3, 3 numbers; m, rad, s).

    Not compiled: task-space runs with it take Python steps, and the robot tick calls it once
    per tick. ``Q_m`` is normalised; a non-finite or misshaped value is an error.
    """

    fn: Callable[[float], Any]
    compiled = False

    def __post_init__(self) -> None:
        if not callable(self.fn):
            raise InvalidInputError(f"fn must be a callable t -> (P, Q, v, omega), got "
                                    f"{self.fn!r}")

    def record(self) -> np.void:
        """None: a Python function has no compiled record (raises)."""
        raise InvalidInputError("a FunctionReference has no compiled record; it is evaluated "
                                "in Python")

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``fn(t)``, checked: ``(P, Q_m, v, omega)`` as arrays, ``Q_m`` normalised."""
        out = self.fn(float(t))
        try:
            p, q, v, w = (np.asarray(c, dtype=np.float64).ravel() for c in out)
        except (TypeError, ValueError):
            raise InvalidInputError(f"the reference function must return (P, Q, v, omega), "
                                    f"got {out!r}") from None
        nq = float(np.linalg.norm(q)) if q.shape == (4,) else 0.0
        if (p.shape, v.shape, w.shape) != ((3,), (3,), (3,)) or nq < 1e-12 or not all(
                np.all(np.isfinite(c)) for c in (p, q, v, w)):
            raise InvalidInputError(f"the reference function must return finite P (3), Q (4, "
                                    f"non-zero), v (3), omega (3) at t = {t}, got {out!r}")
        return p, q / nq, v, w

    def sample(self, ts: Any, p_d: Any = (0.0, 0.0, 0.0),
               q_d: Any = (1.0, 0.0, 0.0, 0.0)) -> np.ndarray:
        """The displaced goal at the times ``ts`` (rows as :meth:`Reference.sample`)."""
        ts = np.asarray(ts, dtype=np.float64).ravel()
        out = np.zeros((ts.size, 13))
        pd = np.asarray(p_d, np.float64)
        qd = tuple(float(c) for c in q_d)
        for j, t in enumerate(ts):
            p, q, v, w = self(float(t))
            out[j, :3] = pd + p
            out[j, 3:7] = _q.qmul(tuple(q), qd)
            out[j, 7:10] = v
            out[j, 10:13] = w
        return out


def table(refs: list[Reference | None]) -> np.ndarray:
    """A :data:`~dualarm.core.reference.REFERENCE` table: row 0 fixed, then one per entry.

    ``None`` entries and :class:`FunctionReference` get the fixed record (they are not read).
    """
    out = np.zeros(len(refs) + 1, _core.REFERENCE)
    out[0] = FIXED_RECORD
    for i, r in enumerate(refs):
        out[i + 1] = FIXED_RECORD if r is None or not r.compiled else r.record()
    return out
