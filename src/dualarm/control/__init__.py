"""The cooperative controller on a robot: tasks, limits, one QP per tick, alpha, the loops.

* :mod:`dualarm.control.controller`: :class:`Controller`, the task-space controller
  (:class:`dualarm.Controller`) plus the QP's configuration (:class:`IKConfig`, in
  :mod:`dualarm.control.config`) and optional user task levels, limits and alpha choice;
* :mod:`dualarm.control.tasks` and :mod:`dualarm.control.limits`: one class per task
  (rows ``J qdot ~ v``) and per limit (bounds, or rows ``G qdot <= h``);
* :mod:`dualarm.control.qp`: the assembler, weighted or strictly prioritised;
* :mod:`dualarm.control.alpha`: alpha chosen by the QP or by a manipulability ratio;
* :mod:`dualarm.control.tick`: one control tick (:class:`ControlTick`);
* :mod:`dualarm.control.loops`: :func:`run_kinematic` and :func:`run_dynamic` (MuJoCo
  physics); :mod:`dualarm.control.record`: what a run records (:class:`Record`);
* :mod:`dualarm.control.faults`: injected faults and the guarded loop;
  :mod:`dualarm.control.stream`: streamed targets' rate limiter (:class:`TargetLimits`).
* :mod:`dualarm.control.driver`: :func:`run_driver`, the real-time loop on a robot's
  :class:`JointDriver`; :mod:`dualarm.control.simdriver`: :class:`SimulatedDriver`, MuJoCo
  physics in a thread behind that interface.
* :mod:`dualarm.control.compliance`: :class:`RelativeAdmittance`, the compliant relative task
  for a part held by both hands; :mod:`dualarm.control.jam`: :class:`JamDetector` for an
  insertion (both used by :func:`run_dynamic` with held parts, :mod:`dualarm.robot.parts`).

The plant it drives is :mod:`dualarm.robot`; nothing here imports :mod:`dualarm.render`.
"""

from dualarm.control.alpha import ManipulabilityRatio, QPAlpha
from dualarm.control.compliance import RelativeAdmittance
from dualarm.control.config import IKConfig, JointLimits, make_limits
from dualarm.control.controller import Controller
from dualarm.control.driver import DriverReport, DriverStopError, JointDriver, run_driver
from dualarm.control.jam import JamDetector
from dualarm.control.kernel import control_kernel
from dualarm.control.loops import run_dynamic, run_kinematic
from dualarm.control.record import Record, save_npz
from dualarm.control.simdriver import SimulatedDriver
from dualarm.control.stream import TargetLimits
from dualarm.control.tick import ControlTick, LoopState, TickInfo

__all__ = [
    "ControlTick",
    "Controller",
    "DriverReport",
    "DriverStopError",
    "IKConfig",
    "JamDetector",
    "JointDriver",
    "JointLimits",
    "LoopState",
    "ManipulabilityRatio",
    "QPAlpha",
    "Record",
    "RelativeAdmittance",
    "SimulatedDriver",
    "TargetLimits",
    "TickInfo",
    "control_kernel",
    "make_limits",
    "run_driver",
    "run_dynamic",
    "run_kinematic",
    "save_npz",
]
