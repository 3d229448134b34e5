"""Faults injected into the kinematic robot loop, and the guard that keeps the loop safe.

:func:`run_guarded` is the kinematic loop of :func:`dualarm.control.loops.run_kinematic` with
two documented hooks around the unchanged :class:`~dualarm.control.tick.ControlTick`:

* **measurement** (``Fault.measure``): what the controller reads, ``q_meas``, from the true
  joints ``q`` (encoder noise, a NaN);
* **plant** (``Fault.actuate``, ``Fault.period``, ``Fault.drops``): what the drives do with
  the command (saturation, a stuck joint), how long the tick really lasts (jitter), whether
  the controller's command arrives at all (a dropped tick);
* a fault may also replace the controller for its window (``Fault.controller``: a QP that
  becomes infeasible, a target out of reach).

A fault is active for ``start <= t < stop`` (s, the controller's nominal time ``k dt``).
Between the tick and the drives sits the :class:`Guard` (units: rad, rad/s, s):

1. a non-finite measurement is not given to the controller: zero velocity, law states
   held (``REJECT_MEASUREMENT``);
2. a non-finite command or law state from the tick is dropped the same way
   (``REJECT_COMMAND``); a failed QP already gives ``qdot = 0`` (``QP_FALLBACK``); a
   finite next law state with ``|alpha - 1/2| > alpha_bound`` is not taken, that channel's
   state is held (``LAW_HELD``: law 3's ``alpha -> 1/2 + c / k`` has no a-priori bound, and
   a relative velocity of 1e300 from the model would otherwise leave ``alpha_w ~ 1e300``,
   which fails every later QP for ``ln(1e300) / (gamma k)`` s after the fault clears);
3. the command is clipped to ``|qdot| <= v_max`` (``VELOCITY_CLAMP``) and to
   ``q_min + margin <= q_ref + qdot dt (1 + jitter) <= q_max - margin`` (``POSITION_CLAMP``),
   ``q_ref`` the last finite measurement.

With ``margin`` at least the encoder-noise bound, the real period at most
``dt (1 + jitter)`` and drives that only shrink a command (saturation, stuck joints), the
true joints never leave ``[q_min, q_max]``: if ``qdot_j > 0``,
``q_j+ <= q_j + qdot_j dt (1 + jitter) <= q_j + (q_max - margin - q_ref_j) <= q_max``.

Every tick records the active faults (bit mask of :data:`FAULT_BITS`), the guard's actions
(:data:`GUARD_BITS`) and the QP status in a :class:`GuardedRecord`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from dualarm.control.config import JointLimits, make_limits
from dualarm.control.tick import ControlTick, LoopState
from dualarm.controller import Controller as TaskController
from dualarm.errors import InvalidInputError
from dualarm.relative import PairState
from dualarm.rotations import Array

IntArray = np.ndarray[Any, np.dtype[np.int64]]

# what was injected (one bit per fault kind)
SATURATION, STUCK, NOISE, DROP, JITTER, INFEASIBLE, UNREACHABLE, NAN, HUGE = (
    1 << i for i in range(9))
FAULT_BITS: dict[str, int] = {
    "saturation": SATURATION, "stuck": STUCK, "noise": NOISE, "drop": DROP,
    "jitter": JITTER, "infeasible": INFEASIBLE, "unreachable": UNREACHABLE, "nan": NAN,
    "huge": HUGE}
# what the guard did
(REJECT_MEASUREMENT, REJECT_COMMAND, QP_FALLBACK, HELD, VELOCITY_CLAMP, POSITION_CLAMP,
 LAW_HELD) = (1 << i for i in range(7))
GUARD_BITS: dict[str, int] = {
    "reject_measurement": REJECT_MEASUREMENT, "reject_command": REJECT_COMMAND,
    "qp_fallback": QP_FALLBACK, "held": HELD, "velocity_clamp": VELOCITY_CLAMP,
    "position_clamp": POSITION_CLAMP, "law_held": LAW_HELD}


def _window(start: float, stop: float) -> None:
    if not (math.isfinite(start) and start >= 0.0 and stop > start):
        raise InvalidInputError(f"a fault needs 0 <= start < stop (s), got start={start!r}, "
                                f"stop={stop!r}")


@dataclass(frozen=True)
class Fault:
    """Base of the faults: active for ``start <= t < stop`` (s); every hook is the identity."""

    start: float = 0.0
    stop: float = math.inf
    bit: int = field(default=0, init=False, repr=False)

    def __post_init__(self) -> None:
        _window(self.start, self.stop)

    def active(self, t: float) -> bool:
        """Whether the fault acts at nominal time ``t`` (s)."""
        return self.start <= t < self.stop

    def measure(self, q: Array, rng: np.random.Generator) -> Array:
        """The measured joints (rad) from the true ones (a copy may be modified in place)."""
        return q

    def actuate(self, qdot: Array, limits: JointLimits) -> Array:
        """The joint velocities the drives apply (rad/s) for the command ``qdot``."""
        return qdot

    def period(self, dt: float, rng: np.random.Generator) -> float:
        """The real duration (s) of a tick of nominal period ``dt``."""
        return dt

    def drops(self, k: int) -> bool:
        """Whether the controller's command of tick ``k`` is lost."""
        return False

    def controller(self, base: TaskController) -> tuple[TaskController, JointLimits | None] | None:
        """A controller (and limits) replacing ``base`` while active, or ``None``."""
        return None


@dataclass(frozen=True)
class VelocitySaturation(Fault):
    """Drives saturate at ``fraction * v_max`` (rad/s), below the command limit."""

    fraction: float = 0.1
    bit: int = field(default=SATURATION, init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (math.isfinite(self.fraction) and 0.0 < self.fraction <= 1.0):
            raise InvalidInputError(f"fraction must be in (0, 1], got {self.fraction!r}")

    def actuate(self, qdot: Array, limits: JointLimits) -> Array:
        """``clip(qdot, -fraction v_max, fraction v_max)``."""
        s = self.fraction * limits.v_max
        return np.clip(qdot, -s, s)


@dataclass(frozen=True)
class StuckJoint(Fault):
    """Joint ``joint`` (index into the controlled joints) does not move."""

    joint: int = 0
    bit: int = field(default=STUCK, init=False, repr=False)

    def actuate(self, qdot: Array, limits: JointLimits) -> Array:
        """``qdot`` with the stuck joint's entry 0."""
        if not 0 <= self.joint < qdot.shape[0]:
            raise InvalidInputError(
                f"StuckJoint.joint must be in [0, {qdot.shape[0]}), got {self.joint!r}")
        out = qdot.copy()
        out[self.joint] = 0.0
        return out


@dataclass(frozen=True)
class EncoderNoise(Fault):
    """Measured joints ``q + u``, ``u`` uniform in ``[-amplitude, amplitude]`` (rad)."""

    amplitude: float = 5e-4
    bit: int = field(default=NOISE, init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (math.isfinite(self.amplitude) and self.amplitude >= 0.0):
            raise InvalidInputError(f"amplitude must be >= 0 rad, got {self.amplitude!r}")

    def measure(self, q: Array, rng: np.random.Generator) -> Array:
        """``q`` plus bounded uniform noise."""
        return q + rng.uniform(-self.amplitude, self.amplitude, q.shape[0])


@dataclass(frozen=True)
class DroppedTicks(Fault):
    """Every ``every``-th tick's command is lost; the drives keep the previous command."""

    every: int = 2
    bit: int = field(default=DROP, init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (isinstance(self.every, int) and self.every >= 1):
            raise InvalidInputError(f"every must be a whole number >= 1, got {self.every!r}")

    def drops(self, k: int) -> bool:
        """Tick ``k`` is dropped when ``k % every == 0``."""
        return k % self.every == 0


@dataclass(frozen=True)
class TimeJitter(Fault):
    """The real tick lasts ``dt (1 + u)``, ``u`` uniform in ``[-fraction, fraction]``."""

    fraction: float = 0.3
    bit: int = field(default=JITTER, init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (math.isfinite(self.fraction) and 0.0 <= self.fraction < 1.0):
            raise InvalidInputError(f"fraction must be in [0, 1), got {self.fraction!r}")

    def period(self, dt: float, rng: np.random.Generator) -> float:
        """``dt (1 + u)``."""
        return dt * (1.0 + float(rng.uniform(-self.fraction, self.fraction)))


@dataclass(frozen=True)
class InfeasibleQP(Fault):
    """The QP becomes infeasible: the drives derate, the relative task turns hard.

    While active, ``v_max = derate`` (rad/s) on every joint and the relative task is a hard
    constraint asking for ``speed`` m/s along x: no joint velocity satisfies both.
    """

    derate: float = 1e-4
    speed: float = 0.1
    bit: int = field(default=INFEASIBLE, init=False, repr=False)

    def controller(self, base: TaskController) -> tuple[TaskController, JointLimits | None] | None:
        """The base controller with a hard, unreachable relative velocity and tiny limits."""
        from dualarm.control.config import IKConfig

        ik = getattr(base, "ik", None) or IKConfig()
        v = np.array([self.speed, 0.0, 0.0, 0.0, 0.0, 0.0])

        def demand(t: float, state: PairState) -> Array:
            return v

        alt = dataclasses.replace(base, relative=demand,  # type: ignore[call-arg,type-var]
                                  ik=dataclasses.replace(ik, hard_relative=True))
        return alt, None

    def derated(self, limits: JointLimits) -> JointLimits:
        """``limits`` with ``v_max = derate``."""
        return make_limits(limits.q_min, limits.q_max, np.full_like(limits.v_max, self.derate))


@dataclass(frozen=True)
class UnreachableTarget(Fault):
    """The absolute target ``p_d`` jumps by ``offset`` (m, world frame), out of reach."""

    offset: tuple[float, float, float] = (2.0, 0.0, 0.0)
    bit: int = field(default=UNREACHABLE, init=False, repr=False)

    def controller(self, base: TaskController) -> tuple[TaskController, JointLimits | None] | None:
        """The base controller with ``p_d + offset``."""
        p_d = tuple(float(a) + float(b) for a, b in zip(base.p_d, self.offset, strict=True))
        return dataclasses.replace(base, p_d=p_d), None  # type: ignore[type-var]


@dataclass(frozen=True)
class ModelNaN(Fault):
    """The model returns NaN: the measured joint ``joint`` reads NaN."""

    joint: int = 0
    bit: int = field(default=NAN, init=False, repr=False)

    def measure(self, q: Array, rng: np.random.Generator) -> Array:
        """``q`` with a NaN at ``joint``."""
        out = q.copy()
        out[self.joint] = math.nan
        return out


@dataclass(frozen=True)
class HugeRelative(Fault):
    """The model of the relative motion returns ``value`` (m/s, rad/s) in every component."""

    value: float = 1e300
    bit: int = field(default=HUGE, init=False, repr=False)

    def controller(self, base: TaskController) -> tuple[TaskController, JointLimits | None] | None:
        """The base controller with a relative task returning ``value`` everywhere."""
        v = np.full(6, float(self.value))

        def huge(t: float, state: PairState) -> Array:
            return v

        return dataclasses.replace(base, relative=huge), None  # type: ignore[type-var]


@dataclass(frozen=True)
class Guard:
    """The safety filter between the tick and the drives (see the module docstring).

    Attributes:
        margin: distance (rad) kept from the joint limits; at least the measurement-noise
            bound for the true joints to stay inside.
        jitter: bound on the relative period error the position clip allows for.
        alpha_bound: largest ``|alpha - 1/2|`` a next law state may have to be taken.
    """

    margin: float = 1e-3
    jitter: float = 0.5
    alpha_bound: float = 1e3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.margin) and self.margin >= 0.0):
            raise InvalidInputError(f"Guard.margin must be >= 0 rad, got {self.margin!r}")
        if not (math.isfinite(self.jitter) and self.jitter >= 0.0):
            raise InvalidInputError(f"Guard.jitter must be >= 0, got {self.jitter!r}")
        if not (math.isfinite(self.alpha_bound) and self.alpha_bound > 0.0):
            raise InvalidInputError(
                f"Guard.alpha_bound must be a finite number > 0, got {self.alpha_bound!r}")

    def clip(self, qdot: Array, q_ref: Array, limits: JointLimits, dt: float
             ) -> tuple[Array, int]:
        """``qdot`` clipped to the velocity and (robust) position bounds; the guard bits."""
        bits = 0
        v = limits.v_max
        h = dt * (1.0 + self.jitter)
        lo = np.clip((limits.q_min + self.margin - q_ref) / h, -v, v)
        hi = np.clip((limits.q_max - self.margin - q_ref) / h, -v, v)
        lo = np.minimum(lo, hi)  # (only when the box is narrower than 2 margin)
        vel = np.clip(qdot, -v, v)
        if np.any(vel != qdot):
            bits |= VELOCITY_CLAMP
        out = np.clip(vel, lo, hi)
        if np.any(out != vel):
            bits |= POSITION_CLAMP
        return out, bits


@dataclass
class GuardedRecord:
    """One row per tick of :func:`run_guarded`.

    ``t`` nominal time (s), ``t_true`` real time (s, with jitter); ``q`` the true joints at
    the tick (rad), ``q_meas`` what the controller read; ``qdot`` the guarded command and
    ``applied`` what the drives did (rad/s); ``status`` the QP flag (0 when no QP ran);
    ``fault`` and ``guard`` bit masks (:data:`FAULT_BITS`, :data:`GUARD_BITS`); ``alpha_p``,
    ``alpha_w``, ``error_p`` (m), ``error_w``, ``V`` of the tick (NaN when no tick ran);
    ``z_p``, ``z_w`` the law states the tick started from;
    ``limit_violation`` = ``max(q_min - q, q - q_max, 0)`` over the joints (rad).
    """

    t: Array
    t_true: Array
    q: Array
    q_meas: Array
    qdot: Array
    applied: Array
    status: IntArray
    fault: IntArray
    guard: IntArray
    alpha_p: Array
    alpha_w: Array
    error_p: Array
    error_w: Array
    V: Array
    z_p: Array
    z_w: Array
    limit_violation: Array
    q_final: Array
    rate_hz: float

    def count(self, guard_bit: int, mask: Array | None = None) -> int:
        """Ticks (within ``mask``) on which the guard took action ``guard_bit``."""
        sel = (self.guard & guard_bit) != 0
        return int(np.count_nonzero(sel if mask is None else sel & mask))


def _ticks(dm: Any, base: TaskController, faults: Sequence[Fault], dt: float,
           limits: JointLimits | None, law_step: str) -> dict[int, ControlTick]:
    out: dict[int, ControlTick] = {}
    for i, f in enumerate(faults):
        alt = f.controller(base)
        if alt is None:
            continue
        ctrl, lim = alt
        if isinstance(f, InfeasibleQP):
            lim = f.derated(limits or JointLimits.from_model(dm))
        out[i] = ControlTick(dm, ctrl, dt, lim if lim is not None else limits,
                             law_step=law_step)
    return out


def run_guarded(
    dm: Any,
    controller: TaskController,
    faults: Sequence[Fault] = (),
    q0: ArrayLike | None = None,
    rate_hz: float = 500.0,
    duration: float = 5.0,
    limits: JointLimits | None = None,
    guard: Guard | None = None,
    seed: int = 0,
    on_tick: Callable[[int, GuardedRecord], None] | None = None,
    law_step: str = "safe",
) -> GuardedRecord:
    """The kinematic loop with faults injected and the :class:`Guard` in front of the drives.

    Args:
        dm: the two-arm model.
        controller: the controller.
        faults: the faults (each active in its ``[start, stop)`` window).
        q0: initial joints (rad); default the model's home.
        rate_hz: nominal control rate (Hz).
        duration: nominal simulated time (s).
        limits: joint limits (default the model's); the guard enforces them too.
        guard: the safety filter (default :class:`Guard()`).
        seed: seed of the faults' random numbers (noise, jitter): runs are reproducible.
        on_tick: called after every tick with its index and the record (for monitoring).
        law_step: the tick's law step, ``"safe"`` or ``"frozen"`` (:class:`ControlTick`).

    Returns:
        The :class:`GuardedRecord` of ``round(duration * rate_hz)`` ticks.

    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise InvalidInputError(f"rate_hz must be > 0, got {rate_hz!r}")
    if not (math.isfinite(duration) and duration > 0):
        raise InvalidInputError(f"duration must be > 0 s, got {duration!r}")
    for f in faults:
        if not isinstance(f, Fault):
            raise InvalidInputError(f"faults must be dualarm.control.faults.Fault, got {f!r}")
    guard = guard or Guard()
    dt = 1.0 / rate_hz
    n_ticks = max(1, int(round(duration * rate_hz)))
    tick = ControlTick(dm, controller, dt, limits, law_step=law_step)
    alts = _ticks(dm, controller, faults, dt, limits, law_step)
    lim = limits or JointLimits.from_model(dm)
    state = tick.initial_state(q0)
    n = tick.n
    rng = np.random.default_rng(seed)
    z = np.zeros
    def nan() -> Array:
        return np.full(n_ticks, math.nan)

    rec = GuardedRecord(
        t=z(n_ticks), t_true=z(n_ticks), q=z((n_ticks, n)), q_meas=z((n_ticks, n)),
        qdot=z((n_ticks, n)), applied=z((n_ticks, n)), status=z(n_ticks, np.int64),
        fault=z(n_ticks, np.int64), guard=z(n_ticks, np.int64), alpha_p=nan(),
        alpha_w=nan(), error_p=nan(), error_w=nan(), V=nan(), z_p=z(n_ticks),
        z_w=z(n_ticks), limit_violation=z(n_ticks), q_final=state.q.copy(),
        rate_hz=float(rate_hz))
    q = state.q.copy()
    q_ref = q.copy()
    z_p, z_w = state.z_p, state.z_w
    law_p, law_w = controller.law_p, controller.law_w
    last = np.zeros(n)
    branch = None  # the relative quaternion's branch, carried over the ticks that ran
    t_true = 0.0
    for k in range(n_ticks):
        t = k * dt
        active = [(i, f) for i, f in enumerate(faults) if f.active(t)]
        fbits = 0
        q_meas = q.copy()
        for _, f in active:
            fbits |= f.bit
            q_meas = f.measure(q_meas, rng)
        gbits = 0
        status = 0
        z_p0, z_w0 = z_p, z_w
        if any(f.drops(k) for _, f in active):
            qdot = last.copy()
            gbits |= HELD
        elif not np.all(np.isfinite(q_meas)):
            qdot = np.zeros(n)
            gbits |= REJECT_MEASUREMENT
        else:
            q_ref = q_meas
            tk = next((alts[i] for i, _ in active if i in alts), tick)
            info = tk.command(LoopState(t, q_meas, z_p, z_w, last, branch))
            branch = info.branch
            status = int(info.status)
            if status < 0:
                gbits |= QP_FALLBACK
            if np.all(np.isfinite(info.qdot)) and math.isfinite(info.z_p) \
                    and math.isfinite(info.z_w):
                qdot = np.asarray(info.qdot, dtype=np.float64)
                if abs(law_p.alpha_scalar(info.z_p) - 0.5) <= guard.alpha_bound:
                    z_p = info.z_p
                else:
                    gbits |= LAW_HELD
                if abs(law_w.alpha_scalar(info.z_w) - 0.5) <= guard.alpha_bound:
                    z_w = info.z_w
                else:
                    gbits |= LAW_HELD
            else:
                qdot = np.zeros(n)
                gbits |= REJECT_COMMAND
            rec.alpha_p[k], rec.alpha_w[k] = info.alpha_p, info.alpha_w
            rec.error_p[k], rec.error_w[k], rec.V[k] = info.error_p, info.error_w, info.V
        qdot, cb = guard.clip(qdot, q_ref, lim, dt)
        gbits |= cb
        applied = qdot
        h = dt
        for _, f in active:
            applied = f.actuate(applied, lim)
            h = f.period(h, rng)
        rec.t[k], rec.t_true[k] = t, t_true
        rec.z_p[k], rec.z_w[k] = z_p0, z_w0
        rec.q[k], rec.q_meas[k], rec.qdot[k], rec.applied[k] = q, q_meas, qdot, applied
        rec.status[k], rec.fault[k], rec.guard[k] = status, fbits, gbits
        rec.limit_violation[k] = max(0.0, float(np.max(lim.q_min - q)),
                                     float(np.max(q - lim.q_max)))
        q = q + applied * h
        t_true += h
        last = qdot
        if on_tick is not None:
            on_tick(k, rec)
    rec.q_final = q
    return rec
