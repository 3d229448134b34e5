"""Typed parameter, state and result records of the compiled core (numpy structured dtypes).

Every kernel reads its parameters by field name (``sc.kp``, ``sc.law_p.gamma``), never by
index in a packed array. A batch is simply an array of these records.

Pose order everywhere: ``(p1, q1, p2, q2)``. The closed-loop state vector is
``[p1 (3), q1 (4), p2 (3), q2 (4), z_p, z_w]`` (:data:`STATE_SIZE` = 16); point plants of
dimension ``n < 3`` use the first ``n`` components (the others stay 0) and keep identity
quaternions; ``z`` is the law state (``logit(alpha)`` for barrier laws, else ``alpha``).
"""

from __future__ import annotations

import numpy as np

# plants, relative tasks and integrators, as stored in the records
POINTS, FRAMES = 0, 1
FEEDBACK, PERIODIC, GIVEN = 0, 1, 2
RK4, ZOH, ZOH_FROZEN = 0, 1, 2  # ZOH: law step first, V-safe; ZOH_FROZEN: the former step

STATE_SIZE = 16

#: Entries of the per-call ``given`` array of the kernels: ``v_rd`` of a Python relative task
#: (0-5), then a goal given per call (``reference = -1``: ``p_d`` 6-8, ``Q_d`` 9-12, ``v_d``
#: 13-15, ``omega_d`` 16-18) and a relative pose given per call (``relative_reference =
#: -1``: offset 19-21, ``Q_rd`` 22-25, their rates in frame 1 26-31).
GIVEN_SIZE = 32
GIVEN_GOAL = 6
GIVEN_RELATIVE = 19
P1, Q1, P2, Q2, ZP, ZW = slice(0, 3), slice(3, 7), slice(7, 10), slice(10, 14), 14, 15

LAW = np.dtype(
    [("kind", np.int64), ("alpha0", np.float64), ("gamma", np.float64), ("k", np.float64),
     ("use_abs", np.bool_)],
    align=True,
)
"""A cooperation law: kind (:mod:`dualarm.core.laws` codes), alpha0, gamma (1/s), k, use_abs."""

SCENARIO = np.dtype(
    [
        ("plant", np.int64),            # POINTS or FRAMES
        ("dim", np.int64),              # spatial dimension of the positions (<= 3)
        ("p_d", np.float64, 3),         # desired absolute position (m)
        ("q_d", np.float64, 4),         # desired absolute orientation (unit)
        ("kp", np.float64, 3),          # diagonal absolute position gain (1/s)
        ("kw", np.float64, 3),          # diagonal absolute orientation gain (1/s)
        ("law_p", LAW),
        ("law_w", LAW),
        ("compensate_p", np.bool_),     # absolute command cancels the split (paper trivial)
        ("compensate_w", np.bool_),
        ("exact_rotation", np.bool_),   # rotation resolved through the exact CTS map
        ("relative", np.int64),         # FEEDBACK, PERIODIC or GIVEN (v_rd supplied per call)
        ("kr", np.float64, 6),          # feedback: diagonal relative gain (1/s)
        ("offset", np.float64, 3),      # feedback: desired p2 - p1 (frame 1 for frames) (m)
        ("q_rd", np.float64, 4),        # feedback: desired Q1^-1 Q2 (unit)
        ("feedforward", np.bool_),      # feedback: p_rd += omega_1 x R1 offset (frames)
        ("amplitude", np.float64, 6),   # periodic: relative displacement amplitude (m, rad)
        ("frequency", np.float64),      # periodic (Hz)
        ("phase", np.float64),          # periodic (rad)
        ("reference", np.int64),        # absolute goal: 0 fixed, > 0 row of the REFERENCE
                                        # table, -1 given per call (GIVEN_GOAL entries)
        ("feedforward_goal", np.bool_),  # v_ad = v_d + Kp e_p, omega_d + Kw eps_e
        ("relative_reference", np.int64),  # relative pose trajectory, as ``reference``
    ],
    align=True,
)
"""A task-space closed loop: controller, relative task and plant kind."""

CONTROL = np.dtype(
    [
        ("v1", np.float64, 6), ("v2", np.float64, 6),  # commanded twists [p_dot; omega]
        ("v_rd", np.float64, 6),                       # desired relative twist v2 - v1
        ("e_p", np.float64, 3), ("q_e", np.float64, 4),  # absolute errors (Q_e: eta_e >= 0)
        ("q1", np.float64, 4), ("q2", np.float64, 4),  # the unit orientations used
        ("c_p", np.float64), ("c_w", np.float64),      # couplings e_p . p_rd, eps_e . w_rd
        ("alpha_p", np.float64), ("alpha_w", np.float64),
        ("rel_pos", np.float64), ("rel_rot", np.float64),  # feedback task errors (m, rad)
        ("v_d", np.float64, 6),                        # the goal's twist (feed-forward)
        ("q_d", np.float64, 4),                        # the goal's orientation now
    ],
    align=True,
)
"""What the controller computes at one instant (a workspace the kernels write into)."""

CHANNEL = np.dtype(
    [("iae", np.float64), ("settling_time", np.float64), ("final_error", np.float64),
     ("threshold", np.float64)],
    align=True,
)
"""Streaming metrics of one error channel; ``settling_time < 0`` means not settled at T."""

METRICS = np.dtype(
    [
        ("position", CHANNEL),
        ("orientation", CHANNEL),
        ("alpha_p_min", np.float64), ("alpha_p_max", np.float64), ("alpha_p_final", np.float64),
        ("alpha_w_min", np.float64), ("alpha_w_max", np.float64), ("alpha_w_final", np.float64),
        ("V_initial", np.float64), ("V_final", np.float64),
        ("V_max_increase", np.float64),  # max over steps of V(k+1) - V(k)
        ("steps", np.int64),             # steps taken (fewer than asked if diverged)
        ("samples", np.int64),           # samples stored in the trajectory buffer
        ("diverged", np.bool_),
    ],
    align=True,
)
"""Metrics of one run, accumulated at every integration step."""

SAMPLE = np.dtype(
    [
        ("t", np.float64),
        ("p1", np.float64, 3), ("q1", np.float64, 4),
        ("p2", np.float64, 3), ("q2", np.float64, 4),
        ("alpha_p", np.float64), ("alpha_w", np.float64),
        ("error_p", np.float64),  # |e_p| (m)
        ("error_w", np.float64),  # |eps_e| of Q_e (dimensionless)
        ("angle", np.float64),    # angle of Q_e (rad)
        ("V", np.float64),
    ],
    align=True,
)
"""One recorded sample of a run."""
