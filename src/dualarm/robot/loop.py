"""Former home of the robot loop; the pieces now live in one module each.

:mod:`dualarm.robot.controller` (:class:`Controller`), :mod:`dualarm.robot.tick`
(:class:`ControlTick`, :class:`LoopState`, :class:`TickInfo`, :func:`control_kernel`),
:mod:`dualarm.robot.record` (:class:`Record`, :func:`save_npz`) and
:mod:`dualarm.robot.loops` (:func:`run_kinematic`, :func:`run_dynamic`). The names are
re-exported here so that existing imports keep working.
"""

from dualarm.robot.controller import Controller
from dualarm.robot.loops import run_dynamic, run_kinematic
from dualarm.robot.record import Record, save_npz
from dualarm.robot.tick import ControlTick, LoopState, TickInfo, control_kernel

__all__ = ["ControlTick", "Controller", "LoopState", "Record", "TickInfo", "control_kernel",
           "run_dynamic", "run_kinematic", "save_npz"]
