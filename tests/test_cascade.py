"""The compiled cascade (dualarm.control.cascade) and DAQP's C solver (daqp_native)."""

from __future__ import annotations

import copy
import ctypes
import dataclasses
import os
import pickle

import numpy as np
import pytest

from dualarm import laws
from dualarm.control import ControlTick, LoopState
from dualarm.control import daqp_native as dn
from dualarm.control.alpha import QPAlpha
from dualarm.control.config import IKConfig
from dualarm.control.limits import JointPositionLimit, JointVelocityLimit
from dualarm.control.limits.base import Limit
from dualarm.control.qp import LOWER_LEVEL_FAILED
from dualarm.control.tasks import AbsoluteTask, FrameTask, PostureTask, RelativeTask
from dualarm.control.tasks.base import Task
from dualarm.errors import InvalidInputError, SolverError
from dualarm.experiments import robot as rx
from dualarm.experiments.robot.schema import parse_experiment
from dualarm.robot.kinematics import Kinematics
from dualarm.robot.model import load_default
from tests.test_robot_qp import _controller, _state

# skipped only where the direct call is not meant to be used (another DAQP version, or turned
# off): where it is, a failed self-check fails test_the_installed_daqp_is_verified_and_checked
pytestmark = pytest.mark.skipif(
    dn._version() not in dn.VERIFIED or os.environ.get("DUALARM_NATIVE_DAQP") == "0",
    reason="DAQP's C solver is not called with this DAQP version or this environment")


@pytest.fixture(scope="module")
def dm():
    return load_default()


def _pair(dm, ctrl):
    """Two ticks of one controller: the compiled cascade and the Python one."""
    a, b = ControlTick(dm, ctrl, 0.002), ControlTick(dm, ctrl, 0.002)
    assert a.qp._native is not None
    b.qp._native = None
    return a, b


def _same(ia, ib):
    assert np.array_equal(ia.qdot, ib.qdot)
    assert (ia.status, ia.n_at_bound, ia.n_rows) == (ib.status, ib.n_at_bound, ib.n_rows)
    assert np.array_equal([ia.residual_relative, ia.residual_absolute],
                          [ib.residual_relative, ib.residual_absolute], equal_nan=True)


def test_the_installed_daqp_is_verified_and_checked():
    assert dn._version() in dn.VERIFIED
    assert dn.quadprog() == dn._address() != 0


def test_the_self_check_refuses_settings_that_differ(monkeypatch):
    real = dn._default_settings

    def one_iteration(s):  # a layout or default that is off changes DAQP's answer
        real(s)
        s.iter_limit = 1

    monkeypatch.setattr(dn, "_default_settings", one_iteration)
    assert not dn._self_check(dn._address())
    monkeypatch.setattr(dn, "_default_settings", real)
    assert dn._self_check(dn._address())


def test_the_environment_turns_it_off(monkeypatch):
    monkeypatch.setenv("DUALARM_NATIVE_DAQP", "0")
    assert dn._address() == 0


def test_daqp_call_refuses_arrays_it_cannot_point_to():
    z = np.zeros((2, 2))
    s = np.zeros(2, dtype=ctypes.c_int)
    with pytest.raises(ValueError, match="C-contiguous float64"):
        dn.DaqpCall(z, np.zeros(2), z[:, :1], np.zeros(2), np.zeros(2), s, np.zeros(2),
                    np.zeros(2))
    with pytest.raises(ValueError, match="C int"):
        dn.DaqpCall(z, np.zeros(2), z, np.zeros(2), np.zeros(2), s.astype(np.int64),
                    np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match=r"lam \(n \+ rows,\).*lam \(2,\)"):
        # one row of A: the bounds, the senses and lam need 2 + 1 entries
        dn.DaqpCall(z, np.zeros(2), np.zeros((1, 2)), np.zeros(3), np.zeros(3),
                    np.zeros(3, dtype=ctypes.c_int), np.zeros(2), np.zeros(2))


def test_daqp_call_cannot_be_copied():
    call = dn.DaqpCall(np.eye(2), np.zeros(2), np.zeros((1, 2)), np.zeros(3), np.zeros(3),
                       np.zeros(3, dtype=ctypes.c_int), np.zeros(2), np.zeros(3))
    assert call.max_rows == 1
    for how in (copy.copy, copy.deepcopy, pickle.dumps):
        with pytest.raises(TypeError, match="memory addresses"):
            how(call)


def test_a_failing_check_means_the_wrapper(monkeypatch):
    def broken(fn):
        raise KeyError("presolve")  # e.g. a keyword daqp.solve no longer has

    monkeypatch.setattr(dn, "_CHECKED", [])
    monkeypatch.setattr(dn, "_self_check", broken)
    assert dn.quadprog() == 0


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("tight", [False, True])
def test_the_compiled_cascade_is_the_python_one_to_the_bit(dm, seed, tight):
    st = _state(dm, np.random.default_rng(seed))
    lims = ((JointPositionLimit(), JointVelocityLimit(v_max=(0.02,) * dm.n_joints))
            if tight else None)
    ks = Kinematics(dm).update(st.q)
    goal = FrameTask(arm=1, position=tuple(ks.p1 + [0.1, 0.0, -0.1]), gain_p=3.0)
    bound = 0
    for levels in ([[RelativeTask()], [AbsoluteTask()], [PostureTask(gain=5.0, weight=1.0)]],
                   [[RelativeTask()], [goal], [AbsoluteTask()]]):
        a, b = _pair(dm, _controller(dm, ik=IKConfig(hierarchical=True), tasks=levels,
                                     limits=lims))
        sa = sb = st
        for _ in range(20):
            sa, ia = a.step(sa)
            sb, ib = b.step(sb)
            _same(ia, ib)
            bound += ia.n_at_bound
    if tight:  # DAQP ran with active bounds
        assert bound > 0


def test_the_compiled_cascade_against_collision_rows(dm):
    d = rx.load_experiment("examples/robot_collision.toml").model_dump(mode="json")
    d["ik"] = dict(d["ik"], hierarchical=True)
    setup = rx.build(parse_experiment(d))
    ctrl = setup.controller("asymmetric")
    a, b = _pair(setup.dm, ctrl)
    mus = []  # the damping of every solve of the Python cascade
    level = b.qp._level

    def spy(li, x_prev, mu):
        mus.append((li, mu))
        return level(li, x_prev, mu)

    b.qp._level = spy
    sa = sb = a.initial_state()
    rows = 0
    for _ in range(600):
        sa, ia = a.step(sa)
        sb, ib = b.step(sb)
        _same(ia, ib)
        rows += ia.n_rows
    assert rows > 0  # the collision rows were in the QP
    # the blocked level was solved again with a damping between none and the full one
    # (mu = mu_b (r / 0.01)^2, the schedule's continuous part)
    full = b.qp.level_damping
    assert any(1e-8 < mu < 0.999 * full[li] for li, mu in mus)


class _Huge(Task):
    """One row ``1e100 e_1``: its level's ``H`` (``1e200``) is one DAQP refuses (flag < 0)."""

    def size(self, ctx):
        return 1

    def fill(self, ctx, J, v):
        J[...] = 0.0
        J[0, 1] = 1e100
        v[...] = 0.0


def test_a_lower_level_daqp_cannot_solve_keeps_the_levels_above(dm):
    lims = (JointPositionLimit(), JointVelocityLimit(), _Row(100.0))
    a, b = _pair(dm, _controller(dm, ik=IKConfig(hierarchical=True),
                                 tasks=[[RelativeTask()], [_Huge()]], limits=lims))
    one = ControlTick(dm, _controller(dm, ik=IKConfig(hierarchical=True),
                                      tasks=[[RelativeTask()]], limits=lims), 0.002)
    st = LoopState(0.0, dm.q_home.copy(), 0.5, 0.5, np.zeros(dm.n_joints))
    ia, ib = a.command(st), b.command(st)
    assert ia.status == LOWER_LEVEL_FAILED  # the relative level's solution is kept:
    assert np.array_equal(ia.qdot, one.command(st).qdot)  # as if it were the only level
    _same(ia, ib)
    assert a.qp._flag == b.qp._flag < 0  # DAQP's flag of the failed level, on both paths


class _Row(Limit):
    """One row ``qdot_0 <= bound`` (rad/s); ``rows()`` returns ``count`` (1 keeps the contract).

    ``bound = 100`` never binds but sends every level to DAQP; ``-10`` is outside the velocity
    limit, so no level is feasible.
    """

    def __init__(self, bound, count=1):
        self.bound, self.count = bound, count

    def max_rows(self, ctx):
        return 1

    def rows(self, ctx, G, h):
        G[0] = 0.0
        G[0, 0] = 1.0
        h[0] = self.bound
        return self.count


def test_a_first_level_daqp_cannot_solve_fails_the_same_way(dm):
    lims = (JointPositionLimit(), JointVelocityLimit(), _Row(-10.0))
    a, b = _pair(dm, _controller(dm, ik=IKConfig(hierarchical=True), limits=lims))
    st = LoopState(0.0, dm.q_home.copy(), 0.5, 0.5, np.zeros(dm.n_joints))
    errors = []
    for t in (a, b):
        with pytest.raises(SolverError, match="failed at level 1") as exc:
            t.solve(st)
        errors.append((str(exc.value), exc.value.flag))
    assert errors[0] == errors[1]
    ia, ib = a.command(st), b.command(st)
    assert ia.status < 0 and np.all(ia.qdot == 0.0)
    _same(ia, ib)


@pytest.mark.parametrize("case", ["slow joints", "collision rows", "hard relative task",
                                  "hard task and collision rows", "QP alpha, slow joints"])
def test_the_weighted_qps_daqp_solve_is_the_wrappers_to_the_bit(dm, case):
    # weighted QPs that DAQP solves (the minimiser leaves the box, inequality rows, an
    # equality): the direct call and daqp.solve on the same assembled problem
    model = dm
    slow = (JointPositionLimit(), JointVelocityLimit(v_max=(0.05,) * dm.n_joints))
    if case == "slow joints":
        ctrl = _controller(dm, limits=slow)
    elif case == "QP alpha, slow joints":  # two more variables, the cooperation
        ctrl = _controller(dm, limits=slow, cooperation=QPAlpha(), law_p=laws.symmetric(),
                           law_w=laws.symmetric())
    elif "collision rows" in case:  # the weighted QP of the collision example
        setup = rx.build(rx.load_experiment("examples/robot_collision.toml"))
        model, ctrl = setup.dm, setup.controller("asymmetric")
        assert ctrl.ik.collision and not ctrl.ik.hierarchical
        if "hard" in case:  # inequality rows and equalities in one QP
            ctrl = dataclasses.replace(ctrl, ik=dataclasses.replace(ctrl.ik, hard_relative=True))
    else:
        ctrl = _controller(dm, ik=IKConfig(hard_relative=True))
    a, b = ControlTick(model, ctrl, 0.002), ControlTick(model, ctrl, 0.002)
    assert a.qp._native_w is not None
    assert (a.qp.hard.size > 0) == ("hard" in case)
    assert (a.qp.n_var > a.qp.n) == ("alpha" in case)
    b.qp._native_w = None
    sa = sb = a.initial_state()
    bound = rows = 0
    for _ in range(200):
        sa, ia = a.step(sa)
        sb, ib = b.step(sb)
        _same(ia, ib)
        bound += ia.n_at_bound
        rows += ia.n_rows
    if "slow" in case:
        assert bound > 0  # DAQP ran with joints at their bounds
    if "collision rows" in case:
        assert rows > 0


@pytest.mark.parametrize("hierarchical", [False, True])
def test_a_limit_that_returns_more_rows_than_it_may_is_refused(dm, hierarchical):
    # says one row at most, returns 2: a broken contract
    lims = (JointPositionLimit(), JointVelocityLimit(), _Row(1.0, count=2))
    tick = ControlTick(dm, _controller(dm, ik=IKConfig(hierarchical=hierarchical),
                                       limits=lims), 0.002)
    st = LoopState(0.0, dm.q_home.copy(), 0.5, 0.5, np.zeros(dm.n_joints))
    with pytest.raises(InvalidInputError, match=r"wrote 2 rows.*max_rows\(\) = 1"):
        tick.command(st)
