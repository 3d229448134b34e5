"""Add your own task and limit to the robot controller without touching the package.

A task gives rows ``J qdot ~ v``; a limit gives bounds or rows ``G qdot <= h``. Here:

* ``LevelHandsTask``: keep the two tools at the same height, ``z2 - z1 -> 0`` (one row,
  ``J = J2_z - J1_z``, ``v = -k (z2 - z1)``), as a lower-priority level below the relative and
  absolute tasks of the cooperative method;
* ``AboveTableLimit``: tool 1 never lower than ``z_min`` (m), one row
  ``-J1_z qdot <= g (z1 - z_min) / dt``. The absolute goal lies 15 cm down, lower than the
  limit lets tool 1 go: the limit binds and the absolute error stops there.

Run: python examples/robot_custom_task.py
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualarm import laws
from dualarm.control import Controller, run_kinematic
from dualarm.control.config import IKConfig
from dualarm.control.limits import JointPositionLimit, JointVelocityLimit, Limit
from dualarm.control.tasks import AbsoluteTask, RelativeTask, Task, TickContext
from dualarm.frames import absolute_frame
from dualarm.relative import RelativeFeedback
from dualarm.robot.kinematics import Kinematics
from dualarm.robot.model import load_default
from dualarm.rotations import quat_conj, quat_mul, quat_rotate


@dataclass(frozen=True)
class LevelHandsTask(Task):
    """``z2 - z1 -> 0`` at the rate ``gain`` (1/s)."""

    gain: float = 2.0
    weight: float = 1.0

    def size(self, ctx: TickContext) -> int:
        return 1

    def fill(self, ctx: TickContext, J: np.ndarray, v: np.ndarray) -> None:
        J[0, :] = 0.0
        J[0, : ctx.n] = ctx.arm_jacobian(2)[2] - ctx.arm_jacobian(1)[2]
        (p1, _), (p2, _) = ctx.tool_pose(1), ctx.tool_pose(2)
        v[0] = -self.gain * (p2[2] - p1[2])


@dataclass(frozen=True)
class AboveTableLimit(Limit):
    """``z1 >= z_min``: ``-J1_z qdot <= gain (z1 - z_min) / dt``."""

    z_min: float = 0.3
    gain: float = 0.5

    def max_rows(self, ctx: TickContext) -> int:
        return 1

    def rows(self, ctx: TickContext, G: np.ndarray, h: np.ndarray) -> int:
        G[0, :] = 0.0
        G[0, : ctx.n] = -ctx.arm_jacobian(1)[2]
        h[0] = self.gain * (ctx.tool_pose(1)[0][2] - self.z_min) / ctx.dt
        return 1


def main() -> None:
    dm = load_default()
    q0 = dm.q_home.copy()
    q0[1] += 0.25  # arm 1 leans forward: its hand starts 5 cm lower than arm 2's
    ks = Kinematics(dm).update(q0)
    p_a, q_a = absolute_frame(ks.p1, ks.q1, ks.p2, ks.q2)
    home = Kinematics(dm).update(dm.q_home)
    rel = RelativeFeedback(kr=2.0, offset=tuple(quat_rotate(quat_conj(home.q1),
                                                            (home.p2 - home.p1) * 0.8)),
                           q_rd=tuple(quat_mul(quat_conj(home.q1), home.q2)))
    z_min = float(min(ks.p1[2], ks.p2[2])) - 0.02
    levels = [[RelativeTask()], [AbsoluteTask()], [LevelHandsTask()]]
    limits = [JointPositionLimit(), JointVelocityLimit(), AboveTableLimit(z_min=z_min)]
    ctrl = Controller(p_d=tuple(p_a + np.array([0.0, 0.0, -0.15])), q_d=tuple(q_a),
                      law_p=laws.law1(), law_w=laws.law3(), relative=rel,
                      ik=IKConfig(hierarchical=True), tasks=levels, limits=limits)
    rec = run_kinematic(dm, ctrl, q0, rate_hz=500.0, duration=4.0)
    kin = Kinematics(dm)
    z1 = np.array([kin.update(q).p1[2] for q in rec.q[::10]])
    end = kin.update(rec.q_final)
    print(f"absolute error {rec.error_p[0]:.3f} -> {rec.error_p[-1]:.4f} m; relative "
          f"{rec.rel_pos[0]:.3f} -> {rec.rel_pos[-1]:.4f} m")
    print(f"tool 1 lowest z {z1.min():.4f} m >= z_min {z_min:.4f} m: {z1.min() >= z_min - 1e-3}")
    print(f"hand heights differ by {abs(end.p2[2] - end.p1[2]) * 1000:.1f} mm at the end "
          f"(started {abs(ks.p2[2] - ks.p1[2]) * 1000:.1f} mm)")
    # the limit holds; the relative task (the top level) converges; the absolute goal lies
    # 15 cm down, below what the table limit allows tool 1, so its error stops where the
    # limit binds
    assert z1.min() >= z_min - 1e-3
    assert rec.rel_pos[-1] < 0.01 * rec.rel_pos[0]
    assert rec.error_p[-1] < rec.error_p[0]


if __name__ == "__main__":
    main()
