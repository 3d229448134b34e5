"""Faults injected into the kinematic robot loop (dualarm.control.faults): safe, reported.

The default two-Panda model at 500 Hz for 5 s, each fault active in [0.5, 1.0) s (the
unreachable target in [0.5, 0.75) s). For every
fault: the true joints never leave their limits, every value stays finite, the applied speeds
stay within v_max, the record says on which ticks the fault acted and what the guard did,
and once the fault clears the errors come back to within 2x the fault-free run's (or 5 mm /
5e-3); after a 2 s excursion towards the unreachable target they decay at the controller's
nominal rate (with the default null-space posture task; without it, not). The figures of
benchmarks/bench_faults.py are in docs/guide/reliability.md.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualarm import laws
from dualarm.control import Controller, ControlTick
from dualarm.control import faults as F
from dualarm.control.config import make_limits
from dualarm.errors import InvalidInputError
from dualarm.frames import absolute_frame
from dualarm.relative import RelativeFeedback
from dualarm.robot.model import load_default
from dualarm.rotations import quat_conj, quat_mul, quat_rotate

RATE, T, START, STOP = 500.0, 5.0, 0.5, 1.0


@pytest.fixture(scope="module")
def dm():
    return load_default()


@pytest.fixture(scope="module")
def ctrl(dm):
    tick = ControlTick(dm, Controller(p_d=(0.4, 0.0, 0.5)), 0.002)
    tick.command(tick.initial_state())
    info = tick.info
    p1, q1, p2, q2 = info["p1"], info["q1"], info["p2"], info["q2"]
    off = quat_rotate(quat_conj(q1), p2 - p1)
    p_a, q_a = absolute_frame(p1, q1, p2, q2)
    return Controller(p_d=tuple(p_a + np.array((0.08, 0.05, -0.06))), q_d=tuple(q_a),
                      law_p=laws.law1(), law_w=laws.law3(),
                      relative=RelativeFeedback(kr=2.0, offset=tuple(off * 0.9),
                                                q_rd=tuple(quat_mul(quat_conj(q1), q2))))


@pytest.fixture(scope="module")
def base(dm, ctrl):
    return F.run_guarded(dm, ctrl, [], rate_hz=RATE, duration=T)


W = {"start": START, "stop": STOP}
FAULTS = {
    "saturation": F.VelocitySaturation(**W, fraction=0.02),
    "stuck": F.StuckJoint(**W, joint=1),
    "noise": F.EncoderNoise(**W, amplitude=5e-4),
    "drop": F.DroppedTicks(**W, every=2),
    "jitter": F.TimeJitter(**W, fraction=0.3),
    "infeasible": F.InfeasibleQP(**W),
    "unreachable": F.UnreachableTarget(START, START + 0.25),
    "nan": F.ModelNaN(**W, joint=0),
    "huge": F.HugeRelative(**W),
}


def _safe(dm, rec) -> None:
    assert rec.limit_violation.max() == 0.0
    assert np.all(np.isfinite(rec.q)) and np.all(np.isfinite(rec.applied))
    assert np.all(np.abs(rec.applied) <= np.asarray(dm.v_max) * (1 + 1e-12))
    q = rec.q
    assert np.all(q >= np.asarray(dm.q_min)) and np.all(q <= np.asarray(dm.q_max))


@pytest.mark.parametrize("name", sorted(FAULTS))
def test_fault_is_safe_reported_and_recovered(dm, ctrl, base, name) -> None:
    fault = FAULTS[name]
    rec = F.run_guarded(dm, ctrl, [fault], rate_hz=RATE, duration=T, seed=3)
    _safe(dm, rec)
    window = (rec.t >= fault.start) & (rec.t < fault.stop)
    np.testing.assert_array_equal(rec.fault != 0, window)
    assert np.all(rec.fault[window] == F.FAULT_BITS[name])
    outside = ~window
    # outside the window nothing is rejected or held, and the QP always solves
    for bit in (F.REJECT_MEASUREMENT, F.REJECT_COMMAND, F.HELD, F.QP_FALLBACK):
        assert rec.count(bit, outside) == 0
    assert np.all(rec.applied[outside] == rec.qdot[outside])
    # recovered: at T back within max(2x the fault-free errors, 5 mm / 5e-3), and still
    # converging (lower than at the end of the window)
    end = int(np.flatnonzero(window)[-1])
    assert rec.error_p[-1] <= max(2 * base.error_p[-1], 5e-3), rec.error_p[-1]
    assert rec.error_w[-1] <= max(2 * base.error_w[-1], 5e-3), rec.error_w[-1]
    if np.isfinite(rec.error_p[end]):
        assert rec.error_p[-1] < rec.error_p[end]
    assert np.isfinite(rec.alpha_p[-1]) and np.isfinite(rec.alpha_w[-1])


def test_saturation_is_applied(dm, ctrl) -> None:
    f = FAULTS["saturation"]
    rec = F.run_guarded(dm, ctrl, [f], rate_hz=RATE, duration=T)
    w = rec.fault != 0
    assert np.all(np.abs(rec.applied[w]) <= 0.02 * np.asarray(dm.v_max) + 1e-15)
    assert np.any(rec.applied[w] != rec.qdot[w])  # it did cut the command


def test_stuck_joint_does_not_move(dm, ctrl) -> None:
    rec = F.run_guarded(dm, ctrl, [FAULTS["stuck"]], rate_hz=RATE, duration=T)
    w = np.flatnonzero(rec.fault != 0)
    assert np.all(rec.applied[w, 1] == 0.0) and np.any(rec.qdot[w, 1] != 0.0)
    assert np.ptp(rec.q[w[0]:w[-1] + 2, 1]) == 0.0


def test_noise_is_bounded_and_reproducible(dm, ctrl) -> None:
    a = F.run_guarded(dm, ctrl, [FAULTS["noise"]], rate_hz=RATE, duration=1.2, seed=5)
    b = F.run_guarded(dm, ctrl, [FAULTS["noise"]], rate_hz=RATE, duration=1.2, seed=5)
    w = a.fault != 0
    d = np.abs(a.q_meas[w] - a.q[w])
    assert d.max() <= 5e-4 and d.max() > 1e-4
    np.testing.assert_array_equal(a.q, b.q)  # same seed, same run


def test_dropped_ticks_hold_the_previous_command(dm, ctrl) -> None:
    rec = F.run_guarded(dm, ctrl, [FAULTS["drop"]], rate_hz=RATE, duration=1.2)
    k = np.flatnonzero(rec.fault != 0)
    held = (rec.guard & F.HELD) != 0
    np.testing.assert_array_equal(held[k], k % 2 == 0)
    for i in k[k % 2 == 0]:
        np.testing.assert_array_equal(rec.qdot[i], rec.qdot[i - 1])
        assert np.isnan(rec.V[i])  # no controller tick ran


def test_jitter_changes_the_real_period_only(dm, ctrl) -> None:
    rec = F.run_guarded(dm, ctrl, [FAULTS["jitter"]], rate_hz=RATE, duration=1.2)
    dt = np.diff(rec.t_true)
    w = (rec.fault[:-1] != 0)
    assert np.all(dt[w] >= 0.7 / RATE - 1e-15) and np.all(dt[w] <= 1.3 / RATE + 1e-15)
    assert np.ptp(dt[w]) > 0.1 / RATE
    np.testing.assert_allclose(dt[~w], 1.0 / RATE, rtol=1e-9)


def test_infeasible_qp_falls_back_and_is_counted(dm, ctrl) -> None:
    rec = F.run_guarded(dm, ctrl, [FAULTS["infeasible"]], rate_hz=RATE, duration=1.2)
    w = rec.fault != 0
    assert np.all(rec.status[w] < 0) and np.all(rec.status[~w] > 0)
    assert rec.count(F.QP_FALLBACK) == int(w.sum())
    assert np.all(rec.qdot[w] == 0.0)
    # alpha is controller state: it keeps adapting while the QP fails
    assert np.ptp(rec.alpha_p[w]) > 0.0


def test_nan_from_the_model_is_rejected_and_laws_held(dm, ctrl) -> None:
    rec = F.run_guarded(dm, ctrl, [FAULTS["nan"]], rate_hz=RATE, duration=1.2)
    w = np.flatnonzero(rec.fault != 0)
    assert rec.count(F.REJECT_MEASUREMENT) == w.size
    assert np.all(np.isnan(rec.q_meas[w, 0])) and np.all(rec.qdot[w] == 0.0)
    assert np.all(np.isnan(rec.alpha_p[w]))
    # the law states were held over the rejected ticks (a NaN never reaches alpha)
    z = rec.z_p[w[0]:w[-1] + 2]
    assert np.all(z == z[0]) and np.all(rec.z_w[w[0]:w[-1] + 2] == rec.z_w[w[0]])
    assert np.isfinite(rec.alpha_p[w[-1] + 1])


def test_huge_relative_velocity_cannot_poison_alpha(dm, ctrl) -> None:
    # the model of the relative motion returns 1e300: every QP of the window fails (zero
    # velocity), and law 3 would take alpha_w to ~1e300 (alpha -> 1/2 + c / k, no a-priori
    # bound), which keeps every later QP failing long after the fault clears; the guard holds
    # such a law state instead
    # such a law state instead. Shown with the former law step: the V-safe step (default)
    # already refuses such a law state (V would rise with it), see below.
    f = F.HugeRelative(**W)
    rec = F.run_guarded(dm, ctrl, [f], rate_hz=RATE, duration=2.0, law_step="frozen")
    w = rec.fault != 0
    assert rec.count(F.LAW_HELD) == int(w.sum()) == rec.count(F.QP_FALLBACK)
    assert np.all(rec.status[~w] > 0) and np.all(np.abs(rec.alpha_w[~w] - 0.5) < 1.0)
    raw = F.run_guarded(dm, ctrl, [f], rate_hz=RATE, duration=2.0,
                        guard=F.Guard(alpha_bound=1e308), law_step="frozen")
    assert np.all(raw.status[raw.t >= STOP] < 0)  # without the bound: no recovery
    assert np.max(np.abs(raw.alpha_w)) > 1e100
    # the V-safe step bends the law's step back toward 1/2: alpha stays bounded and the
    # loop recovers after the fault even without the guard's bound
    safe = F.run_guarded(dm, ctrl, [f], rate_hz=RATE, duration=2.0,
                         guard=F.Guard(alpha_bound=1e308))
    assert np.max(np.abs(safe.alpha_w[np.isfinite(safe.alpha_w)] - 0.5)) < 1.0
    assert np.all(safe.status[safe.t >= STOP] > 0)


def test_unreachable_target_is_bounded(dm, ctrl) -> None:
    rec = F.run_guarded(dm, ctrl, [F.UnreachableTarget(**W)], rate_hz=RATE, duration=1.2)
    _safe(dm, rec)
    w = np.flatnonzero(rec.fault != 0)
    assert rec.error_p[w[-1]] > 1.0  # the target is 2 m away: it really is out of reach
    assert np.max(np.abs(rec.applied)[w] / np.asarray(dm.v_max)) == pytest.approx(1.0)
    assert np.all(np.isfinite(rec.V)) and np.max(rec.V) < 10.0


def test_long_unreachable_target_recovers(dm, ctrl) -> None:
    # 2 s towards a target 2 m out of reach stretch both arms (their elbows straight: the
    # folding direction is singular). When the target returns, the null-space posture task
    # (IKConfig.null_posture_weight, on by default) picks the fold of home and the errors
    # then decay at the controller's nominal rates: |e_p| as exp(-Kp t) (measured at most
    # 1.12x that; 0.44 m -> 10 mm in 3.90 s, exp(-Kp t) alone 3.79 s), |eps_e| as
    # exp(-Kw t / 2)
    stop = 2.5
    fault = F.UnreachableTarget(0.5, stop)
    rec = F.run_guarded(dm, ctrl, [fault], rate_hz=RATE, duration=stop + 5.0)
    _safe(dm, rec)
    after = rec.t >= stop
    t, e, ew = rec.t[after] - stop, rec.error_p[after], rec.error_w[after]
    kp, kw = float(ctrl.kp[0]), float(ctrl.kw[0])
    assert e[0] > 0.3  # the arms really were far out
    assert np.max(e / (e[0] * np.exp(-kp * t))) <= 1.25
    late = np.flatnonzero(e > 1e-2)
    assert t[late[-1] + 1] <= 4.5
    assert ew[-1] <= 1.5 * ew[0] * np.exp(-0.5 * kw * t[-1])
    # (without the task the second arm used to fold into its joint-4 limit and stay there:
    # documented in benchmarks/bench_faults.py and docs/guide/reliability.md, not pinned here, so
    # that a better IK does not fail this test)


def test_all_faults_at_once(dm, ctrl, base) -> None:
    fl = [F.VelocitySaturation(0.5, 0.6, fraction=0.02), F.StuckJoint(0.6, 0.7, joint=1),
          F.EncoderNoise(0.5, 1.0), F.DroppedTicks(0.7, 0.8), F.TimeJitter(0.5, 1.0),
          F.InfeasibleQP(0.8, 0.85), F.UnreachableTarget(0.85, 0.92), F.HugeRelative(0.92, 0.95),
          F.ModelNaN(0.95, 1.0)]
    rec = F.run_guarded(dm, ctrl, fl, rate_hz=RATE, duration=T)
    _safe(dm, rec)
    for bit in F.FAULT_BITS.values():
        assert np.any(rec.fault & bit)
    assert rec.error_p[-1] <= max(2 * base.error_p[-1], 5e-3)


def test_guard_margin_keeps_noisy_joints_inside(dm, ctrl) -> None:
    # a +-0.02 rad box around home: the arms press against it at once, with encoder noise
    # and jitter the whole time. The default guard keeps the TRUE joints inside; without its
    # margin they leave the box (0.76 mrad measured) - the margin is what does it
    qh = np.asarray(dm.q_home)
    lim = make_limits(qh - 0.02, qh + 0.02, dm.v_max)
    fl = [F.EncoderNoise(0.0, 1.0, amplitude=5e-4), F.TimeJitter(0.0, 1.0, fraction=0.3)]
    ok = F.run_guarded(dm, ctrl, fl, rate_hz=RATE, duration=1.0, limits=lim)
    bad = F.run_guarded(dm, ctrl, fl, rate_hz=RATE, duration=1.0, limits=lim,
                        guard=F.Guard(margin=0.0, jitter=0.0))
    assert ok.limit_violation.max() == 0.0 and ok.count(F.POSITION_CLAMP) > 0
    assert bad.limit_violation.max() > 1e-4


@settings(max_examples=300, deadline=None, derandomize=True)
@given(u=st.lists(st.floats(-1.5, 1.5), min_size=4, max_size=4),
       v=st.lists(st.floats(-10.0, 10.0), min_size=4, max_size=4),
       margin=st.floats(0.0, 0.01), jitter=st.floats(0.0, 1.0), dt=st.floats(1e-4, 0.1))
def test_guard_clip_bounds(u, v, margin, jitter, dt) -> None:
    lim = make_limits([-1.0] * 4, [1.0] * 4, [0.5, 1.0, 2.0, 4.0])
    q = np.array(u)
    out, bits = F.Guard(margin, jitter).clip(np.array(v), q, lim, dt)
    assert np.all(np.abs(out) <= lim.v_max)
    h = dt * (1 + jitter)
    inside = (q >= -1 + margin) & (q <= 1 - margin)
    nxt = q + out * h
    # from inside the inner box, one (slow or jittered) tick never leaves it
    assert np.all(nxt[inside] <= 1 - margin + 1e-12) and np.all(nxt[inside] >= -1 + margin - 1e-12)
    # from outside, the command points back in
    assert np.all(out[q > 1 - margin] <= 0.0) and np.all(out[q < -1 + margin] >= 0.0)
    assert bool(bits & F.VELOCITY_CLAMP) == bool(np.any(np.abs(v) > lim.v_max))


def test_bad_fault_input() -> None:
    with pytest.raises(InvalidInputError, match="start"):
        F.EncoderNoise(start=2.0, stop=1.0)
    with pytest.raises(InvalidInputError, match="fraction"):
        F.VelocitySaturation(fraction=0.0)
    with pytest.raises(InvalidInputError, match="every"):
        F.DroppedTicks(every=0)
    with pytest.raises(InvalidInputError, match="margin"):
        F.Guard(margin=-1.0)
    with pytest.raises(InvalidInputError, match="alpha_bound"):
        F.Guard(alpha_bound=0.0)
