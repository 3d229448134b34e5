"""Closed loops of the ECTS controller on a two-arm model: kinematic and dynamic (MuJoCo)."""

from __future__ import annotations

import copy
import math
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from dualarm.control.compliance import RelativeAdmittance
from dualarm.control.config import IKConfig, JointLimits
from dualarm.control.jam import JamDetector
from dualarm.control.record import Record
from dualarm.control.tick import ControlTick, LoopState
from dualarm.controller import Controller as TaskController
from dualarm.errors import InvalidInputError, ModelError
from dualarm.robot.parts import HeldParts
from dualarm.robot.wrench import contact_forces, measure, part_contact, payload_torques
from dualarm.robot.wrench_kernels import OUT_SIZE as MEASURE_SIZE


def _n_ticks(rate_hz: float, duration: float) -> int:
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise InvalidInputError(f"rate_hz must be > 0, got {rate_hz!r}")
    if not (math.isfinite(duration) and duration > 0):
        raise InvalidInputError(f"duration must be > 0 s, got {duration!r}")
    return max(1, int(round(duration * rate_hz)))


def _check_start(dm: Any, q: Any, limits: JointLimits | None, dt: float,
                 controller: TaskController) -> None:
    """Refuse a start from which the QP's joint position bounds leave no velocity.

    Only with the default limits (a controller without its own ``limits``), whose position
    limit has the gain ``ik.limit_gain``.

    A joint beyond a position limit (``limits``, else the model's) by ``e`` gets the
    bounds ``gain e / dt`` back toward the range, which the velocity limit ``v_max`` allows
    while ``e <= v_max dt / gain`` (a few mrad at 500 Hz: a run chained from another's
    last state, or MuJoCo's soft limits, may leave such a start, and the tick pulls it back
    in). Farther out every QP of the loop fails and the arms never move.

    Raises:
        InvalidInputError: a joint of ``q`` (rad or m) farther outside; the message names
            each such joint, its value and its range.
    """
    if getattr(controller, "limits", None) is not None:
        return  # the controller's own limits: whatever they bound, not checked here
    gain = (getattr(controller, "ik", None) or IKConfig()).limit_gain
    lo = dm.q_min if limits is None else limits.q_min
    hi = dm.q_max if limits is None else limits.q_max
    v = dm.v_max if limits is None else limits.v_max
    bad = dm.limit_violations(q, lo, hi, slack=v * dt / gain)
    if bad:
        raise InvalidInputError(f"q0 is outside the joint limits of {dm.name!r} (farther than "
                                f"one tick at the velocity limit): " + "; ".join(bad))


def run_kinematic(
    dm: Any,
    controller: TaskController,
    q0: ArrayLike | None = None,
    rate_hz: float = 500.0,
    duration: float = 5.0,
    limits: JointLimits | None = None,
) -> Record:
    """Kinematic closed loop: ``q <- q + qdot dt`` exactly, ``dt = 1/rate_hz``.

    Args:
        dm: the two-arm model.
        controller: controller configuration.
        q0: initial joints (rad); default the model's home.
        rate_hz: control rate (Hz).
        duration: simulated time (s).
        limits: joint limits (default the model's).

    Returns:
        The :class:`Record` of ``round(duration * rate_hz)`` ticks.

    Raises:
        InvalidInputError: ``q0`` outside the joint position limits (``limits``, else the
            model's), or a bad ``rate_hz`` or ``duration``.

    """
    n_ticks = _n_ticks(rate_hz, duration)
    tick = ControlTick(dm, controller, 1.0 / rate_hz, limits)
    state = tick.initial_state(q0)
    _check_start(dm, state.q, limits, 1.0 / rate_hz, controller)
    rec = Record.allocate(n_ticks, tick.n, rate_hz, "kinematic")
    moving = tick.moving_goal
    for k in range(n_ticks):
        new, info = tick.step(state)
        rec.put(k, state.t, state.q, info)
        if moving:
            rec.put_goal(k, tick.info)
        state = new
    rec.q_final = state.q.copy()
    return rec


def run_dynamic(
    dm: Any,
    controller: TaskController,
    q0: ArrayLike | None = None,
    rate_hz: float = 250.0,
    duration: float = 5.0,
    physics_dt: float = 1e-3,
    limits: JointLimits | None = None,
    held: HeldParts | None = None,
    admittance: RelativeAdmittance | None = None,
    jam: JamDetector | None = None,
    payload: bool = True,
) -> Record:
    """Dynamic closed loop: MuJoCo ``mj_step`` at ``physics_dt``, control at ``rate_hz``.

    The joint-velocity command is held for ``round(1 / (rate_hz physics_dt))`` physics steps.
    Velocity actuators receive ``ctrl = qdot``; position actuators receive
    ``q_cmd <- q_cmd + qdot dt`` (``q_cmd`` starts at ``q0``). The controller reads the
    measured joint positions each tick; the law states are advanced by the controller.

    With ``held`` (a scene of :func:`dualarm.robot.parts.build_scene` whose model is ``dm``)
    the record also holds, after each tick's physics steps, the wrist wrenches, contact
    forces, grasp errors, part poses, the internal wrench of a part held by both hands and
    the peg's insertion (:class:`Record`). ``admittance`` makes the relative task compliant
    (:mod:`dualarm.control.compliance`: the relative reference gives way to the measured
    internal force; a part held by both hands only). ``jam`` stops the run at a jam
    (:mod:`dualarm.control.jam`; the peg scene only) and puts why in ``Record.event``.

    Raises:
        ModelError: the model has no actuator per controlled joint, or actuators that are
            neither velocity nor position servos.
        InvalidInputError: ``admittance`` or ``jam`` without a scene they apply to, or
            ``q0`` outside the joint position limits (``limits``, else the model's).

    """
    _n_ticks(rate_hz, duration)  # validates both
    if not (math.isfinite(physics_dt) and 0 < physics_dt <= 1.0 / rate_hz):
        raise InvalidInputError(
            f"physics_dt must be in (0, 1/rate_hz = {1.0 / rate_hz}] s, got {physics_dt!r}"
        )
    ratio = 1.0 / (rate_hz * physics_dt)
    if abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise InvalidInputError(
            f"the control period 1/rate_hz = {1.0 / rate_hz:g} s must be a whole number of "
            f"physics steps of {physics_dt:g} s (e.g. rate_hz = "
            f"{1.0 / (max(1, round(ratio)) * physics_dt):g})"
        )
    act = getattr(dm, "actuator_ids", None)
    kind = getattr(dm, "actuator_kind", None)
    if act is None or kind not in ("velocity", "position"):
        raise ModelError(
            f"run_dynamic needs one velocity or position actuator per controlled joint; "
            f"model {getattr(dm, 'name', '?')!r} has actuator kind {kind!r}"
        )
    both = held is not None and len(held.parts) == 1
    if admittance is not None and not both:
        raise InvalidInputError("a compliant relative task (admittance) needs a part held by "
                                "both hands (dualarm.robot.parts.CarriedBox)")
    if jam is not None and (held is None or held.kind != "peg_in_hole"):
        raise InvalidInputError(f"jam detection needs the peg-in-hole scene, got "
                                f"{None if held is None else held.kind!r}")
    if held is not None:
        held.check_model(dm)
        if q0 is None:
            q0 = held.q0  # the start the parts were placed at
        elif np.shape(q0) != held.q0.shape or not np.allclose(q0, held.q0, atol=1e-9):
            raise InvalidInputError(
                "q0 must be the start the scene placed its parts at (HeldParts.q0; build the "
                "scene with dualarm.robot.parts.build_scene(scene, q0) for another start)")
    substeps = max(1, int(round(ratio)))
    dt = substeps * physics_dt
    n_ticks = _n_ticks(1.0 / dt, duration)  # the real control period
    tick = ControlTick(dm, controller, dt, limits)
    state = tick.initial_state(q0)
    _check_start(dm, state.q, limits, 1.0 / rate_hz, controller)
    model = _copy_model(dm.model)
    model.opt.timestep = physics_dt
    data = mujoco.MjData(model)
    data.qpos[:] = getattr(dm, "qpos_home", model.qpos0)
    qidx = np.asarray(dm.qpos_idx)
    act = np.asarray(act)
    data.qpos[qidx] = state.q
    mujoco.mj_forward(model, data)
    q_cmd = state.q.copy()
    rec = Record.allocate(n_ticks, tick.n, 1.0 / dt, "dynamic")
    moving = tick.moving_goal
    if held is not None:
        rec.allocate_parts(model.nq, len(held.parts))
    prm_rel = tick.params["controller"]
    offset0 = np.array(prm_rel["offset"], dtype=np.float64)
    if admittance is not None:
        admittance.reset()
    if jam is not None:
        jam.reset()
    buf = np.empty(MEASURE_SIZE)
    done = n_ticks
    for k in range(n_ticks):
        q_meas = data.qpos[qidx].copy()
        state = LoopState(state.t, q_meas, state.z_p, state.z_w, state.qdot, state.branch,
                          state.goal)
        info = tick.command(state)
        rec.put(k, state.t, q_meas, info)
        if moving:
            rec.put_goal(k, tick.info)
        if kind == "velocity":
            data.ctrl[act] = info.qdot
        else:
            q_cmd = q_cmd + info.qdot * dt
            data.ctrl[act] = q_cmd
        if held is not None and payload:
            payload_torques(dm, data, held, data.qfrc_applied)
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        state = LoopState(state.t + dt, q_meas, info.z_p, info.z_w, info.qdot, info.branch,
                          info.goal)
        if held is None:
            continue
        event = _measure(rec, k, dm, data, held, state.t, admittance, jam, dt, buf)
        if admittance is not None:
            prm_rel["offset"] = offset0 + admittance.shift
        if event is not None:
            rec.event = event
            done = k + 1
            break
    if done < n_ticks:
        rec.truncate(done)
    rec.q_final = data.qpos[qidx].copy()
    return rec


def _measure(rec: Record, k: int, dm: Any, data: mujoco.MjData, held: HeldParts, t: float,
             admittance: RelativeAdmittance | None, jam: JamDetector | None,
             dt: float, buf: np.ndarray) -> str | None:
    """Store what the held parts feel after tick ``k``; step the admittance; test for a jam."""
    assert rec.qpos is not None and rec.wrench is not None and rec.contact is not None
    assert rec.grasp_error is not None and rec.part_pose is not None
    assert rec.internal is not None and rec.insertion is not None and rec.shift is not None
    rec.qpos[k] = data.qpos
    measure(dm, data, held, buf)  # one compiled call: wrenches, grasps, poses, ...
    rec.wrench[k] = buf[:12].reshape(2, 6)
    rec.grasp_error[k] = buf[12:16].reshape(2, 2)
    n_parts = len(held.parts)
    rec.part_pose[k] = buf[16:16 + 7 * n_parts].reshape(n_parts, 7)
    con = contact_forces(dm, data, held) if data.ncon else _NO_CONTACT
    rec.contact[k] = con
    if rec.contact_point is not None and con[0] > 0.0:
        rec.contact_point[k] = part_contact(dm, data, held)
    if n_parts == 1:
        rec.internal[k] = buf[30:37]
        if admittance is not None:
            s1 = dm.site_ids[0]
            rec.shift[k] = admittance.update(buf[30:33], data.site_xmat[s1].reshape(3, 3), dt)
        return None
    rec.insertion[k] = buf[37:39]
    if jam is not None:
        return jam.update(t, float(buf[37]), float(con[0]), float(buf[38]))
    return None


_NO_CONTACT = np.zeros(3)


def _copy_model(model: mujoco.MjModel) -> mujoco.MjModel:
    return copy.deepcopy(model)
