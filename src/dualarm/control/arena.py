"""Float arrays carved out of one buffer, so that a compiled call takes them as one argument.

Each argument of a numba call costs time at the call (its type is looked up, then it is
unboxed: about 0.14 us an array on the machine of ``docs/guide/benchmarks.md``). The tick's
scratch arrays (tool Jacobians, task rows, the QP's ``H``, ``c``, bounds, solution) are
therefore views into one float64 buffer per owner; the compiled tick receives the buffer and
the offsets, and rebuilds the same views inside (:mod:`dualarm.control.fused`). Python code
keeps using the views as ordinary arrays.
"""

from __future__ import annotations

import math

import numpy as np

from dualarm.rotations import Array


class Arena:
    """Named C-contiguous float64 arrays, zero-initialised, in one buffer.

    Args:
        shapes: name -> shape of each array, in buffer order.

    Attributes:
        buffer: the float64 buffer (1-D) holding every array.
        offsets: name -> index of the array's first element in :attr:`buffer`.
    """

    def __init__(self, shapes: dict[str, tuple[int, ...]]) -> None:
        sizes = {name: math.prod(shape) for name, shape in shapes.items()}
        self.buffer: Array = np.zeros(max(1, sum(sizes.values())))
        self.offsets: dict[str, int] = {}
        self._views: dict[str, Array] = {}
        o = 0
        for name, shape in shapes.items():
            self.offsets[name] = o
            self._views[name] = self.buffer[o:o + sizes[name]].reshape(shape)
            o += sizes[name]

    def __getitem__(self, name: str) -> Array:
        """The view named ``name``."""
        return self._views[name]
