"""A simulated robot for :func:`~dualarm.control.driver.run_driver`, and fault injection.

:class:`SimulatedDriver` is a :class:`~dualarm.control.driver.JointDriver` over MuJoCo
physics (``mj_step``) of a two-arm model, stepped in real time in its own thread: the
physics advances ``physics_dt`` per step and is kept level with the wall clock
(``perf_counter``): at every wake-up the thread runs the steps that are due,
``floor((now - t_started) / physics_dt) - steps_done``, at most ``max_catchup`` of them
(the rest are dropped and counted, so a stalled host slows the simulation instead of
making it race). The last commanded velocity is held between commands, as a velocity
interface does: velocity actuators get ``ctrl = qdot``, position actuators
``q_cmd <- q_cmd + qdot physics_dt`` every physics step (``q_cmd`` starts at ``q0``), the
way :func:`~dualarm.control.loops.run_dynamic` drives them. ``read_positions`` and
``send_velocities`` take a lock that the stepping holds, so a reading is never taken
between the steps of one batch's half-written state.

:class:`FaultyDriver` and :class:`FaultyTick` wrap a driver and a tick with faults for the
tests of the loop's stops (an exception, a Ctrl-C, a NaN, a slow tick), and record what
was sent.
"""

from __future__ import annotations

import copy
import math
import threading
import time
from collections.abc import Mapping
from types import TracebackType
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from dualarm.control.driver import CommandTick, JointDriver
from dualarm.control.tick import LoopState, TickInfo
from dualarm.errors import InvalidInputError, ModelError
from dualarm.rotations import Array

__all__ = ["FaultyDriver", "FaultyTick", "InjectedFault", "SimulatedDriver"]


class InjectedFault(RuntimeError):
    """The exception :class:`FaultyDriver` and :class:`FaultyTick` raise on purpose."""


class SimulatedDriver:
    """MuJoCo physics of a two-arm model in a thread, behind the :class:`JointDriver` calls.

    Use it as a context manager (``with SimulatedDriver(dm) as robot: ...``: started on
    entry, stopped and joined on exit), or call :meth:`start` and :meth:`close`. Before
    :meth:`start` and after :meth:`close` the physics stands still; reads and commands still
    work.

    Args:
        dm: a :class:`dualarm.robot.model.DualArmModel` with one velocity or position
            actuator per controlled joint (the built-in models).
        q0: initial joints (rad); default the model's home.
        physics_dt: the physics step (s), in ``(0, 0.01]``.
        max_catchup: the most physics steps run at one wake-up (>= 1); steps due beyond it
            are dropped (:attr:`dropped_steps`).

    Raises:
        ModelError: the model's actuators are neither velocity nor position servos.
        InvalidInputError: a bad ``q0``, ``physics_dt`` or ``max_catchup``.
    """

    def __init__(self, dm: Any, q0: ArrayLike | None = None, *, physics_dt: float = 1e-3,
                 max_catchup: int = 50) -> None:
        act = getattr(dm, "actuator_ids", None)
        kind = getattr(dm, "actuator_kind", None)
        if act is None or kind not in ("velocity", "position"):
            raise ModelError(
                f"SimulatedDriver needs one velocity or position actuator per controlled "
                f"joint; model {getattr(dm, 'name', '?')!r} has actuator kind {kind!r}")
        if isinstance(physics_dt, bool) or not (
                isinstance(physics_dt, (int, float)) and math.isfinite(physics_dt)
                and 0.0 < physics_dt <= 0.01):
            raise InvalidInputError(f"physics_dt must be a finite number in (0, 0.01] s, got "
                                    f"{physics_dt!r}")
        if (not isinstance(max_catchup, (int, np.integer)) or isinstance(max_catchup, bool)
                or max_catchup < 1):
            raise InvalidInputError(f"max_catchup must be an int >= 1 (physics steps), got "
                                    f"{max_catchup!r}")
        self.dm = dm
        self.n = int(np.asarray(dm.qpos_idx).shape[0])
        q = (np.array(dm.q_home, dtype=np.float64) if q0 is None
             else np.array(q0, dtype=np.float64))
        if q.shape != (self.n,) or not np.all(np.isfinite(q)):
            raise InvalidInputError(f"q0 must be {self.n} finite joint positions (rad), got "
                                    f"{q0!r}")
        self.kind: str = kind
        self.physics_dt = float(physics_dt)
        self.max_catchup = int(max_catchup)
        self.model = copy.deepcopy(dm.model)
        self.model.opt.timestep = self.physics_dt
        self.data = mujoco.MjData(self.model)
        self.data.qpos[:] = getattr(dm, "qpos_home", self.model.qpos0)
        self._qidx = np.asarray(dm.qpos_idx, dtype=np.intp)
        self._act = np.asarray(act, dtype=np.intp)
        self.data.qpos[self._qidx] = q
        mujoco.mj_forward(self.model, self.data)
        self._qdot = np.zeros(self.n)
        self._q_cmd = q.copy()
        self._apply()
        self._lock = threading.Lock()
        self._halt = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._steps = 0
        self._dropped = 0
        self._commands = 0
        self._reads = 0

    # ------------------------------------------------------------------ JointDriver
    def read_positions(self) -> Array:
        """The controlled joints' positions (rad) now, a copy."""
        self._check()
        with self._lock:
            self._reads += 1
            return self.data.qpos[self._qidx].copy()

    def send_velocities(self, qdot: Array) -> None:
        """Hold ``qdot`` (rad/s, ``n`` finite values) from the next physics step on."""
        v = np.array(qdot, dtype=np.float64)
        if v.shape != (self.n,) or not np.all(np.isfinite(v)):
            raise InvalidInputError(f"qdot must be {self.n} finite joint velocities (rad/s), "
                                    f"got {qdot!r}")
        self._check()
        with self._lock:
            self._qdot[...] = v
            self._commands += 1

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> SimulatedDriver:
        """Start stepping the physics in real time (a daemon thread); returns ``self``."""
        if self._thread is not None or self._halt.is_set():
            raise InvalidInputError("this SimulatedDriver was already started or closed; "
                                    "make a new one")
        self._thread = threading.Thread(target=self._run, name="SimulatedDriver",
                                        daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the physics thread and join it; the held command becomes zero."""
        self._halt.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        with self._lock:
            self._qdot[:] = 0.0

    def __enter__(self) -> SimulatedDriver:
        return self.start()

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # ------------------------------------------------------------------ what it did
    @property
    def running(self) -> bool:
        """Whether the physics thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        with self._lock:
            return float(self.data.time)

    @property
    def last_command(self) -> Array:
        """The velocity held now (rad/s), a copy; zeros before any command."""
        with self._lock:
            return self._qdot.copy()

    @property
    def n_commands(self) -> int:
        """Commands received by :meth:`send_velocities`."""
        return self._commands

    @property
    def steps(self) -> int:
        """Physics steps run."""
        return self._steps

    @property
    def dropped_steps(self) -> int:
        """Physics steps that were due but dropped (more than ``max_catchup`` at once)."""
        return self._dropped

    def _check(self) -> None:
        if self._error is not None:
            raise RuntimeError(f"the simulation thread failed: {self._error!r}") from (
                self._error)

    def _apply(self) -> None:
        if self.kind == "velocity":
            self.data.ctrl[self._act] = self._qdot
        else:
            self._q_cmd += self._qdot * self.physics_dt
            self.data.ctrl[self._act] = self._q_cmd

    def _run(self) -> None:
        dt = self.physics_dt
        m, d = self.model, self.data
        start = time.perf_counter()
        done = 0  # physics steps run or dropped since start
        try:
            while not self._halt.is_set():
                due = int((time.perf_counter() - start) / dt) - done
                if due > 0:
                    run = min(due, self.max_catchup)
                    with self._lock:
                        for _ in range(run):
                            self._apply()
                            mujoco.mj_step(m, d)
                        self._steps += run
                        self._dropped += due - run
                    done += due
                wait = start + (done + 1) * dt - time.perf_counter()
                if wait > 0:
                    self._halt.wait(wait)
        except BaseException as exc:  # reported by the next read or send
            self._error = exc


class FaultyDriver:
    """A :class:`JointDriver` that passes calls to ``driver`` and injects faults.

    Counts from 0 (``n_reads``, ``n_sends`` before the call). Every command that reaches
    :meth:`send_velocities` is kept in :attr:`commands` (copies), the final zero included.

    Args:
        driver: the driver to wrap.
        raise_on_read: the read that raises :class:`InjectedFault` (its index).
        interrupt_on_read: the read that raises ``KeyboardInterrupt``.
        nan_on_read: from this read on, joint 0 reads NaN.
        raise_on_send: the send that raises :class:`InjectedFault`.
        fail_stop: every command of all zeros raises :class:`InjectedFault` (a link that
            breaks as the loop stops).
    """

    def __init__(self, driver: JointDriver, *, raise_on_read: int | None = None,
                 interrupt_on_read: int | None = None, nan_on_read: int | None = None,
                 raise_on_send: int | None = None, fail_stop: bool = False) -> None:
        self.driver = driver
        self.raise_on_read = raise_on_read
        self.interrupt_on_read = interrupt_on_read
        self.nan_on_read = nan_on_read
        self.raise_on_send = raise_on_send
        self.fail_stop = fail_stop
        self.n_reads = 0
        self.n_sends = 0
        self.commands: list[Array] = []

    def read_positions(self) -> Array:
        """The wrapped reading, or the fault of this read."""
        k = self.n_reads
        self.n_reads += 1
        if k == self.raise_on_read:
            raise InjectedFault(f"injected read failure at read {k}")
        if k == self.interrupt_on_read:
            raise KeyboardInterrupt
        q = np.array(self.driver.read_positions(), dtype=np.float64)
        if self.nan_on_read is not None and k >= self.nan_on_read:
            q[0] = math.nan
        return q

    def send_velocities(self, qdot: Array) -> None:
        """Record and pass on ``qdot``, or raise the fault of this send."""
        k = self.n_sends
        self.n_sends += 1
        v = np.array(qdot, dtype=np.float64)
        if self.fail_stop and not np.any(v):
            raise InjectedFault("injected failure of the zero command")
        if k == self.raise_on_send:
            raise InjectedFault(f"injected send failure at send {k}")
        self.commands.append(v)
        self.driver.send_velocities(v)

    @property
    def last_command(self) -> Array | None:
        """The last command that went through (rad/s), or ``None``."""
        return self.commands[-1] if self.commands else None


class FaultyTick:
    """A tick that passes calls to ``tick`` (a :class:`CommandTick`) and injects faults.

    ``command`` calls are counted from 0 (:attr:`calls` before the call); with
    ``run_driver(..., warmup=True)`` call 0 is the warm-up.

    Args:
        tick: the tick to wrap.
        raise_at: the call that raises :class:`InjectedFault`.
        interrupt_at: the call that raises ``KeyboardInterrupt``.
        nan_at: from this call on, the command's joint 0 is NaN.
        delays: ``{call: seconds}``: sleep that long in those calls (a slow tick).
    """

    def __init__(self, tick: CommandTick, *, raise_at: int | None = None,
                 interrupt_at: int | None = None, nan_at: int | None = None,
                 delays: Mapping[int, float] | None = None) -> None:
        self.tick = tick
        self.dt = float(tick.dt)
        self.n = int(tick.n)
        self.raise_at = raise_at
        self.interrupt_at = interrupt_at
        self.nan_at = nan_at
        self.delays = dict(delays or {})
        self.calls = 0

    def initial_state(self, q0: ArrayLike | None = None, t0: float = 0.0) -> LoopState:
        """The wrapped tick's initial state."""
        return self.tick.initial_state(q0, t0)

    def command(self, state: LoopState) -> TickInfo:
        """The wrapped command, or the fault of this call."""
        k = self.calls
        self.calls += 1
        if k == self.raise_at:
            raise InjectedFault(f"injected tick failure at call {k}")
        if k == self.interrupt_at:
            raise KeyboardInterrupt
        info = self.tick.command(state)
        if k in self.delays:
            time.sleep(self.delays[k])
        if self.nan_at is not None and k >= self.nan_at:
            qdot = np.array(info.qdot, dtype=np.float64)
            qdot[0] = math.nan
            info = info._replace(qdot=qdot)
        return info
