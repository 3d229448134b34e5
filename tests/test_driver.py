"""The real-time driver loop (dualarm.control.driver) on simulated MuJoCo robots.

Every run here is in real time on the built-in two-Panda model behind
:class:`SimulatedDriver` (physics stepped in its own thread), except the test of the
timing arithmetic, which runs on a simulated clock so that its numbers are exact.
"""

from __future__ import annotations

import _thread
import dataclasses
import math
import threading
import time

import mujoco
import numpy as np
import pytest

from dualarm import RelativeFeedback, absolute_frame, law1, law3
from dualarm.control import (
    Controller,
    ControlTick,
    DriverReport,
    DriverStopError,
    JointDriver,
    LoopState,
    SimulatedDriver,
    TickInfo,
    run_driver,
    run_dynamic,
)
from dualarm.control.driver import STOP_REASONS
from dualarm.control.simdriver import FaultyDriver, FaultyTick, InjectedFault
from dualarm.errors import InvalidInputError, ModelError
from dualarm.robot import Kinematics
from dualarm.robot.model import from_mjmodel, load_default
from dualarm.rotations import quat_conj, quat_rotate

# the real-time tests share one worker (two of them at once on a 2-core host would make
# each other's ticks late)
pytestmark = pytest.mark.xdist_group("realtime")

GOAL = np.array([0.0, -0.1, 0.05])  # the absolute goal, from the home absolute position (m)
#: timing bounds for the tests that are not about them: a busy 2-core host can make a tick
#: tens of ms late
LOOSE = {"max_overrun": 0.2, "max_misses": 10**6}


@pytest.fixture(scope="module")
def dm():
    return load_default()


@pytest.fixture(scope="module")
def ctrl(dm):
    home = Kinematics(dm).update(dm.q_home)
    p_a, q_a = absolute_frame(home.p1, home.q1, home.p2, home.q2)
    gap = quat_rotate(quat_conj(home.q1), home.p2 - home.p1) * 0.8
    return Controller(p_d=tuple(p_a + GOAL), q_d=tuple(q_a), law_p=law1(k=0.1),
                      law_w=law3(), kp=1.0, kw=2.0,
                      relative=RelativeFeedback(kr=3.0, offset=tuple(gap)))


def _tick(dm, ctrl, hz):
    tick = ControlTick(dm, ctrl, 1.0 / hz)
    tick.command(tick.initial_state())  # compiled before any clock runs
    return tick


@pytest.fixture(scope="module")
def tick250(dm, ctrl):
    return _tick(dm, ctrl, 250.0)


@pytest.fixture(scope="module")
def tick100(dm, ctrl):
    return _tick(dm, ctrl, 100.0)


def _abs_error(dm, ctrl, q):
    ks = Kinematics(dm).update(q)
    p_a, _ = absolute_frame(ks.p1, ks.q1, ks.p2, ks.q2)
    return float(np.linalg.norm(np.asarray(ctrl.p_d) - p_a))


def _stopped_with_zero(robot, spy):
    """The last command that reached the robot is zero, and the robot had moved before."""
    assert spy.commands, "nothing was sent"
    assert np.array_equal(spy.commands[-1], np.zeros(robot.n))
    assert np.array_equal(robot.last_command, np.zeros(robot.n))
    assert all(np.all(np.isfinite(c)) for c in spy.commands)
    return spy.commands[:-1]


# ----------------------------------------------------------------------------- the motion
def test_the_loop_drives_the_physics_to_the_goal(dm, ctrl, tick250):
    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot)
        e0 = _abs_error(dm, ctrl, robot.read_positions())
        rep = run_driver(spy, tick250, duration=1.0, **LOOSE)
        sim_time = robot.time
        q_end = robot.read_positions()
    e1 = _abs_error(dm, ctrl, q_end)
    assert isinstance(rep, DriverReport) and rep.stop_reason == "duration"
    assert e0 > 0.1 and e1 < 0.45 * e0  # measured from the physics, not the controller
    # the same physics run offline at the same rate ends at nearly the same error
    dyn = run_dynamic(dm, ctrl, rate_hz=250.0, duration=1.0)
    e_dyn = _abs_error(dm, ctrl, dyn.q_final)
    assert abs(e1 - e_dyn) < 0.1 * e0, (e1, e_dyn)
    # real time: the physics advanced with the clock
    assert rep.elapsed == pytest.approx(1.0, abs=0.05)
    assert sim_time == pytest.approx(rep.elapsed, rel=0.1)
    # every slot ran a tick unless the host stalled, and the commands moved the arms
    assert rep.ticks + rep.skipped == 250 and rep.ticks >= 200
    assert rep.sent == rep.ticks
    sent = _stopped_with_zero(robot, spy)
    assert len(sent) == rep.sent and np.linalg.norm(sent[0]) > 1e-3
    assert rep.state is not None and rep.state.t == pytest.approx(1.0)
    assert np.array_equal(rep.state.qdot, np.zeros(14))
    # timing statistics: finite, ordered, within the period
    for name in ("jitter", "compute"):
        med, p99, mx = (getattr(rep, f"{name}_{s}") for s in ("median", "p99", "max"))
        assert 0.0 <= med <= p99 <= mx and math.isfinite(mx), (name, med, p99, mx)
        assert getattr(rep, name).shape == (rep.ticks,)
    assert rep.jitter_median < 0.5 * rep.dt and rep.compute_median < 0.5 * rep.dt
    assert rep.compute_median > 1e-6  # a tick does take time
    # a miss is a tick that ended after its slot's end: e_k - s_k = jitter + compute > dt
    assert rep.misses == np.count_nonzero(rep.jitter + rep.compute > rep.dt)
    assert rep.miss_rate < 0.5, rep.summary()
    assert f"{rep.ticks} ticks" in rep.summary() and f"{rep.misses} missed" in rep.summary()


def test_the_next_state_carries_the_last_tick(dm, tick250):
    seen: list[tuple[LoopState, TickInfo]] = []

    def keep(k, state, info):
        seen.append((state, info))
        return k < 19

    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot)
        rep = run_driver(spy, tick250, duration=1.0, on_tick=keep, **LOOSE)
    assert rep.stop_reason == "stopped" and rep.ticks == 20 and len(seen) == 20
    assert "on_tick returned False" in rep.detail
    _stopped_with_zero(robot, spy)
    for (s0, i0), (s1, _) in zip(seen, seen[1:], strict=False):
        assert s1.z_p == i0.z_p and s1.z_w == i0.z_w
        assert np.array_equal(s1.qdot, i0.qdot) and np.array_equal(s1.branch, i0.branch)
        slots = (s1.t - s0.t) / rep.dt  # 1, or more after a skipped slot
        assert slots >= 1 - 1e-9 and abs(slots - round(slots)) < 1e-6
    assert seen[0][0].t == 0.0 and np.array_equal(seen[0][0].qdot, np.zeros(14))
    # a fresh reading each tick: the arms moved (two readings can be equal when the host
    # did not run the physics thread in between)
    assert len({s.q.tobytes() for s, _ in seen}) >= 10
    for (_, i), c in zip(seen, spy.commands, strict=False):
        assert np.array_equal(c, i.qdot)  # what was sent is the tick's command


# ----------------------------------------------------------------------------- the stops
def test_an_exception_in_the_tick_stops_the_robot_and_propagates(dm, tick250):
    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot)
        with pytest.raises(InjectedFault, match="call 30") as err:
            run_driver(spy, FaultyTick(tick250, raise_at=30), duration=1.0, **LOOSE)
    rep = err.value.driver_report
    assert rep.stop_reason == "exception" and "InjectedFault" in rep.detail
    assert rep.error is err.value
    assert rep.ticks == 29 and rep.sent == 29  # call 0 is the warm-up
    sent = _stopped_with_zero(robot, spy)
    assert len(sent) == 29 and np.linalg.norm(sent[-1]) > 1e-3


def test_an_exception_in_the_driver_stops_the_robot_and_propagates(dm, tick250):
    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot, raise_on_read=20)  # read 0 is the initial reading
        with pytest.raises(InjectedFault, match="read 20") as err:
            run_driver(spy, tick250, duration=1.0, **LOOSE)
    assert err.value.driver_report.stop_reason == "exception"
    assert err.value.driver_report.ticks == 19
    assert len(_stopped_with_zero(robot, spy)) == 19


def test_a_non_finite_command_is_not_sent(dm, tick250):
    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot)
        rep = run_driver(spy, FaultyTick(tick250, nan_at=26), duration=1.0, **LOOSE)
    assert rep.stop_reason == "non-finite" and "joints [0]" in rep.detail
    assert rep.ticks == 26 and rep.sent == 25
    assert len(_stopped_with_zero(robot, spy)) == 25  # and none of them non-finite
    assert rep.state is not None and np.all(np.isfinite(rep.state.q))


def test_a_non_finite_reading_stops_the_robot(dm, tick250):
    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot, nan_on_read=11)
        rep = run_driver(spy, tick250, duration=1.0, **LOOSE)
    assert rep.stop_reason == "non-finite" and "reading" in rep.detail
    assert rep.ticks == 10 and len(_stopped_with_zero(robot, spy)) == 10


def test_a_command_far_past_its_deadline_is_not_sent(dm, tick100):
    dt = tick100.dt
    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot)
        # tick 20 (call 21) takes 10 periods: its command is ready 9 dt after its deadline
        rep = run_driver(spy, FaultyTick(tick100, delays={21: 10 * dt}), duration=1.0,
                         max_overrun=0.05, max_misses=10**6)
    assert rep.stop_reason == "overrun" and "after its deadline" in rep.detail
    assert rep.ticks == 21 and rep.sent == 20 and rep.misses >= 1
    assert rep.compute[20] >= 10 * dt and rep.compute_max == rep.compute[20]
    assert len(_stopped_with_zero(robot, spy)) == 20


def test_consecutive_misses_stop_the_robot(dm, tick100):
    dt = tick100.dt
    slow = {c: 1.3 * dt for c in range(11, 20)}  # ticks 10.. take 1.3 periods
    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot)
        rep = run_driver(spy, FaultyTick(tick100, delays=slow), duration=1.0,
                         max_overrun=1.0, max_misses=3)
    assert rep.stop_reason == "overrun" and "3 deadline misses in a row" in rep.detail
    # (12 if the host also made tick 9 late)
    assert rep.ticks in (12, 13) and rep.misses >= 3 and rep.max_consecutive_misses == 3
    assert len(_stopped_with_zero(robot, spy)) == rep.ticks  # late commands are sent


def test_misses_are_counted_and_the_loop_goes_on(dm, tick100):
    dt = tick100.dt
    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot)
        rep = run_driver(spy, FaultyTick(tick100, delays={11: 1.5 * dt, 12: 1.5 * dt}),
                         duration=0.5, max_overrun=1.0, max_misses=10**6)
    assert rep.stop_reason == "duration"
    assert rep.compute[10] >= 1.5 * dt and rep.compute[11] >= 1.5 * dt  # ticks 10 and 11
    late = rep.jitter + rep.compute > dt  # ended after the slot: e_k - s_k > dt
    assert late[10] and late[11] and rep.misses == np.count_nonzero(late) >= 2
    assert rep.max_consecutive_misses >= 2
    # the tick after a slow one starts late (or a slot later, if the host stalled too)
    assert rep.jitter[11] >= 0.4 * dt or rep.skipped > 0
    assert rep.ticks + rep.skipped == 50 and rep.sent == rep.ticks
    _stopped_with_zero(robot, spy)


def test_ctrl_c_in_on_tick_stops_the_robot_and_propagates(dm, tick250):
    def interrupt(k, state, info):
        if k == 15:
            raise KeyboardInterrupt

    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot)
        with pytest.raises(KeyboardInterrupt) as err:
            run_driver(spy, tick250, on_tick=interrupt, **LOOSE)  # no duration
    rep = err.value.driver_report
    assert rep.stop_reason == "interrupt" and rep.ticks == 16 and rep.sent == 16
    assert len(_stopped_with_zero(robot, spy)) == 16


def test_ctrl_c_in_the_driver_stops_the_robot_and_propagates(dm, tick250):
    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot, interrupt_on_read=12)
        with pytest.raises(KeyboardInterrupt) as err:
            run_driver(spy, FaultyTick(tick250, interrupt_at=99), **LOOSE)
    assert err.value.driver_report.stop_reason == "interrupt"
    assert len(_stopped_with_zero(robot, spy)) == 11


def test_a_real_sigint_while_waiting_stops_the_robot(dm, tick250):
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("interrupt_main needs the test in the main thread")
    timer = threading.Timer(0.3, _thread.interrupt_main)
    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot)
        timer.start()
        try:
            with pytest.raises(KeyboardInterrupt) as err:
                run_driver(spy, tick250, duration=3.0, **LOOSE)
        finally:
            timer.cancel()
    rep = err.value.driver_report
    assert rep.stop_reason == "interrupt" and 0.25 < rep.elapsed < 1.0
    # (an interrupt that lands inside a send can leave the count one short)
    assert len(_stopped_with_zero(robot, spy)) - rep.sent in (0, 1) and rep.sent >= 25


class _WrappedInterruptTick:
    """A tick whose call ``at`` fails as numba does when a signal lands while it boxes."""

    def __init__(self, tick, at):
        self.tick, self.at, self.calls = tick, at, 0
        self.dt, self.n = tick.dt, tick.n

    def initial_state(self, q0=None, t0=0.0):
        return self.tick.initial_state(q0, t0)

    def command(self, state):
        self.calls += 1
        if self.calls - 1 == self.at:
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt as sig:
                raise SystemError("CPUDispatcher(<function weighted_tick>) returned a "
                                  "result with an exception set") from sig
        return self.tick.command(state)


def test_an_interrupt_wrapped_by_a_compiled_call_is_an_interrupt(dm, tick250):
    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot)
        with pytest.raises(KeyboardInterrupt) as err:
            run_driver(spy, _WrappedInterruptTick(tick250, 7), duration=1.0, **LOOSE)
    rep = err.value.driver_report
    assert rep.stop_reason == "interrupt" and rep.error is err.value
    assert rep.detail.startswith("KeyboardInterrupt")


def test_a_system_error_without_an_interrupt_stays_an_error(dm, tick250):
    class _Broken(_WrappedInterruptTick):
        def command(self, state):
            self.calls += 1
            if self.calls - 1 == self.at:
                try:
                    raise KeyboardInterrupt
                except KeyboardInterrupt:
                    raise ValueError("a genuine error while an interrupt was handled") from None
            return self.tick.command(state)

    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot)
        with pytest.raises(ValueError, match="genuine") as err:
            run_driver(spy, _Broken(tick250, 5), duration=1.0, **LOOSE)
    assert err.value.driver_report.stop_reason == "exception"
    assert len(_stopped_with_zero(robot, spy)) == err.value.driver_report.sent
    assert len(_stopped_with_zero(robot, spy)) == err.value.driver_report.sent


def test_the_fused_tick_unwraps_an_interrupt_from_its_compiled_call(dm, tick250,
                                                                    monkeypatch):
    import dualarm.control.tick as tick_module

    assert tick250.fused

    def wrapped(*args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as sig:
            raise SystemError("returned a result with an exception set") from sig

    monkeypatch.setattr(tick_module, "_weighted_tick", wrapped)
    with pytest.raises(KeyboardInterrupt) as err:
        tick250.command(tick250.initial_state())
    assert type(err.value) is KeyboardInterrupt and err.value.__suppress_context__
    monkeypatch.undo()
    assert np.all(np.isfinite(tick250.command(tick250.initial_state()).qdot))


def test_a_zero_command_that_cannot_be_sent_is_an_error(dm, tick250):
    with SimulatedDriver(dm) as robot:
        spy = FaultyDriver(robot, fail_stop=True)
        with pytest.raises(DriverStopError, match="may still be moving") as err:
            run_driver(spy, FaultyTick(tick250, raise_at=5), duration=1.0, **LOOSE)
    assert isinstance(err.value.__cause__, InjectedFault)
    assert err.value.driver_report.stop_reason == "exception"
    assert err.value.driver_report.error.args == ("injected tick failure at call 5",)
    assert np.linalg.norm(spy.commands[-1]) > 0  # indeed never stopped


# ----------------------------------------------------------------------------- the timing
class _Clock:
    """A simulated clock: ``sleep`` moves it on, and so does a fake tick's work."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        assert s > 0
        self.now += s


class _Tick:
    """Two joints; tick k's work takes ``work.get(k, 0.002)`` s on the clock."""

    def __init__(self, clock: _Clock, dt: float, work: dict[int, float]) -> None:
        self.clock, self.dt, self.n, self.work, self.calls = clock, dt, 2, work, 0

    def initial_state(self, q0=None, t0=0.0):
        return LoopState(t0, np.asarray(q0, dtype=float), 0.5, 0.5, np.zeros(2))

    def command(self, state):
        self.clock.now += self.work.get(self.calls, 0.002)
        self.calls += 1
        return TickInfo(np.array([0.1, -0.1]), state.z_p, state.z_w, 0.5, 0.5, *[0.0] * 8,
                        1, 0)


class _Arm:
    def __init__(self) -> None:
        self.sent: list[np.ndarray] = []

    def read_positions(self):
        return np.zeros(2)

    def send_velocities(self, qdot):
        self.sent.append(np.array(qdot))


def test_the_timing_arithmetic_on_a_simulated_clock():
    clock = _Clock()
    tick = _Tick(clock, 0.01, {5: 0.025})  # tick 5 ends 1.5 periods past its deadline...
    arm = _Arm()
    assert isinstance(arm, JointDriver)
    rep = run_driver(arm, tick, 0.2, clock=clock, sleep=clock.sleep, spin=0.0, warmup=False,
                     max_overrun=0.1)
    assert rep.stop_reason == "duration"
    # ... so slot 6 is skipped and tick 6 starts 0.005 s into slot 7
    assert (rep.ticks, rep.skipped, rep.misses, rep.max_consecutive_misses) == (19, 1, 1, 1)
    expect = np.zeros(19)
    expect[6] = 0.005
    np.testing.assert_allclose(rep.jitter, expect, atol=1e-9)
    assert rep.jitter_max == pytest.approx(0.005) and rep.jitter_median == pytest.approx(0.0)
    assert rep.compute_max == pytest.approx(0.025)
    assert rep.compute_median == pytest.approx(0.002)
    assert rep.elapsed == pytest.approx(0.2)
    assert rep.state is not None and rep.state.t == pytest.approx(0.2)
    assert len(arm.sent) == 20 and not np.any(arm.sent[-1]) and np.all(arm.sent[-2])
    # the same tick, 0.015 s late, past max_overrun = dt: not sent
    clock2 = _Clock()
    arm2 = _Arm()
    rep2 = run_driver(arm2, _Tick(clock2, 0.01, {5: 0.025}), 0.2, clock=clock2,
                      sleep=clock2.sleep, spin=0.0, warmup=False)
    assert rep2.stop_reason == "overrun" and (rep2.ticks, rep2.sent) == (6, 5)
    assert len(arm2.sent) == 6 and not np.any(arm2.sent[-1])
    assert "0.015" in rep2.detail


def test_the_stop_reasons_are_listed():
    assert set(STOP_REASONS) == {"duration", "stopped", "non-finite", "overrun",
                                 "exception", "interrupt"}


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(("kwargs", "match"), [
    ({"duration": 0.0}, "duration must be a finite number > 0"),
    ({"duration": -1.0}, "duration"),
    ({"duration": math.nan}, "duration"),
    ({"duration": "1"}, "duration"),
    ({"max_overrun": -0.1}, "max_overrun must be a finite number >= 0"),
    ({"max_overrun": math.inf}, "max_overrun"),
    ({"max_misses": 0}, "max_misses must be an int >= 1"),
    ({"max_misses": 2.5}, "max_misses"),
    ({"on_tick": 3}, "on_tick must be callable"),
    ({"clock": None}, "clock and sleep must be callables"),
    ({"spin": -1e-3}, "spin"),
    ({"window": 0}, "window must be an int >= 1"),
    ({"state": (0.0, np.zeros(14), 0.5, 0.5)}, "state must be a LoopState"),
    ({"state": LoopState(math.nan, np.zeros(14), 0.5, 0.5)}, "finite t"),
    ({"state": LoopState(0.0, np.zeros(14), 0.5, 0.5, np.zeros(3))}, "state.qdot"),
])
def test_bad_arguments_raise_before_anything_is_sent(dm, tick250, kwargs, match):
    robot = SimulatedDriver(dm)  # not started: nothing moves
    spy = FaultyDriver(robot)
    with pytest.raises(InvalidInputError, match=match):
        run_driver(spy, tick250, **{"duration": 0.1, **kwargs})
    assert spy.commands == [] and spy.n_reads == 0


def test_bad_drivers_and_ticks_raise(dm, tick250):
    with pytest.raises(InvalidInputError, match="no callable read_positions"):
        run_driver(object(), tick250, 0.1)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="tick must be a ControlTick"):
        run_driver(SimulatedDriver(dm), object(), 0.1)  # type: ignore[arg-type]


def test_a_reading_of_the_wrong_shape_raises_after_the_stop(dm, tick250):
    class Short(SimulatedDriver):
        def read_positions(self):
            return super().read_positions()[:7]

    robot = Short(dm)
    spy = FaultyDriver(robot)
    with pytest.raises(InvalidInputError, match="must return 14 joint positions"):
        run_driver(spy, tick250, 0.1)
    assert len(spy.commands) == 1 and not np.any(spy.commands[0])


def test_simulated_driver_rejects_bad_input(dm):
    for bad in (0.0, -1e-3, math.nan, 0.1, True):
        with pytest.raises(InvalidInputError, match="physics_dt"):
            SimulatedDriver(dm, physics_dt=bad)
    with pytest.raises(InvalidInputError, match="q0 must be 14"):
        SimulatedDriver(dm, q0=np.zeros(13))
    with pytest.raises(InvalidInputError, match="max_catchup"):
        SimulatedDriver(dm, max_catchup=0)
    with pytest.raises(ModelError, match="'motor'"):
        SimulatedDriver(dataclasses.replace(dm, actuator_kind="motor"))
    robot = SimulatedDriver(dm)
    for bad_cmd in (np.zeros(13), np.full(14, math.nan)):
        with pytest.raises(InvalidInputError, match="14 finite joint velocities"):
            robot.send_velocities(bad_cmd)
    with robot, pytest.raises(InvalidInputError, match="already started"):
        robot.start()
    assert not robot.running
    with pytest.raises(InvalidInputError, match="or closed"):
        robot.start()


# ----------------------------------------------------------------------------- the simulator
def test_simulated_velocity_servos_follow_a_held_command_in_real_time(dm):
    with SimulatedDriver(dm) as robot:
        q0 = robot.read_positions()
        v = np.zeros(14)
        v[3] = 0.2
        robot.send_velocities(v)
        t0 = time.perf_counter()
        time.sleep(0.4)
        q1 = robot.read_positions()
        wall = time.perf_counter() - t0
        sim = robot.time
    assert robot.steps > 300 and sim == pytest.approx(wall + 0.0, abs=0.1)
    assert q1[3] - q0[3] == pytest.approx(0.2 * wall, rel=0.15)  # a velocity servo's lag
    assert np.max(np.abs(np.delete(q1 - q0, 3))) < 0.01  # the others hold (gravcomp)
    assert robot.dropped_steps < 0.2 * robot.steps  # it kept up with the wall clock


POSITION_ARMS = """
<mujoco>
  <compiler angle="radian"/>
  <option gravity="0 0 0"/>
  <worldbody>
    <body name="a"><joint name="j1" axis="0 0 1" range="-3 3"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1"/>
      <site name="t1" pos="0.3 0 0"/></body>
    <body name="b" pos="0 1 0"><joint name="j2" axis="0 0 1" range="-3 3"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1"/>
      <site name="t2" pos="0.3 0 0"/></body>
  </worldbody>
  <actuator>
    <position joint="j1" kp="200" kv="10"/>
    <position joint="j2" kp="200" kv="10"/>
  </actuator>
</mujoco>
"""


def test_simulated_position_servos_integrate_the_command():
    pm = from_mjmodel(mujoco.MjModel.from_xml_string(POSITION_ARMS), ("t1", "t2"),
                      (["j1"], ["j2"]), velocity_limits=[2.0, 2.0], name="position-arms")
    assert pm.actuator_kind == "position"
    with SimulatedDriver(pm) as robot:
        robot.send_velocities(np.array([0.5, -0.25]))
        time.sleep(0.4)
        robot.send_velocities(np.zeros(2))
        time.sleep(0.1)  # the servo settles on the integrated target
        q = robot.read_positions()
        moved = robot.time - 0.1  # about the time the command was held
    np.testing.assert_allclose(q, np.array([0.5, -0.25]) * moved, rtol=0.2)
