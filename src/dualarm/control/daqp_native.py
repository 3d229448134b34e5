"""DAQP's C solver called from compiled code, without a Python call per solve.

The cascade of the hierarchical QP (:mod:`dualarm.control.cascade`) solves two or three
QPs a tick, the weighted QP one where the unconstrained minimiser leaves the box. Through the
Python wrapper (``daqp.solve``) each solve costs, besides DAQP's own work (set-up and
active-set iterations, 2-7 us at 14 variables), about 6 us of argument conversion, output
arrays and the result dictionary. Here the solve is DAQP's C entry point
``daqp_quadprog(DAQPResult*, DAQPProblem*, DAQPSettings*)`` of the very extension module the
``daqp`` package loaded, called through its address from numba.

The three C structures are laid out here as ``ctypes`` structures, copied from the headers
of the DAQP versions in :data:`VERIFIED` (``DAQPProblem``, ``DAQPSettings`` in ``types.h``,
``DAQPResult`` in ``api.h``); the settings are the wrapper's own defaults, read from the
signature of ``daqp.solve``. So that a layout that does not match cannot be used:

* the address is taken only when the installed ``daqp`` distribution's version is in
  :data:`VERIFIED` and the module exports the symbol (the library is opened with
  ``RTLD_NOLOAD``: the loaded copy, or none);
* before first use, :func:`quadprog` solves a small QP with bounds, inequalities and
  equalities both ways and keeps the compiled path only if solution, multipliers and exit
  flag equal the wrapper's to the bit;
* ``DUALARM_NATIVE_DAQP=0`` in the environment turns it off (read once a process, when its
  first QP solved by DAQP is built).

Otherwise :func:`quadprog` returns 0 and the callers use ``daqp.solve``, with the same
results. DAQP is plain C (no error handler that ends the process); it allocates and frees
its workspace inside ``daqp_quadprog``, as the wrapper's call does.
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import inspect
import os
from ctypes import c_double, c_int, c_void_p
from typing import Any, cast

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["VERIFIED", "DaqpCall", "quadprog"]

#: DAQP versions whose C structures are those below (read from their headers).
VERIFIED = frozenset({"0.11.0"})


class Problem(ctypes.Structure):
    """``DAQPProblem``: ``blower <= [x; A x] <= bupper``, the first ``ms`` entries bounds."""

    _fields_ = [("n", c_int), ("m", c_int), ("ms", c_int),
                ("H", c_void_p), ("f", c_void_p), ("A", c_void_p),
                ("bupper", c_void_p), ("blower", c_void_p), ("sense", c_void_p),
                ("break_points", c_void_p), ("nh", c_int), ("problem_type", c_int)]


class Settings(ctypes.Structure):
    """``DAQPSettings``."""

    _fields_ = [("primal_tol", c_double), ("dual_tol", c_double), ("zero_tol", c_double),
                ("pivot_tol", c_double), ("progress_tol", c_double),
                ("cycle_tol", c_int), ("iter_limit", c_int), ("fval_bound", c_double),
                ("eps_prox", c_double), ("eta_prox", c_double), ("rho_soft", c_double),
                ("rel_subopt", c_double), ("abs_subopt", c_double), ("sing_tol", c_double),
                ("refactor_tol", c_double), ("time_limit", c_double), ("w_soft", c_double),
                ("eq_reduction", c_int), ("presolve", c_int)]


class Result(ctypes.Structure):
    """``DAQPResult``: DAQP writes ``x`` (``n``) and ``lam`` (``m``) where they point."""

    _fields_ = [("x", c_void_p), ("lam", c_void_p), ("fval", c_double),
                ("soft_slack", c_double), ("exitflag", c_int), ("iter", c_int),
                ("nodes", c_int), ("solve_time", c_double), ("setup_time", c_double)]


# the fields the compiled code writes or reads, as indices into int32 / uint64 views
M_I32 = Problem.m.offset // 4
A_U64 = Problem.A.offset // 8
EXITFLAG_I32 = Result.exitflag.offset // 4


def _version() -> str | None:
    try:
        return importlib.metadata.version("daqp")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - a vendored daqp
        return None


def _address() -> int:
    """``daqp_quadprog``'s address in the loaded ``daqp`` module, or 0 (see module docs)."""
    if os.environ.get("DUALARM_NATIVE_DAQP", "1") == "0" or ctypes.sizeof(c_void_p) != 8:
        return 0
    if _version() not in VERIFIED:
        return 0
    import daqp

    try:
        mode = (os.RTLD_NOLOAD | os.RTLD_LAZY if hasattr(os, "RTLD_NOLOAD")
                else ctypes.DEFAULT_MODE)
        lib = ctypes.CDLL(daqp.__file__, mode=mode)
        return int(ctypes.cast(lib.daqp_quadprog, c_void_p).value or 0)
    except (OSError, AttributeError, TypeError):  # pragma: no cover - another build
        return 0


def _default_settings(s: Settings) -> None:
    """Set ``s`` to the settings ``daqp.solve`` passes when called without keywords."""
    import daqp

    d = {k: p.default for k, p in inspect.signature(daqp.solve).parameters.items()}
    for field in Settings._fields_:
        name, ctype = field[0], field[1]
        setattr(s, name, (int if ctype is c_int else float)(d[name]))


@intrinsic
def _call_quadprog(typingctx, fn, res, prob, settings):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``daqp_quadprog(res, prob, settings)`` through its address ``fn`` (all uint64)."""
    sig = types.void(types.uint64, types.uint64, types.uint64, types.uint64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        i64 = ir.IntType(64)
        fnty = ir.FunctionType(ir.VoidType(), [i64, i64, i64])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, list(args[1:]))
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, nogil=True)
def solve(fn, addr, prob_i32, prob_u64, res_i32, m_rows, a_ptr):  # type: ignore[no-untyped-def]  # pragma: no cover
    """One DAQP solve of the problem :class:`DaqpCall` describes, with ``m_rows`` rows of A.

    ``addr``: the addresses of the result, problem and settings structures (uint64, 3);
    ``prob_i32``/``prob_u64``: views of the problem structure (to set ``m`` and ``A``, which
    is NULL without rows, as in ``daqp.solve``), ``res_i32`` one of the result (its exit
    flag is returned); ``a_ptr``: the address of the rows' buffer. Nothing is checked.
    """
    prob_i32[M_I32] = prob_i32[0] + m_rows  # m = n bounds + the rows
    prob_u64[A_U64] = np.uint64(a_ptr) if m_rows > 0 else np.uint64(0)
    res_i32[EXITFLAG_I32] = 0
    _call_quadprog(np.uint64(fn), addr[0], addr[1], addr[2])
    return res_i32[EXITFLAG_I32]


class DaqpCall:
    """The structures of one QP's repeated DAQP solves on fixed buffers.

    ``min 1/2 x^T H x + f^T x`` s.t. ``blower[:n] <= x <= bupper[:n]`` and
    ``blower[n + i] <= A[i] x <= bupper[n + i]`` for the first ``m_rows`` rows of ``A``
    (``sense`` as in ``daqp.solve``); DAQP writes ``x`` and ``lam`` (``n + m_rows``).
    Every array must be C-contiguous float64 (``sense`` C int), stay alive and keep its
    place in memory while the object is used: the structures hold their addresses (so the
    object cannot be copied). The shapes are checked here; :func:`solve` checks nothing, its
    ``m_rows`` must be at most :attr:`max_rows`.
    """

    def __init__(self, H: Any, f: Any, A: Any, bupper: Any, blower: Any, sense: Any,
                 x: Any, lam: Any) -> None:
        for a in (H, f, A, bupper, blower, x, lam):
            if a.dtype != np.float64 or not a.flags.c_contiguous:
                raise ValueError("DaqpCall needs C-contiguous float64 arrays")
        if sense.dtype != np.dtype(c_int) or not sense.flags.c_contiguous:
            raise ValueError("DaqpCall needs a C-contiguous C int sense array")
        n = int(H.shape[0])
        #: the largest ``m_rows`` of a solve (``A``'s rows, ``n + rows`` bounds)
        self.max_rows = int(A.shape[0]) if A.ndim == 2 else -1
        m = n + self.max_rows
        if (H.shape != (n, n) or f.shape != (n,) or x.shape != (n,) or A.ndim != 2
                or A.shape[1] != n
                or not all(a.shape == (m,) for a in (bupper, blower, sense, lam))):
            raise ValueError(
                f"DaqpCall needs H (n, n), f and x (n,), A (rows, n), bupper, blower, sense "
                f"and lam (n + rows,); got H {H.shape}, f {f.shape}, x {x.shape}, A {A.shape}, "
                f"bupper {bupper.shape}, blower {blower.shape}, sense {sense.shape}, "
                f"lam {lam.shape}")
        self._keep = (H, f, A, bupper, blower, sense, x, lam)
        self.buffer = np.zeros(ctypes.sizeof(Problem) + ctypes.sizeof(Result)
                                + ctypes.sizeof(Settings) + 16, np.uint8)
        raw = cast(Any, self.buffer)  # (a writable buffer, which numpy's stubs do not say)
        o_res = ctypes.sizeof(Problem)
        o_set = o_res + ctypes.sizeof(Result) + 8
        p = Problem.from_buffer(raw)
        p.n, p.m, p.ms = n, n, n
        p.H, p.f = H.ctypes.data, f.ctypes.data
        p.A = None
        p.bupper, p.blower, p.sense = bupper.ctypes.data, blower.ctypes.data, sense.ctypes.data
        p.break_points, p.nh, p.problem_type = None, 0, 0
        r = Result.from_buffer(raw, o_res)
        r.x, r.lam = x.ctypes.data, lam.ctypes.data
        _default_settings(Settings.from_buffer(raw, o_set))
        base = self.buffer.ctypes.data
        self.addr = np.array([base + o_res, base, base + o_set], np.uint64)
        self.prob_i32 = self.buffer[:ctypes.sizeof(Problem)].view(np.int32)
        self.prob_u64 = self.buffer[:ctypes.sizeof(Problem)].view(np.uint64)
        self.res_i32 = self.buffer[o_res:o_res + ctypes.sizeof(Result)].view(np.int32)
        self.a_ptr = int(A.ctypes.data)

    def __reduce__(self) -> Any:
        # the structures hold the addresses of this process's arrays: a copy (copy, deepcopy,
        # pickle) would solve on the original's memory, or on none in another process
        raise TypeError("a DaqpCall holds memory addresses and cannot be copied or pickled; "
                        "build a new one on the copy's arrays")


def _self_check(fn: int) -> bool:
    """Whether the compiled call gives ``daqp.solve``'s solution, multipliers and flag."""
    import daqp

    rng = np.random.default_rng(7)
    n = 5
    M = rng.standard_normal((n, n))
    H = M @ M.T + n * np.eye(n)
    f = rng.standard_normal(n)
    A = np.ascontiguousarray(rng.standard_normal((3, n)))
    bu = np.r_[np.full(n, 0.3), 0.1, 0.2, 0.05]
    bl = np.r_[np.full(n, -0.3), -1e30, -1e30, 0.05]
    sense = np.zeros(n + 3, dtype=c_int)
    sense[-1] = 5
    x_ref, _, flag_ref, info = daqp.solve(H, f, A, bu, bl, sense.copy())
    x = np.zeros(n)
    lam = np.zeros(n + 3)
    call = DaqpCall(H, f, A, bu, bl, sense, x, lam)
    flag = solve(fn, call.addr, call.prob_i32, call.prob_u64, call.res_i32, 3, call.a_ptr)
    return bool(flag == flag_ref and flag == 1 and np.array_equal(x, x_ref)
                and np.array_equal(lam, info["lam"]))


_CHECKED: list[int] = []


def quadprog() -> int:
    """The checked address of ``daqp_quadprog``, or 0 where the compiled path is not used.

    The first call runs the self-check (module docstring); later ones return its outcome.
    """
    if not _CHECKED:
        fn = 0
        try:
            fn = _address()
            ok = bool(fn) and _self_check(fn)
        except Exception:  # noqa: BLE001 - any surprise (a changed signature, a compile
            ok = False  # error) means the wrapper, not the direct call
        _CHECKED.append(fn if ok else 0)
    return _CHECKED[0]
