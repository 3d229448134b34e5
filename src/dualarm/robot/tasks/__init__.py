"""Composable joint-velocity tasks (one per file): relative, absolute, frame, posture, damping.

Posture comes plain (:class:`PostureTask`) and in the null space of the cooperative tasks
(:class:`NullSpacePostureTask`, on by default in the weighted QP).

A user task subclasses :class:`Task` (or :class:`JointTask`) and implements ``size`` and
``fill``; see ``examples/robot_custom_task.py``.
"""

from dualarm.robot.tasks.absolute import AbsoluteTask
from dualarm.robot.tasks.base import JointTask, Task, TickContext
from dualarm.robot.tasks.frame import FrameTask
from dualarm.robot.tasks.null_posture import NullSpacePostureTask
from dualarm.robot.tasks.posture import DampingTask, PostureTask
from dualarm.robot.tasks.relative import RelativeTask

__all__ = ["AbsoluteTask", "DampingTask", "FrameTask", "JointTask", "NullSpacePostureTask",
           "PostureTask", "RelativeTask", "Task", "TickContext"]
