"""The compiled core: the one implementation of dualarm's mathematics.

Small numba functions on tuples and typed records, in modules of one concept each:

* :mod:`~dualarm.core.quat` quaternions, Exp/Log, SO(3) Jacobians;
* :mod:`~dualarm.core.frames` CTS/ECTS frames, the exact ECTS angular block, resolution;
* :mod:`~dualarm.core.control` absolute errors and feedback;
* :mod:`~dualarm.core.laws` each cooperation law's rate, Lyapunov term and discrete step;
* :mod:`~dualarm.core.relative` the relative tasks;
* :mod:`~dualarm.core.metrics` streaming metric accumulators;
* :mod:`~dualarm.core.loop` the task-space closed loop, its integrators and batches;
* :mod:`~dualarm.core.types` the parameter and result records.

The task-space integrators, :func:`dualarm.simulate_batch`, the robot control tick and the
public numpy functions (:mod:`dualarm.rotations`, :mod:`dualarm.frames`,
:mod:`dualarm.feedback`, :mod:`dualarm.laws`, :mod:`dualarm.metrics`) all call these; nothing
else computes them. The tests check them against an independent numpy/scipy oracle.
"""
