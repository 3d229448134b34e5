"""MuJoCo's C functions called from compiled code, without a Python call per use.

The collision rows need one ``mj_geomDistance`` per pair the broad phase passes (about 14 a
tick with the hands at the margin). Called from Python, each costs the binding's argument
conversion and the loop's own bookkeeping, about 0.8 us on top of the distance itself; here
the loop over the pairs is one numba call that calls the C function of the MuJoCo library the
Python bindings loaded (the same shared library, found next to the ``mujoco`` package, opened
only if it is already loaded, and checked to report the bindings' version), so the distances
are the bindings' to the bit.

:data:`GEOM_DISTANCE` (the C function's address) is 0 where the library cannot be found or
does not match (another platform's file layout, a different build) or when the environment
variable ``DUALARM_NATIVE_MUJOCO`` is ``0``; callers then loop in Python over
``mujoco.mj_geomDistance``, with the same results.

What is given up: the bindings turn an error inside MuJoCo (``mju_error``) into a Python
``mujoco.FatalError``; a direct call has no such guard, and MuJoCo's default handler ends the
process. :class:`dualarm.robot.collision.CollisionModel` therefore takes this path only when
every monitored pair is of primitive geoms (:data:`PRIMITIVE_GEOMS`: spheres, capsules,
ellipsoids, cylinders, boxes; not meshes, height fields, SDFs or plugins), whose distance
functions are not known to raise; ``DUALARM_NATIVE_MUJOCO=0`` turns it off everywhere.

The C function is called with the addresses of the ``MjModel`` and ``MjData`` structures
(``._address`` of the binding objects), which must stay alive during the call, through its
address: a ctypes function as a numba argument costs about 3 us a call to unbox, the address
an integer's. The compiled loops check nothing (the geom ids, the array sizes): their
callers, :meth:`CollisionModel.rows <dualarm.robot.collision.CollisionModel.rows>` and
:func:`~dualarm.robot.collision.trajectory_clearance` (the smallest distance of a tick,
:func:`_closest`), pass validated pair lists, their own buffers and an ``MjData`` of the
model, and take this path only for pairs of primitive geoms.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

import mujoco
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["GEOM_DISTANCE", "PRIMITIVE_GEOMS", "library_path"]

#: Geom types whose distances take the compiled path (``mjtGeom`` values).
PRIMITIVE_GEOMS = frozenset(int(t) for t in (
    mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_ELLIPSOID,
    mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_BOX))


def library_path() -> Path | None:
    """The MuJoCo shared library shipped in the ``mujoco`` package, if there is one."""
    here = Path(mujoco.__file__).parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        for p in sorted(here.glob(pattern)):
            if "filament" not in p.name:
                return p
    return None


def _geom_distance() -> int:
    if os.environ.get("DUALARM_NATIVE_MUJOCO", "1") == "0" or ctypes.sizeof(ctypes.c_void_p) != 8:
        return 0
    path = library_path()
    if path is None:
        return 0
    try:
        # RTLD_NOLOAD: the library the bindings loaded, or none (never a second copy)
        mode = (os.RTLD_NOLOAD | os.RTLD_LAZY if hasattr(os, "RTLD_NOLOAD")
                else ctypes.DEFAULT_MODE)
        lib = ctypes.CDLL(str(path), mode=mode)
        version = lib.mj_versionString
        version.restype = ctypes.c_char_p
        if version().decode() != mujoco.mj_versionString():
            return 0
        address = ctypes.cast(lib.mj_geomDistance, ctypes.c_void_p).value
    except (OSError, AttributeError):  # pragma: no cover - another build or platform
        return 0
    return int(address or 0)


GEOM_DISTANCE: int = _geom_distance()
"""The address of ``mj_geomDistance`` in the bindings' library, or 0 (then none is used)."""


@intrinsic
def _call_geom_distance(typingctx, fn, model, data, geom1, geom2, distmax, fromto):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``mj_geomDistance`` called through its address ``fn``.

    The C signature: ``mjtNum (const mjModel*, const mjData*, int, int, mjtNum, mjtNum*)``;
    the pointers are passed as 64-bit integers.
    """
    sig = types.float64(types.uint64, types.uint64, types.uint64, types.int32, types.int32,
                        types.float64, types.uint64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        i64, i32 = ir.IntType(64), ir.IntType(32)
        fnty = ir.FunctionType(ir.DoubleType(), [i64, i64, i32, i32, ir.DoubleType(), i64])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(f, list(args[1:]))

    return sig, codegen


@njit(cache=True, nogil=True)
def _geom_distances(fn, model, data, near, cnt, g1, g2, distmax, dist, fromto):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``dist[k] = mj_geomDistance(model, data, g1[near[k]], g2[near[k]], distmax, fromto[k])``.

    For ``k < cnt``; ``fn``: :data:`GEOM_DISTANCE`; ``model``, ``data``: the structures'
    addresses; ``fromto``: C-contiguous ``(>= cnt, 6)``. Returns how many distances are below
    ``distmax`` (m). Nothing is checked (module docstring).
    """
    hits = 0
    f = np.uint64(fn)
    m = np.uint64(model)
    d_ = np.uint64(data)
    for k in range(cnt):
        i = near[k]
        d = _call_geom_distance(f, m, d_, np.int32(g1[i]), np.int32(g2[i]), distmax,
                                np.uint64(fromto[k].ctypes.data))
        dist[k] = d
        if d < distmax:
            hits += 1
    return hits


@njit(cache=True, nogil=True)
def _closest(fn, model, data, lb, g1, g2, distmax):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``(d, i)``: the smallest of the pairs' distances (capped at ``distmax``, m) and its pair.

    ``i`` is the first pair (in index order) with that distance, as measuring every pair
    would give. Only pairs whose lower bound ``lb[i]`` (m; ``-inf``: none) is not above the
    smallest distance found so far are measured (the pair of the smallest bound first, then
    the others in index order). ``fn``, ``model``, ``data``: as for :func:`_geom_distances`
    (nothing is checked). The caller is :func:`dualarm.robot.collision.trajectory_clearance`.
    """
    f = np.uint64(fn)
    m = np.uint64(model)
    d_ = np.uint64(data)
    null = np.uint64(0)  # no nearest points wanted
    k0 = int(np.argmin(lb))
    lo = _call_geom_distance(f, m, d_, np.int32(g1[k0]), np.int32(g2[k0]), distmax, null)
    lo_i = k0
    for i in range(g1.shape[0]):
        if i == k0 or lb[i] > lo:
            continue
        d = _call_geom_distance(f, m, d_, np.int32(g1[i]), np.int32(g2[i]), distmax, null)
        if d < lo or (d == lo and i < lo_i):
            lo = d
            lo_i = i
    return lo, lo_i
