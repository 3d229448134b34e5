"""Composable joint-velocity tasks (one per file): relative, absolute, frame, posture, damping.

Posture comes plain (:class:`PostureTask`) and in the null space of the cooperative tasks
(:class:`NullSpacePostureTask`, on by default in the weighted QP).

A user task subclasses :class:`Task` (or :class:`JointTask`) and implements ``size`` and
``fill``; see ``examples/robot_custom_task.py``.
"""

from dualarm.control.tasks.absolute import AbsoluteTask
from dualarm.control.tasks.base import JointTask, Task, TickContext
from dualarm.control.tasks.frame import FrameTask
from dualarm.control.tasks.null_posture import NullSpacePostureTask
from dualarm.control.tasks.posture import DampingTask, PostureTask
from dualarm.control.tasks.relative import RelativeTask

__all__ = ["AbsoluteTask", "DampingTask", "FrameTask", "JointTask", "NullSpacePostureTask",
           "PostureTask", "RelativeTask", "Task", "TickContext"]
