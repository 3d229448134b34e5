"""The one-call weighted tick (dualarm.control.fused) against the composable assembly.

The fused path calls the composable path's functions on the same arrays, so the two must agree
bit for bit: every test runs the same controller twice, once with the fused plan and once with
it removed (``tick._plan = None``: what a user-defined task or limit gets), and compares every
field of every tick.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dualarm import laws
from dualarm.control import ControlTick, LoopState
from dualarm.control.alpha import ManipulabilityRatio, QPAlpha
from dualarm.control.config import IKConfig, make_limits
from dualarm.control.limits import JointPositionLimit, JointVelocityLimit
from dualarm.control.tasks import AbsoluteTask, DampingTask, PostureTask, RelativeTask
from dualarm.references import FunctionReference, Waypoints
from dualarm.relative import PeriodicRelative
from dualarm.robot.model import load_default
from tests.test_robot_qp import _controller  # the same test controller


@pytest.fixture(scope="module")
def dm():
    return load_default()


def _pair(dm, ctrl, **kw):
    fused = ControlTick(dm, ctrl, 0.002, **kw)
    plain = ControlTick(dm, ctrl, 0.002, **kw)
    plain._plan = None
    return fused, plain


def _same_info(a, b, k):
    for name in a._fields:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f"tick {k}: {name}")
        elif isinstance(x, float) and np.isnan(x):
            assert np.isnan(y), (k, name)
        else:
            assert x == y, (k, name, x, y)


def _run_both(dm, ctrl, ticks=400, q0=None, stream=None, **kw):
    """Both ticks side by side; returns the last info and every tick's (status, n_at_bound)."""
    fused, plain = _pair(dm, ctrl, **kw)
    assert fused.fused and not plain.fused
    sa = fused.initial_state(q0)
    sb = plain.initial_state(q0)
    statuses = []
    for k in range(ticks):
        if stream is not None:
            p, q, v = stream(k * 0.002)
            fused.set_target(p, q, v)
            plain.set_target(p, q, v)
        sa, ia = fused.step(sa)
        sb, ib = plain.step(sb)
        _same_info(ia, ib, k)
        np.testing.assert_array_equal(sa.q, sb.q)
        for name in fused.info.dtype.names:  # the whole TICK_INFO record
            np.testing.assert_array_equal(fused.info[name], plain.info[name], err_msg=name)
        statuses.append((ia.status, ia.n_at_bound))
    return ia, statuses


def test_default_weighted_tick_is_the_composable_one_bit_for_bit(dm):
    info, statuses = _run_both(dm, _controller(dm), ticks=1500)
    assert {s for s, _ in statuses} == {1}
    assert info.error_p < 0.02  # it converges (from about 0.07 m)


@pytest.mark.parametrize("case", ["posture", "periodic", "waypoints", "manipulability",
                                  "python_relative", "frozen", "stream"])
def test_every_built_in_variant_agrees(dm, case):
    kw: dict = {}
    ctrl = _controller(dm)
    stream = None
    if case == "posture":
        ctrl = _controller(dm, ik=IKConfig(posture_weight=1e-3))
    elif case == "periodic":
        ctrl = _controller(dm, relative=PeriodicRelative(amplitude=(0, 0.03, 0, 0.2, 0, 0),
                                                         frequency=1.0))
    elif case == "waypoints":
        ctrl = dataclasses.replace(ctrl, reference=Waypoints(
            [0.0, 0.5, 1.0], [[0, 0, 0], [0.03, 0, 0], [0.03, 0.02, 0]]))
    elif case == "manipulability":
        ctrl = _controller(dm, law_p=laws.symmetric(), law_w=laws.symmetric(),
                           cooperation=ManipulabilityRatio())
    elif case == "python_relative":
        ctrl = _controller(dm, relative=lambda t, s: np.array([0.0, 0.01, 0.0, 0.0, 0.0, 0.1]))
    elif case == "frozen":
        kw["law_step"] = "frozen"
    else:
        p0 = np.asarray(ctrl.p_d)

        def stream(t):
            return (p0 + 0.03 * np.array([np.sin(t), np.cos(t) - 1.0, 0.0]),
                    np.asarray(ctrl.q_d), 0.03 * np.array([np.cos(t), -np.sin(t), 0.0]))
    _run_both(dm, ctrl, ticks=300, stream=stream, **kw)


def test_a_command_outside_the_box_goes_to_daqp_on_the_fused_assembly(dm):
    # slow joints: the unconstrained minimiser leaves the velocity box, DAQP solves the QP
    # the kernel assembled, as the composable path's would
    v = np.full(dm.n_joints, 0.05)
    lim = make_limits(dm.q_min, dm.q_max, v)
    info, statuses = _run_both(dm, _controller(dm), ticks=200, limits=lim)
    # DAQP (which reports the joints at a bound; the minimiser reports none) ran on most ticks
    daqp_ticks = sum(1 for s, nb in statuses if s == 1 and nb > 0)
    assert daqp_ticks > 100, daqp_ticks


def test_crossed_joint_bounds_fail_the_same_way(dm):
    q0 = np.array(dm.q_home, dtype=float)
    q0[3] = dm.q_max[3] + 3.0  # far past the limit: k (q_max - q) < -v_max
    fused, plain = _pair(dm, _controller(dm))
    a, b = fused.command(fused.initial_state(q0)), plain.command(plain.initial_state(q0))
    _same_info(a, b, 0)
    assert a.status == -101 and not a.qdot.any()


@pytest.mark.parametrize("case", ["hierarchy", "collision", "qp_alpha", "user_task",
                                  "extra_limit", "solver", "hard", "no_shortcut",
                                  "subclass"])
def test_other_configurations_take_the_composable_path(dm, case):
    if case == "hierarchy":
        ctrl = _controller(dm, ik=IKConfig(hierarchical=True))
    elif case == "collision":
        ctrl = _controller(dm, ik=IKConfig(collision=True))
    elif case == "qp_alpha":
        ctrl = _controller(dm, law_p=laws.symmetric(), law_w=laws.symmetric(),
                           cooperation=QPAlpha())
    elif case == "user_task":
        ctrl = _controller(dm, tasks=((RelativeTask(), AbsoluteTask(), DampingTask()),))
    elif case == "extra_limit":
        ctrl = _controller(dm, ik=IKConfig(acceleration_limit=20.0))
    elif case == "solver":
        ctrl = _controller(dm, ik=IKConfig(solver="quadprog"))
    elif case == "no_shortcut":
        assert not ControlTick(dm, _controller(dm), 0.002, unconstrained_first=False).fused
        return
    elif case == "subclass":  # a user's task built on a built-in one: its own fill may differ

        @dataclasses.dataclass(frozen=True)
        class Mine(RelativeTask):
            pass

        ctrl = _controller(dm, tasks=((Mine(), AbsoluteTask()),))
    else:
        ctrl = _controller(dm, ik=IKConfig(hard_relative=True))
    assert not ControlTick(dm, ctrl, 0.002).fused


def test_built_in_tasks_and_limits_given_explicitly_take_the_fused_path(dm):
    ctrl = _controller(dm, tasks=((RelativeTask(weight=500.0), AbsoluteTask(weight=2.0),
                                   PostureTask(weight=1e-3, gain=2.0)),),
                       limits=(JointPositionLimit(gain=0.5), JointVelocityLimit()))
    _run_both(dm, ctrl, ticks=300)


def test_a_command_leaves_its_state_alone_and_can_be_repeated(dm):
    fused = ControlTick(dm, _controller(dm), 0.002)
    s = LoopState(0.0, np.array(dm.q_home, dtype=float), 0.5, 0.5, np.zeros(dm.n_joints))
    q = s.q.copy()
    a = fused.command(s)
    b = fused.command(s)
    np.testing.assert_array_equal(s.q, q)
    _same_info(a, b, 0)
    a.qdot[:] = 0.0  # the command's arrays are its own, not the tick's buffers
    assert np.any(fused.command(s).qdot)


def test_more_task_sets_and_odd_states_agree(dm):
    # duplicated and zero-weight tasks, a posture with its own target, then a NaN joint
    q_t = tuple(np.asarray(dm.q_home) + 0.1)
    ctrl = _controller(dm, tasks=((RelativeTask(), RelativeTask(weight=0.0), AbsoluteTask(),
                                   PostureTask(weight=1e-3, target_q=q_t)),))
    _run_both(dm, ctrl, ticks=200)
    fused, plain = _pair(dm, _controller(dm))
    q = np.array(dm.q_home, dtype=float)
    q[2] = np.nan
    s = LoopState(0.0, q, 0.5, 0.5, np.zeros(dm.n_joints))
    a, b = fused.command(s), plain.command(s)
    _same_info(a, b, 0)
    assert a.status < 0 and not a.qdot.any()
    # a float32 state (compiled once more for its type) gives the same command
    s32 = LoopState(0.0, np.asarray(dm.q_home, dtype=np.float32), 0.5, 0.5,
                    np.zeros(dm.n_joints))
    _same_info(fused.command(s32), plain.command(s32), 0)


def test_a_python_reference_agrees(dm):
    ctrl = _controller(dm)
    p0 = np.asarray(ctrl.p_d)
    ref = FunctionReference(lambda t: (p0 + [0.02 * t, 0.0, 0.0], ctrl.q_d, [0.02, 0, 0],
                                       [0.0, 0.0, 0.0]))
    _run_both(dm, dataclasses.replace(ctrl, reference=ref), ticks=200)


def _accumulate_entrywise(A, v, w, m, dw, dv, R, r):
    """The assembler's H and c as it summed them before (entry by entry), in plain Python."""
    nv = R.shape[0]
    H = np.zeros((nv, nv))
    c = np.zeros(nv)
    for i in range(nv):
        for j in range(i, nv):
            s = float(R[i, j])
            for k in range(m):
                s += float(w[k]) * float(A[k, i]) * float(A[k, j])
            H[i, j] = H[j, i] = s
        H[i, i] += dw[i]
        s = float(r[i]) - float(dv[i])
        for k in range(m):
            s -= float(w[k]) * float(v[k]) * float(A[k, i])
        c[i] = s
    return H, c


@pytest.mark.parametrize("seed", range(4))
def test_accumulate_is_the_entrywise_sum_to_the_bit(seed):
    from dualarm.control.qp import accumulate

    rng = np.random.default_rng(seed)
    rows, nv = 26, 14
    A = rng.normal(size=(rows, nv)) * 10.0 ** rng.integers(-3, 3, size=(rows, 1))
    v, w = rng.normal(size=rows), np.abs(rng.normal(size=rows)) * 10.0 ** rng.integers(-4, 4)
    w[rng.random(rows) < 0.3] = 0.0
    R = rng.normal(size=(nv, nv))  # (not symmetric: the upper triangle counts)
    r, dw, dv = rng.normal(size=nv), np.abs(rng.normal(size=nv)), rng.normal(size=nv)
    m = int(rng.integers(0, rows + 1))
    H, c = np.empty((nv, nv)), np.empty(nv)
    accumulate(A, v, w, m, dw, dv, R, r, H, c)
    H_ref, c_ref = _accumulate_entrywise(A, v, w, m, dw, dv, R, r)
    assert H.tobytes() == H_ref.tobytes() and c.tobytes() == c_ref.tobytes()


@pytest.mark.parametrize("seed", range(3))
def test_level_qp_is_the_numpy_damping_then_accumulate_to_the_bit(seed):
    from dualarm.control.qp import accumulate, count_active, level_qp

    rng = np.random.default_rng(seed)
    rows, nv, n = 26, 16, 14
    A = rng.normal(size=(rows, nv))
    v, w = rng.normal(size=rows), np.abs(rng.normal(size=rows))
    R0, r = rng.normal(size=(nv, nv)), rng.normal(size=nv)
    r0, r1 = 6, 20
    mu_w = float(rng.random()) * 1e-3
    zero = np.zeros(nv)
    R_ref = R0.copy()
    d = np.arange(n)
    R_ref[d, d] += mu_w  # what the cascade did in numpy before
    H_ref, c_ref = np.empty((nv, nv)), np.empty(nv)
    accumulate(A[r0:r1], v[r0:r1], w[r0:r1], r1 - r0, zero, zero, R_ref, r, H_ref, c_ref)
    R, H, c = np.empty((nv, nv)), np.empty((nv, nv)), np.empty(nv)
    level_qp(A, v, w, r0, r1, R0, n, mu_w, zero, R, r, H, c)
    assert R.tobytes() == R_ref.tobytes()
    assert H.tobytes() == H_ref.tobytes() and c.tobytes() == c_ref.tobytes()
    lam = np.where(rng.random(nv + 5) < 0.4, rng.normal(size=nv + 5), 0.0)
    assert count_active(lam, n) == np.count_nonzero(lam[:n])


def test_the_fused_records_are_whole_named_tuples(dm):
    from dualarm.control import TickInfo

    tick = ControlTick(dm, _controller(dm), 0.002)
    assert tick.fused
    st, info = tick.step(tick.initial_state())
    # (built with tuple.__new__, which does not check the field count)
    assert len(info) == len(TickInfo._fields) and len(st) == len(LoopState._fields)
    assert info.goal is None and st.branch is info.branch and st.t == pytest.approx(0.002)
    info = tick.command(st)
    assert len(info) == len(TickInfo._fields)


def test_a_kernel_cached_with_other_record_layouts_is_not_used(dm, monkeypatch):
    from dualarm.control import fused

    ctrl = _controller(dm)
    assert ControlTick(dm, ctrl, 0.002).fused
    monkeypatch.setattr(fused, "_LAYOUT_KEY", fused.layout_key() + 1)  # what a change does
    with pytest.warns(RuntimeWarning, match="record layouts"):
        tick = ControlTick(dm, ctrl, 0.002)
    assert not tick.fused
    assert np.all(np.isfinite(tick.command(tick.initial_state()).qdot))
