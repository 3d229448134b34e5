"""The compiled part of the robot tick: steps 1-4 and 6 of :mod:`dualarm.control.tick`.

:func:`control_kernel` turns MuJoCo's site poses and Jacobians into the cooperative frames, the
errors, the relative command, the law steps and the two task rows ``J = [J_r; J_a]``,
``b = [v_rd; v_a*]`` (world frame, twists ``[p_dot; omega]`` in m/s and rad/s). It is made
only of the compiled core's functions (:mod:`dualarm.core`), the ones the task-space
integrators run too, so both loops compute the same numbers. :mod:`dualarm.control.fused`
calls it inside the one-call weighted tick; :class:`~dualarm.control.tick.ControlTick` calls
it directly on every other path.
"""

from __future__ import annotations

import math

from numba import njit

from dualarm.control.linalg import copy_into
from dualarm.control.stream import filter_target
from dualarm.core import laws as core_laws
from dualarm.core.control import command_channel, dot3, orientation_error, position_error
from dualarm.core.frames import (
    absolute_target_channel,
    carried_branch,
    cts_block,
    cts_orientation,
    ects_position,
)
from dualarm.core.loop import (
    add3,
    feedforward_offset,
    goal_now,
    lyapunov,
    relative_command,
    relative_pose_now,
    safe_rotation_state,
    safe_translation_state,
)
from dualarm.core.quat import from_matrix, qangle, qrotate
from dualarm.core.relative import periodic_factor
from dualarm.core.types import FEEDBACK, PERIODIC, ZOH
from dualarm.robot.kinematics import cooperative_jacobians_into


@njit(cache=True, nogil=True)
def tool_rate(jac1, dof, qdot):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``J_w qdot``: a tool's angular velocity (rad/s, world) from its ``6 x nv`` Jacobian."""
    wx = 0.0
    wy = 0.0
    wz = 0.0
    for j in range(dof.shape[0]):
        d = dof[j]
        wx += jac1[3, d] * qdot[j]
        wy += jac1[4, d] * qdot[j]
        wz += jac1[5, d] * qdot[j]
    return (wx, wy, wz)


@njit(cache=True, nogil=True)
def control_kernel(  # type: ignore[no-untyped-def]
    prm, z_p, z_w, t, jac, dof, site_xpos, site_xmat, given, r_prev, qdot_prev, J, b, info,
    refs, stream, goal_prev,
):  # pragma: no cover - compiled
    """Steps 1-4 and 6 of :mod:`dualarm.control.tick`'s docstring and ``V``, in place.

    ``prm``: a :data:`~dualarm.control.tick_types.TICK` array (1 record); ``z_p``, ``z_w``: the
    law states; ``t``: time (s); ``jac``: ``2 x 6 x nv`` site Jacobians ``[jacp; jacr]``;
    ``dof``: the ``n`` dof addresses; ``site_xpos``/``site_xmat``: MuJoCo's site poses;
    ``given`` (:data:`~dualarm.core.types.GIVEN_SIZE`): ``v_rd`` of a Python relative task
    (``GIVEN``) and a goal or relative pose computed in Python; ``r_prev``: the previous
    tick's ``Q1^-1 (x) Q2`` on its carried branch (the identity at the first tick);
    ``qdot_prev``: the previous tick's joint velocities (the relative feed-forward's tool-1
    rate); ``refs``: the :data:`~dualarm.core.reference.REFERENCE` table of the controller's
    moving goal and relative pose; ``stream``: the streamed target and ``goal_prev`` the
    stream filter's state after the previous tick (:mod:`dualarm.control.stream`, read when
    ``prm.stream``; the new state goes to ``info.goal_state``). Writes
    ``J = [J_r; J_a]``, ``b = [v_rd; v_a*]`` and the
    :data:`~dualarm.control.tick_types.TICK_INFO` record ``info[0]``.

    Returns ``(z_p_next, z_w_next, alpha_p, alpha_w, error_p, error_w, angle, rel_pos,
    rel_rot, V, c_p, c_w)``.
    """
    p = prm[0]
    sc = p.controller
    out = info[0]
    lp = sc.law_p
    lw = sc.law_w
    a_p0 = core_laws.alpha_of(lp.kind, z_p)  # at the tick's law states (recorded)
    a_w0 = core_laws.alpha_of(lw.kind, z_w)
    a_p = a_p0  # the command's: the held alphas (former step) or the new ones (V-safe)
    a_w = a_w0
    x1 = site_xpos[p.site1]
    x2 = site_xpos[p.site2]
    p1 = (x1[0], x1[1], x1[2])
    p2 = (x2[0], x2[1], x2[2])
    q1 = from_matrix(site_xmat[p.site1])
    q2 = from_matrix(site_xmat[p.site2])
    # the branch of Q1^-1 Q2 carried from the previous tick (first tick: from the identity,
    # the shortest path)
    q2, q_r = carried_branch(q1, q2, (r_prev[0], r_prev[1], r_prev[2], r_prev[3]))
    m, _ = cts_block(q1, q2)
    cooperative_jacobians_into(jac[0], jac[1], dof, 0.5, m, J[:6], J[6:])
    p_a = ects_position(p1, p2, 0.5)
    q_a = cts_orientation(q1, q2)
    if p.stream:
        p_d, q_d, v_d, w_d = filter_target(stream, goal_prev, out.goal_state, t, sc.p_d,
                                           sc.q_d, p.max_speed, p.max_acceleration,
                                           p.max_angular_speed, p.max_angular_acceleration,
                                           p.dt)
        if not sc.feedforward_goal:
            v_d = (0.0, 0.0, 0.0)
            w_d = (0.0, 0.0, 0.0)
    else:
        p_d, q_d, v_d, w_d = goal_now(sc, refs, t, given)
    e_p = position_error(p_d, p_a)
    q_e = orientation_error(q_d, q_a)
    eps = (q_e[1], q_e[2], q_e[3])
    f = periodic_factor(t, sc.frequency, sc.phase) if sc.relative == PERIODIC else 0.0
    off, q_rd, vo, wo = relative_pose_now(sc, refs, t, given)
    lin, ang, rel_pos, rel_rot = relative_command(
        sc, True, f, off, q_rd, vo, wo, p1, q1, p2, q2,
        (given[0], given[1], given[2], given[3], given[4], given[5]))
    safe = p.law_step == ZOH
    # rotation channel, then translation (whose p_rd may carry the relative feed-forward)
    c_w = dot3(eps, ang)
    z_w_next = core_laws.step(lw.kind, lw.gamma, lw.k, lw.use_abs, z_w, c_w, p.dt)
    if safe:
        # V-safe step (docs/math.md#v-safe): the laws first, bent toward 1/2 where the
        # predicted V part would rise over the tick, and the command uses the new alphas
        # (the QP then tracks them: the prediction is the task-space one of a tracked tick)
        z_w_next = safe_rotation_state(sc, z_w, z_w_next, q_e, ang, q1, q2, p.dt, q_d, w_d)
        a_w = core_laws.alpha_of(lw.kind, z_w_next)
    v_dw = add3(command_channel(eps, sc.kw, a_w, ang, sc.compensate_w), w_d)
    v_aw = absolute_target_channel(v_dw, ang, a_w)
    if sc.feedforward and sc.relative == FEEDBACK:
        # tool 2's target p1 + R1 o moves by w1 x R1 o as tool 1 turns; fed forward with tool
        # 1's rate under the last tick's command, J1_w qdot_prev (what the QP allowed: where
        # it cannot follow, e.g. at a collision row, this tick's commanded rate would feed
        # forward a motion that does not happen, and the joints chatter;
        # docs/math.md#feedforward)
        w1 = tool_rate(jac[0], dof, qdot_prev)
        ow = qrotate(q1, off)
        lin = feedforward_offset(lin, w1, ow)
    c_p = dot3(e_p, lin)
    z_p_next = core_laws.step(lp.kind, lp.gamma, lp.k, lp.use_abs, z_p, c_p, p.dt)
    if safe:
        z_p_next = safe_translation_state(sc, z_p, z_p_next, e_p, lin, p.dt)
        a_p = core_laws.alpha_of(lp.kind, z_p_next)
    v_dp = add3(command_channel(e_p, sc.kp, a_p, lin, sc.compensate_p), v_d)
    v_ap = absolute_target_channel(v_dp, lin, a_p)
    for i in range(3):
        b[i] = lin[i]
        b[3 + i] = ang[i]
        b[6 + i] = v_ap[i]
        b[9 + i] = v_aw[i]
        out.v_ad[i] = v_dp[i]
        out.v_ad[3 + i] = v_dw[i]
    copy_into(out.q_r, q_r)
    copy_into(out.p1, p1)
    copy_into(out.q1, q1)
    copy_into(out.p2, p2)
    copy_into(out.q2, q2)
    copy_into(out.p_a, p_a)
    copy_into(out.q_a, q_a)
    copy_into(out.e_p, e_p)
    copy_into(out.q_e, q_e)
    copy_into(out.p_d, p_d)
    copy_into(out.q_d, q_d)
    for i in range(3):
        out.v_d[i] = v_d[i]
        out.v_d[3 + i] = w_d[i]
    for i in range(6):
        out.v_rd[i] = b[i]
        out.v_a[i] = b[6 + i]
    v = lyapunov(sc, out, z_p, z_w)
    error_p = math.sqrt(dot3(e_p, e_p))
    error_w = math.sqrt(dot3(eps, eps))
    angle = qangle(q_e)
    out.c_p = c_p
    out.c_w = c_w
    out.rel_pos = rel_pos
    out.rel_rot = rel_rot
    out.alpha_p = a_p0
    out.alpha_w = a_w0
    out.error_p = error_p
    out.error_w = error_w
    out.angle = angle
    out.V = v
    out.z_p = z_p_next
    out.z_w = z_w_next
    return (z_p_next, z_w_next, a_p0, a_w0, error_p, error_w, angle, rel_pos, rel_rot, v,
            c_p, c_w)
