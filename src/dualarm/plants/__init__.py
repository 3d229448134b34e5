"""Task-space plants: what the commanded end-effector velocities move.

A plant does not know which law drives it: it maps commanded velocities to state rates
(for adaptive integration) and advances exactly over a zero-order-hold interval (for
discrete-time controllers).
"""

from dualarm.plants.frames import FramePair
from dualarm.plants.points import PointPair

__all__ = ["FramePair", "PointPair"]
