"""The robot tick computes the task-space controller: same numbers, same closed loop."""

import numpy as np
import pytest

from dualarm import PeriodicRelative, RelativeFeedback, TaskSpaceProblem
from dualarm import laws as L
from dualarm.control import Controller, ControlTick, LoopState, run_kinematic
from dualarm.core.loop import zoh_step_at
from dualarm.core.types import GIVEN_SIZE, ZOH
from dualarm.frames import absolute_frame
from dualarm.robot import load_model
from dualarm.robot.kinematics import Kinematics
from dualarm.sim import commands, simulate, state_vector


def safe_tick_target(ctrl, cmd, a_p):
    """``v_a*`` (translation) of the V-safe tick: ``v_ad(a_p) + (a_p - 1/2) p_rd``."""
    e = np.asarray(cmd["e_p"])
    p_rd = np.asarray(cmd["v_rd"][:3])
    v_ad = np.asarray(ctrl.kp) * e - ((a_p - 0.5) * p_rd if ctrl.compensate_p else 0.0)
    return v_ad + (a_p - 0.5) * p_rd


def _given_twist(pb, t, x):
    """``v_rd`` for a GIVEN task (unused by the compiled tasks of these tests)."""
    return np.zeros(GIVEN_SIZE)

LAWS = {
    "law1+law3": (L.law1(), L.law3()),
    "law2+law4": (L.law2(alpha0=0.3), L.law4(alpha0=0.7)),
    "constant": (L.constant(0.8), L.constant(0.2)),
}


@pytest.fixture(scope="module")
def dm():
    return load_model("default")


def _relative(kind):
    if kind == "feedback":  # offset and a non-unit q_rd: normalised once, on construction
        return RelativeFeedback((2.0, 3.0, 1.0, 1.5, 2.0, 2.5), (0.0, 0.06, 0.02),
                                (0.9, 0.1, 0.0, 0.05))
    return PeriodicRelative((0.02, 0.0, 0.01, 0.1, 0.0, 0.2), 0.7, 0.3)


@pytest.mark.parametrize("rel", ["feedback", "periodic"])
@pytest.mark.parametrize("pair", sorted(LAWS))
def test_tick_equals_the_task_space_controller(dm, pair, rel):
    rng = np.random.default_rng(20261214)
    lp, lw = LAWS[pair]
    kin = Kinematics(dm)
    for trial in range(5):
        q = dm.q_home + rng.normal(scale=0.15, size=dm.n_joints)
        ks = kin.update(q)
        ctrl = Controller(p_d=tuple(0.5 * (ks.p1 + ks.p2) + rng.normal(scale=0.1, size=3)),
                          q_d=tuple(rng.normal(size=4)), law_p=lp, law_w=lw,
                          kp=(1.0, 2.0, 0.5), kw=(1.5, 1.0, 2.0), relative=_relative(rel),
                          compensate_p=pair == "constant", compensate_w=pair == "constant")
        t = 0.37 * trial
        z_p = lp.initial_state() + (0.1 * trial if lp.adaptive else 0.0)
        z_w = lw.initial_state() - (0.1 * trial if lw.adaptive else 0.0)
        # the former step commands with the held alphas: the controller at this instant
        tick = ControlTick(dm, ctrl, 2e-3, law_step="frozen")
        info = tick.command(LoopState(t, q, z_p, z_w))
        rec = tick.info
        pb = TaskSpaceProblem("frames", ks.p1, ks.p2, ctrl.p_d, q1=ks.q1, q2=ks.q2,
                              controller=ctrl)
        cmd = commands(pb, t, state_vector(pb, ks.p1, ks.q1, ks.p2, ks.q2, z_p, z_w))
        for key in ("e_p", "q_e", "v_rd", "c_p", "c_w", "alpha_p", "alpha_w"):
            np.testing.assert_allclose(rec[key], cmd[key], atol=1e-12, err_msg=key)
        # the QP's target for the absolute task is the paper's model of the absolute motion
        # v_a = (Lambda - I/2) v_rd + v_ad, with the task-space resolution v1, v2
        v_a = 0.5 * (cmd["v1"] + cmd["v2"])
        np.testing.assert_allclose(rec["v_a"], v_a, atol=1e-12)
        assert info.z_p == pytest.approx(lp.step_scalar(z_p, float(cmd["c_p"]), 2e-3),
                                         abs=1e-14)
        assert info.z_w == pytest.approx(lw.step_scalar(z_w, float(cmd["c_w"]), 2e-3),
                                         abs=1e-14)
        # the V-safe step (default): the next law states are those of the task-space
        # digital step with the exact rotation map (which the QP's exact Jacobian realises),
        # and the command uses their alphas
        safe_tick = ControlTick(dm, ctrl, 2e-3)
        safe = safe_tick.command(LoopState(t, q, z_p, z_w))
        pbx = pb.replace(exact_rotation=True)
        x = state_vector(pbx, ks.p1, ks.q1, ks.p2, ks.q2, z_p, z_w)
        nxt = np.empty(16)
        zoh_step_at(pbx.record(), pbx.controller.references(), t, x, _given_twist(pbx, t, x),
                    2e-3, nxt, ZOH)
        assert safe.z_p == pytest.approx(nxt[14], abs=1e-14)
        assert safe.z_w == pytest.approx(nxt[15], abs=1e-14)
        # ... and the command uses their alphas: the absolute target is that of alpha(z+)
        a_p = float(lp.alpha(nxt[14]))
        want = safe_tick_target(ctrl, cmd, a_p)
        np.testing.assert_allclose(safe_tick.info["v_a"][:3], want, atol=1e-12)


def test_kinematic_loop_follows_the_task_space_model(dm):
    """Away from the joint limits the robot's tools move as the task-space frames plant.

    The QP realises ``v_rd`` and ``v_a*`` up to its soft weights (relative 1e3, damping
    1e-6, posture) and the joints are integrated to first order, so the robot's absolute
    error follows the discrete task-space loop at the same rate closely but not exactly.
    """
    home = Kinematics(dm).update(dm.q_home)
    p_a, q_a = absolute_frame(home.p1, home.q1, home.p2, home.q2)
    ctrl = Controller(p_d=tuple(p_a + [0.0, -0.05, 0.03]), q_d=tuple(q_a), law_p=L.law2(),
                      law_w=L.law4(), relative=RelativeFeedback(2.0))
    rec = run_kinematic(dm, ctrl, rate_hz=1000.0, duration=2.0)
    pb = TaskSpaceProblem("frames", home.p1, home.p2, ctrl.p_d, q1=home.q1, q2=home.q2,
                          controller=ctrl, duration=2.0)
    # the robot tick's step: V-safe, with the exact rotation map its Jacobian realises
    tr = simulate(pb.replace(exact_rotation=True), "discrete", rate_hz=1000.0)
    n = rec.error_p.size
    # measured over 2 s from |e_p| = 0.058 m (tools 0.33 m apart, mated to 6 mm): |e_p|
    # within 3.9e-6 m, alpha_p within 4.0e-6, alpha_w within 2.1e-9, V within 1.0e-7
    np.testing.assert_allclose(rec.error_p, tr.error_p[:n], atol=1e-5)
    np.testing.assert_allclose(rec.alpha_p, tr.alpha_p[:n], atol=1e-5)
    np.testing.assert_allclose(rec.alpha_w, tr.alpha_w[:n], atol=1e-7)
    np.testing.assert_allclose(rec.V, tr.V[:n], atol=3e-7)
    assert np.max(np.diff(rec.V)) <= 0.0  # the Lyapunov function of the paper decreases
