"""Typed records of the robot control tick (numpy structured dtypes, read by name in numba).

The compiled tick (:func:`dualarm.control.kernel.control_kernel`) reads its parameters from a
:data:`TICK` record (``prm.controller.kp``, ``prm.controller.law_p.gamma``, ``prm.dt``)
and writes what it computed into a :data:`TICK_INFO` record, never into packed arrays. The
controller part is the task-space :data:`dualarm.core.types.SCENARIO` record of
:meth:`dualarm.controller.Controller.record`, so both loops read the same numbers.

World frame throughout; positions in m, quaternions ``(w, x, y, z)``, twists
``[p_dot; omega]`` (m/s, rad/s).
"""

from __future__ import annotations

import numpy as np

from dualarm.core.types import SCENARIO

TICK = np.dtype(
    [
        ("controller", SCENARIO),  # the cooperative controller (plant FRAMES)
        ("site1", np.int64),       # MuJoCo site id of tool 1
        ("site2", np.int64),       # MuJoCo site id of tool 2
        ("dt", np.float64),        # control period (s): the laws' zero-order-hold step
        ("law_step", np.int64),    # ZOH (V-safe, laws first) or ZOH_FROZEN (former step)
        ("stream", np.bool_),      # the goal is streamed (ControlTick.set_target)
        ("max_speed", np.float64),         # streamed target limits (m/s, m/s^2, rad/s,
        ("max_acceleration", np.float64),  # rad/s^2; inf: none)
        ("max_angular_speed", np.float64),
        ("max_angular_acceleration", np.float64),
    ],
    align=True,
)
"""Parameters of one control tick."""

TICK_INFO = np.dtype(
    [
        ("p1", np.float64, 3), ("q1", np.float64, 4),    # tool 1 pose (q1: mju_mat2Quat sign)
        ("p2", np.float64, 3), ("q2", np.float64, 4),    # tool 2 pose (sign: carried branch)
        ("p_a", np.float64, 3), ("q_a", np.float64, 4),  # CTS absolute frame
        ("e_p", np.float64, 3),                          # p_d - p_a (m)
        ("q_e", np.float64, 4),                          # Q_d (x) Q_a^-1, eta_e >= 0
        ("v_rd", np.float64, 6),                         # desired relative twist v2 - v1
        ("v_ad", np.float64, 6),                         # [Kp e_p; Kw eps_e] (+ compensation)
        ("v_a", np.float64, 6),                          # (Lambda - I/2) v_rd + v_ad
        ("c_p", np.float64), ("c_w", np.float64),        # couplings e_p . p_rd, eps_e . w_rd
        ("rel_pos", np.float64), ("rel_rot", np.float64),  # feedback task errors (m, rad)
        ("alpha_p", np.float64), ("alpha_w", np.float64),  # at the tick's (pre-step) law states
        ("error_p", np.float64),                         # |e_p| (m)
        ("error_w", np.float64),                         # |eps_e|
        ("angle", np.float64),                           # angle of Q_e (rad)
        ("V", np.float64),                               # Lyapunov function
        ("z_p", np.float64), ("z_w", np.float64),        # next law states (after the step)
        ("q_r", np.float64, 4),                          # Q1^-1 Q2 on the carried branch
        ("p_d", np.float64, 3), ("q_d", np.float64, 4),  # the goal at this tick
        ("v_d", np.float64, 6),                          # its twist (fed forward)
        ("goal_state", np.float64, 17),                  # stream filter state after the tick
    ],
    align=True,
)
"""What one control tick computed (a workspace the kernel writes into)."""

#: Entries of a tick's stream input (:meth:`dualarm.control.tick.ControlTick.set_target`):
#: the target ``[p (3), Q (4), v (3), omega (3)]`` (0-12) and a sample counter (13; 0: no
#: sample yet).
STREAM_SIZE = 14
#: Entries of the stream filter's state (``LoopState.goal``): the filtered goal ``[p, Q, v,
#: omega]`` (0-12), initialised (13), the counter of the last sample seen (14), samples
#: rejected so far (15), the time of the tick (16).
GOAL_STATE = 17
