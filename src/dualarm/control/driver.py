"""A fixed-rate loop that drives a robot's joints with a :class:`ControlTick`.

A robot is reached through a :class:`JointDriver`: ``read_positions()`` (rad, the ``n``
controlled joints, arm 1 first, in the order of the model's ``qpos_idx``) and
``send_velocities(qdot)`` (rad/s, same order). :func:`run_driver` runs the closed loop on
it in real time; :class:`dualarm.control.simdriver.SimulatedDriver` is a driver over MuJoCo
physics running in its own thread, for trying the loop without a robot.

**Timing.** All times are in seconds on ``clock`` (default :func:`time.perf_counter`).
With ``dt = tick.dt`` and ``t0`` the clock when the loop starts, slot ``k`` is scheduled
to start at ``s_k = t0 + k dt`` (absolute deadlines: a late tick does not shift the later
ones). Tick ``k`` starts at ``a_k >= s_k`` and its work (read, command, send) ends at
``e_k``; then

* its **jitter** is ``a_k - s_k`` (how late it started),
* its **compute time** is ``e_k - a_k``,
* it **misses its deadline** if ``e_k > s_k + dt`` (the command reached the driver after
  the next slot began), and is ``e_k - (s_k + dt)`` late.

After a tick the loop waits for the next slot ``s_{k+1}``: it sleeps until ``spin``
seconds before it, then busy-waits (an OS sleep wakes up tens to hundreds of
microseconds late; the spin takes that out), calling ``sleep(0)`` in the spin so that
other Python threads (a driver's, the simulator's) are not kept from the GIL. If the
loop is already past ``s_{k+1}`` it starts the next tick at once, in the slot it is in:
the next slot index is ``max(k + 1, floor((now - t0) / dt))``, and the slots jumped over
are counted as ``skipped`` (no tick is run twice to catch up: each command is computed
from a fresh reading). The controller's time of slot ``k`` is ``t_start + k dt``, so a time-varying
task follows the clock; the law states advance one ``dt`` per tick run.

**Safety.** Whatever ends the loop, its last act is ``send_velocities(zeros(n))``:

* ``"duration"``: the ``N = max(1, round(duration / dt))`` slots are over (the zero is
  sent at ``t0 + N dt``, so that the last command is held for its period);
* ``"stopped"``: ``on_tick`` returned ``False``;
* ``"non-finite"``: a reading, a command or a next law state had a NaN or an infinity
  (a non-finite command is never sent);
* ``"overrun"``: a command was ready more than ``max_overrun`` seconds after its deadline
  (it is not sent: it is stale), or ``max_misses`` ticks in a row missed their deadline;
* ``"exception"``: the tick, the driver or ``on_tick`` raised an :class:`Exception`;
* ``"interrupt"``: a :class:`KeyboardInterrupt` (Ctrl-C) or another
  :class:`BaseException` (``SystemExit``, :class:`dualarm.interrupts.Terminated`).

The first four return a :class:`DriverReport`. An exception or an interrupt is raised
again after the zero command has been sent, with the report attached as its
``driver_report`` attribute: a caller that did not expect the failure must not carry on as
if the run had ended normally. If the zero command itself cannot be sent,
:class:`DriverStopError` is raised (the robot may still be moving). A second Ctrl-C while
the zero command is being sent makes the loop send it again.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from dualarm.control.tick import LoopState, TickInfo
from dualarm.errors import InvalidInputError
from dualarm.interrupts import from_signal
from dualarm.rotations import Array

__all__ = [
    "STOP_REASONS",
    "CommandTick",
    "DriverReport",
    "DriverStopError",
    "JointDriver",
    "run_driver",
]

STOP_REASONS = ("duration", "stopped", "non-finite", "overrun", "exception", "interrupt")
"""The values of :attr:`DriverReport.stop_reason` (the module docstring says when each)."""


@runtime_checkable
class JointDriver(Protocol):
    """What :func:`run_driver` needs of a robot: read the joints, command their velocities.

    Both methods may block briefly (a fieldbus exchange); their time counts as the tick's
    compute time. A driver may also have ``close()``; :func:`run_driver` never calls it
    (whoever opened the driver closes it, e.g. with a ``with`` block).
    """

    def read_positions(self) -> Array:
        """The ``n`` controlled joints' positions (rad), arm 1 first."""
        ...

    def send_velocities(self, qdot: Array) -> None:
        """Command the ``n`` joints' velocities (rad/s), held until the next command."""
        ...


class CommandTick(Protocol):
    """What :func:`run_driver` needs of a tick (:class:`~dualarm.control.tick.ControlTick`)."""

    dt: float
    n: int

    def initial_state(self, q0: ArrayLike | None = None, t0: float = 0.0) -> LoopState:
        """The loop state at ``q0`` (rad), time ``t0`` (s), laws at their initial states."""
        ...

    def command(self, state: LoopState) -> TickInfo:
        """The joint-velocity command (rad/s) and next law states at ``state``."""
        ...


class DriverStopError(RuntimeError):
    """The zero-velocity command that ends :func:`run_driver` could not be sent.

    The robot may still be moving with the last command. ``driver_report`` is the run's
    :class:`DriverReport`; the driver's exception is the ``__cause__``.
    """


@dataclass(frozen=True, eq=False)
class DriverReport:
    """What a :func:`run_driver` run did and how well it kept time (times in s).

    Attributes:
        stop_reason: why the loop ended, one of :data:`STOP_REASONS`.
        detail: a sentence on the stop (the exception, the joints that were non-finite,
            how late the overrun was); empty for ``"duration"``.
        dt: the control period (s).
        ticks: ticks run (``tick.command`` called, the warm-up not counted).
        sent: commands sent, the final zero not counted.
        misses: ticks whose work ended after their deadline ``s_k + dt``.
        max_consecutive_misses: the longest run of ticks in a row that missed.
        skipped: slots jumped over because the loop was behind.
        elapsed: clock time from the first slot to the stop (s).
        jitter_median, jitter_p99, jitter_max: statistics of ``a_k - s_k`` (s), the start
            of a tick after its scheduled start (NaN without a tick).
        compute_median, compute_p99, compute_max: statistics of ``e_k - a_k`` (s), a
            tick's read, command and send.
        state: the state to resume from (the next slot's time, the last reading, the law
            states and branch carried so far, ``qdot`` zero, as sent last); ``None`` if the
            loop stopped before its first reading.
        info: the last tick's :class:`TickInfo` (``None`` without a tick).
        error: the exception or interrupt that ended the run, else ``None``.
        jitter, compute: the per-tick samples (s) behind the statistics, oldest first (the
            last ``window`` ticks of the run).
    """

    stop_reason: str
    detail: str
    dt: float
    ticks: int
    sent: int
    misses: int
    max_consecutive_misses: int
    skipped: int
    elapsed: float
    jitter_median: float
    jitter_p99: float
    jitter_max: float
    compute_median: float
    compute_p99: float
    compute_max: float
    state: LoopState | None
    info: TickInfo | None
    error: BaseException | None = None
    jitter: Array = field(default_factory=lambda: np.zeros(0), repr=False)
    compute: Array = field(default_factory=lambda: np.zeros(0), repr=False)

    @property
    def miss_rate(self) -> float:
        """``misses / ticks`` (0 without a tick)."""
        return self.misses / self.ticks if self.ticks else 0.0

    def summary(self) -> str:
        """One line: the stop, the ticks, the misses, jitter and compute time in us."""
        def us(x: float) -> str:
            return "nan" if not math.isfinite(x) else f"{x * 1e6:.0f}"

        return (f"{self.stop_reason}: {self.ticks} ticks at {1.0 / self.dt:g} Hz in "
                f"{self.elapsed:.3f} s, {self.misses} missed, {self.skipped} skipped; "
                f"jitter median {us(self.jitter_median)} us, p99 {us(self.jitter_p99)} us, "
                f"max {us(self.jitter_max)} us; compute median {us(self.compute_median)} us, "
                f"p99 {us(self.compute_p99)} us, max {us(self.compute_max)} us")


class _Samples:
    """A ring of the last ``size`` (jitter, compute) pairs; the maxima over the whole run."""

    def __init__(self, size: int) -> None:
        self.buf = np.empty((size, 2))
        self.count = 0
        self.max = np.full(2, -math.inf)

    def add(self, jitter: float, compute: float) -> None:
        self.buf[self.count % self.buf.shape[0]] = (jitter, compute)
        self.count += 1
        self.max = np.maximum(self.max, (jitter, compute))

    def ordered(self) -> Array:
        size = self.buf.shape[0]
        if self.count <= size:
            return self.buf[: self.count].copy()
        i = self.count % size
        return np.concatenate([self.buf[i:], self.buf[:i]])

    def stats(self, column: int) -> tuple[float, float, float]:
        x = self.ordered()[:, column]
        if x.size == 0:
            return (math.nan, math.nan, math.nan)
        med, p99 = np.percentile(x, [50.0, 99.0])
        return (float(med), float(p99), float(self.max[column]))


def _finite_number(name: str, value: object, minimum: float, strict: bool) -> float:
    number = isinstance(value, (int, float, np.integer, np.floating))
    x = float(value) if number and not isinstance(value, bool) else math.nan  # type: ignore[arg-type]
    if not (math.isfinite(x) and (x > minimum if strict else x >= minimum)):
        op = ">" if strict else ">="
        raise InvalidInputError(f"{name} must be a finite number {op} {minimum:g} s, "
                                f"got {value!r}")
    return x


def _reading(raw: object, n: int) -> Array:
    q = np.array(raw, dtype=np.float64)
    if q.shape != (n,):
        raise InvalidInputError(f"read_positions() must return {n} joint positions (rad), "
                                f"got an array of shape {q.shape}")
    return q


def _bad(x: Array) -> list[int]:
    return [int(i) for i in np.flatnonzero(~np.isfinite(x))]


def _wait_until(target: float, clock: Callable[[], float], sleep: Callable[[float], object],
                spin: float) -> None:
    """Return at ``clock() >= target``: ``sleep`` until ``spin`` s before, then spin.

    The spin calls ``sleep(0)``, which releases the GIL: a thread that holds it spinning
    would otherwise keep another thread (the simulator's) waiting for the interpreter's
    switch interval (5 ms), and that thread then holds up the next tick.
    """
    while True:
        remaining = target - clock()
        if remaining <= 0.0:
            return
        sleep(remaining - spin if remaining > spin else 0.0)


def _stop(driver: JointDriver, n: int) -> tuple[BaseException | None, BaseException | None]:
    """Send zero velocity. Returns (why it could not be sent, an interrupt that came)."""
    interrupt: BaseException | None = None
    for _ in range(3):
        try:
            driver.send_velocities(np.zeros(n))
            return None, interrupt
        except Exception as exc:  # noqa: BLE001 - reported as DriverStopError
            return exc, interrupt
        except BaseException as exc:  # a second Ctrl-C while stopping: send it again
            interrupt = exc
    return interrupt, interrupt


def _attach(exc: BaseException, report: DriverReport) -> None:
    try:
        exc.driver_report = report  # type: ignore[attr-defined]
    except (AttributeError, TypeError):  # pragma: no cover - an exception without __dict__
        pass


def run_driver(
    driver: JointDriver,
    tick: CommandTick,
    duration: float | None = None,
    *,
    state: LoopState | None = None,
    max_overrun: float | None = None,
    max_misses: int = 5,
    on_tick: Callable[[int, LoopState, TickInfo], bool | None] | None = None,
    clock: Callable[[], float] = time.perf_counter,
    sleep: Callable[[float], object] = time.sleep,
    spin: float = 5e-4,
    warmup: bool = True,
    window: int = 100_000,
) -> DriverReport:
    """Drive ``driver`` with ``tick`` every ``tick.dt`` seconds until a stop; send zero last.

    Each tick: read the joints ``q`` (rad), build the :class:`LoopState`
    ``(t_start + k dt, q, z_p, z_w, qdot, branch)`` with the law states, the last command
    and the carried branch of the previous tick's :class:`TickInfo` (as
    :func:`~dualarm.control.loops.run_dynamic` does), call ``tick.command``, send
    ``info.qdot`` (rad/s), call ``on_tick`` and wait for the next slot. The module
    docstring has the timing (slots ``s_k = t0 + k dt``, jitter, misses) and the stops.

    Args:
        driver: the robot (a :class:`JointDriver`); opened and closed by the caller.
        tick: a :class:`~dualarm.control.tick.ControlTick` (period ``tick.dt``, s).
        duration: clock time to run (s): ``max(1, round(duration / dt))`` slots;
            ``None``: until another stop (Ctrl-C, ``on_tick``).
        state: the state to start from (its ``q`` is replaced by the reading): the law
            states, the last command and the branch of an earlier run, e.g. its
            :attr:`DriverReport.state`; default ``tick.initial_state(first reading)``.
        max_overrun: a command ready more than this many seconds after its deadline is not
            sent and the loop stops (``"overrun"``); default ``dt``: the command would be
            two periods old, and the previous one held for three.
        max_misses: stop (``"overrun"``) after this many deadline misses in a row (>= 1).
        on_tick: ``on_tick(k, state, info)`` after the command of tick ``k`` (0, 1, ...)
            was sent; ``False`` stops the loop (``"stopped"``). Its time counts against the
            next slot, not the tick's compute time.
        clock: a monotonic clock in seconds.
        sleep: sleeps a number of seconds (``clock`` and ``sleep`` together can be
            replaced, e.g. by a simulated clock; then use ``spin=0``).
        spin: busy-wait this long (s, >= 0) before each slot instead of sleeping.
        warmup: call ``tick.command`` once at the first reading before the clock starts,
            result discarded, nothing sent (the first call of a fresh process loads or
            compiles the kernels, which can take seconds).
        window: the number of the last ticks whose jitter and compute time are kept for
            the median and p99 (>= 1; the maxima and counts cover the whole run).

    Returns:
        The :class:`DriverReport` of a run that ended by duration, ``on_tick``, a
        non-finite value or an overrun.

    Raises:
        InvalidInputError: a bad argument (before anything is sent); a reading or a
            command of the wrong shape (after the stop, as for any exception).
        DriverStopError: the final zero command could not be sent.
        Exception: whatever the tick, the driver or ``on_tick`` raised, after the zero
            command, with ``.driver_report`` set; also ``KeyboardInterrupt``.
    """
    for name in ("read_positions", "send_velocities"):
        if not callable(getattr(driver, name, None)):
            raise InvalidInputError(f"driver must have read_positions() and "
                                    f"send_velocities(qdot) (a JointDriver); {driver!r} has "
                                    f"no callable {name}")
    if not callable(getattr(tick, "command", None)) or not callable(
            getattr(tick, "initial_state", None)):
        raise InvalidInputError(f"tick must be a ControlTick (with command(state) and "
                                f"initial_state(q0)), got {tick!r}")
    dt = _finite_number("tick.dt", getattr(tick, "dt", None), 0.0, strict=True)
    n = getattr(tick, "n", None)
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
        raise InvalidInputError(f"tick.n must be the number of joints (an int >= 1), got {n!r}")
    n = int(n)
    n_slots: int | None = None
    if duration is not None:
        d = _finite_number("duration", duration, 0.0, strict=True)
        n_slots = max(1, int(round(d / dt)))
    overrun = dt if max_overrun is None else _finite_number("max_overrun", max_overrun, 0.0,
                                                            strict=False)
    if (not isinstance(max_misses, (int, np.integer)) or isinstance(max_misses, bool)
            or max_misses < 1):
        raise InvalidInputError(f"max_misses must be an int >= 1 (ticks in a row), got "
                                f"{max_misses!r}")
    if on_tick is not None and not callable(on_tick):
        raise InvalidInputError(f"on_tick must be callable as on_tick(k, state, info) or None, "
                                f"got {on_tick!r}")
    if not callable(clock) or not callable(sleep):
        raise InvalidInputError(f"clock and sleep must be callables, got {clock!r}, {sleep!r}")
    spin = _finite_number("spin", spin, 0.0, strict=False)
    if not isinstance(window, (int, np.integer)) or isinstance(window, bool) or window < 1:
        raise InvalidInputError(f"window must be an int >= 1 (ticks), got {window!r}")
    if state is not None and not isinstance(state, LoopState):
        raise InvalidInputError(f"state must be a LoopState or None, got {state!r}")
    if state is not None and not (math.isfinite(state.t) and math.isfinite(state.z_p)
                                  and math.isfinite(state.z_w)):
        raise InvalidInputError(f"state must have a finite t, z_p and z_w, got t={state.t!r}, "
                                f"z_p={state.z_p!r}, z_w={state.z_w!r}")
    if state is not None and state.qdot is not None and np.shape(state.qdot) != (n,):
        raise InvalidInputError(f"state.qdot must be None or {n} joint velocities (rad/s), "
                                f"got shape {np.shape(state.qdot)}")

    samples = _Samples(min(int(window), n_slots if n_slots is not None else int(window)))
    reason, detail = "duration", ""
    primary: BaseException | None = None
    cur: LoopState | None = None  # the state the next tick starts from
    info: TickInfo | None = None
    ticks = sent = misses = skipped = run = longest = 0
    t0 = math.nan
    t_end = math.nan
    stop_failure: BaseException | None = None
    late_interrupt: BaseException | None = None
    try:
        try:
            q = _reading(driver.read_positions(), n)
            if _bad(q):
                reason = "non-finite"
                detail = f"the first reading has non-finite joints {_bad(q)}"
            else:
                cur = (tick.initial_state(q, 0.0) if state is None
                       else state._replace(q=q))
                if warmup:
                    tick.command(cur)
                t_start = float(cur.t)
                t0 = clock()
                k = 0
                while True:
                    if n_slots is not None and k >= n_slots:
                        # the last command is held for its whole period
                        _wait_until(t0 + n_slots * dt, clock, sleep, spin)
                        reason = "duration"
                        break
                    s_k = t0 + k * dt
                    _wait_until(s_k, clock, sleep, spin)
                    a_k = clock()
                    q = _reading(driver.read_positions(), n)
                    if _bad(q):
                        reason = "non-finite"
                        detail = f"tick {ticks}: the reading has non-finite joints {_bad(q)}"
                        break
                    st = LoopState(t_start + k * dt, q, cur.z_p, cur.z_w, cur.qdot,
                                   cur.branch, cur.goal)
                    cur = st
                    info = tick.command(st)
                    ticks += 1
                    qdot = np.array(info.qdot, dtype=np.float64)
                    if qdot.shape != (n,):
                        raise InvalidInputError(f"tick.command must return {n} joint "
                                                f"velocities, got shape {qdot.shape}")
                    if _bad(qdot) or not (math.isfinite(info.z_p) and math.isfinite(info.z_w)):
                        reason = "non-finite"
                        detail = (f"tick {ticks - 1}: non-finite command (joints {_bad(qdot)}"
                                  f", z_p {info.z_p!r}, z_w {info.z_w!r}); not sent")
                        samples.add(a_k - s_k, clock() - a_k)
                        break
                    deadline = s_k + dt
                    ready = clock()
                    if ready - deadline > overrun:
                        reason = "overrun"
                        detail = (f"tick {ticks - 1}: the command was ready "
                                  f"{ready - deadline:.6f} s after its deadline (max_overrun "
                                  f"{overrun:g} s); not sent")
                        samples.add(a_k - s_k, ready - a_k)
                        misses += 1
                        run += 1
                        longest = max(longest, run)
                        break
                    driver.send_velocities(qdot)
                    sent += 1
                    e_k = clock()
                    samples.add(a_k - s_k, e_k - a_k)
                    if e_k > deadline:
                        misses += 1
                        run += 1
                        longest = max(longest, run)
                    else:
                        run = 0
                    cur = LoopState(st.t + dt, q, info.z_p, info.z_w, qdot, info.branch,
                                    info.goal)
                    if run >= max_misses:
                        reason = "overrun"
                        detail = (f"tick {ticks - 1}: {run} deadline misses in a row "
                                  f"(max_misses {max_misses})")
                        break
                    if on_tick is not None and on_tick(ticks - 1, st, info) is False:
                        reason = "stopped"
                        detail = f"on_tick returned False at tick {ticks - 1}"
                        break
                    now = clock()
                    nxt = max(k + 1, int(math.floor((now - t0) / dt)))
                    skipped += nxt - (k + 1)
                    k = nxt
        except BaseException as exc:
            # an interrupt that landed inside a compiled call comes out wrapped (numba's
            # ``SystemError: ... returned a result with an exception set``): unwrap it
            sig = from_signal(exc) if isinstance(exc, SystemError) else None
            primary = exc if sig is None else sig
            reason = "exception" if isinstance(primary, Exception) else "interrupt"
            detail = f"{type(primary).__name__}: {primary}"
    finally:
        t_end = clock() if math.isfinite(t0) else t0
        stop_failure, late_interrupt = _stop(driver, n)

    if primary is None and late_interrupt is not None:
        reason, detail = "interrupt", f"{type(late_interrupt).__name__} while stopping"
    jm, jp, jx = samples.stats(0)
    cm, cp, cx = samples.stats(1)
    ordered = samples.ordered()
    report = DriverReport(
        stop_reason=reason, detail=detail, dt=dt, ticks=ticks, sent=sent, misses=misses,
        max_consecutive_misses=longest, skipped=skipped,
        elapsed=(t_end - t0) if math.isfinite(t0) else 0.0,
        jitter_median=jm, jitter_p99=jp, jitter_max=jx,
        compute_median=cm, compute_p99=cp, compute_max=cx,
        state=None if cur is None else cur._replace(qdot=np.zeros(n)),
        info=info, error=primary if primary is not None else late_interrupt,
        jitter=ordered[:, 0].copy(), compute=ordered[:, 1].copy(),
    )
    if stop_failure is not None:
        err = DriverStopError(
            f"the zero-velocity command could not be sent after the loop stopped "
            f"({reason}{': ' + detail if detail else ''}); the robot may still be moving")
        _attach(err, report)
        if primary is not None:
            _attach(primary, report)
        raise err from stop_failure
    if primary is not None:
        _attach(primary, report)
        raise primary
    if late_interrupt is not None:
        _attach(late_interrupt, report)
        raise late_interrupt
    return report
