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
from typing import Any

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


#: Byte boundary of each structured array in a :class:`Records` buffer.
RECORD_ALIGN = 64


class Records:
    """Structured (record dtype) arrays, zero-initialised, in one uint8 buffer.

    A record array costs about 0.3 us more than a float array at a numba call (its type is
    looked up through the dtype's fields); the compiled tick therefore receives the tick's
    three records (parameters, output, references) as this one byte buffer, and views each
    back with its dtype (:func:`dualarm.control.fused.weighted_tick`). Each array starts at a
    multiple of :data:`RECORD_ALIGN` bytes.

    Args:
        parts: name -> ``(dtype, count)`` of each array, in buffer order.

    Attributes:
        buffer: the uint8 buffer.
        offsets: name -> the array's first byte in :attr:`buffer`.
    """

    def __init__(self, parts: dict[str, tuple[np.dtype[Any], int]]) -> None:
        self.offsets: dict[str, int] = {}
        o = 0
        for name, (dtype, count) in parts.items():
            self.offsets[name] = o
            o += -(-dtype.itemsize * count // RECORD_ALIGN) * RECORD_ALIGN
        self.buffer: np.ndarray[Any, np.dtype[np.uint8]] = np.zeros(max(1, o), np.uint8)
        self._views = {name: self.buffer[self.offsets[name]:
                                         self.offsets[name] + dtype.itemsize * count].view(dtype)
                       for name, (dtype, count) in parts.items()}

    def __getitem__(self, name: str) -> np.ndarray[Any, Any]:
        """The structured array named ``name`` (a view of :attr:`buffer`)."""
        return self._views[name]
