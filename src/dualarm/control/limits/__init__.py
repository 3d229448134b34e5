"""Composable joint-velocity limits (one per file): position, velocity, acceleration, collision.

A user limit subclasses :class:`Limit` and overrides ``box`` and/or ``max_rows``/``rows``;
see ``examples/robot_custom_task.py``.
"""

from dualarm.control.limits.base import Limit
from dualarm.control.limits.collision import CollisionLimit
from dualarm.control.limits.joint_acceleration import JointAccelerationLimit
from dualarm.control.limits.joint_position import JointPositionLimit
from dualarm.control.limits.joint_velocity import JointVelocityLimit

__all__ = ["CollisionLimit", "JointAccelerationLimit", "JointPositionLimit",
           "JointVelocityLimit", "Limit"]
