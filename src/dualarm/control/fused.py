"""The weighted tick of the built-in tasks and joint limits in one compiled call.

:meth:`ControlTick.command <dualarm.control.tick.ControlTick.command>` on the default
weighted QP runs, after MuJoCo's kinematics, one numba call, :func:`weighted_tick`, that does
what the composable path does in about ten Python and compiled calls:

1. :func:`~dualarm.control.kernel.control_kernel`: frames, errors, relative command, law
   steps, ``J = [J_r; J_a]`` and ``b = [v_rd; v_a*]``;
2. the rows of the built-in tasks (:class:`~dualarm.control.tasks.RelativeTask`
   ``[J_r 0] x ~ v_rd``, :class:`~dualarm.control.tasks.AbsoluteTask` ``[J_a 0] x ~ v_a*``),
   the targets of :class:`~dualarm.control.tasks.PostureTask` (``k (q_t - q)``) and the
   bounds of :class:`~dualarm.control.limits.JointPositionLimit` and
   :class:`~dualarm.control.limits.JointVelocityLimit`
   (``max(g (q_min - q) / dt, -v_max) <= qdot <= min(g (q_max - q) / dt, v_max)``, ``g``
   the position limit's gain);
3. ``H = sum_t w_t A_t^T A_t + diag(sum_j w_j) + R``, ``c = -sum_t w_t A_t^T v_t -
   sum_j w_j v_j + r`` (row tasks ``t``, joint tasks ``j``;
   :func:`~dualarm.control.qp.accumulate`), plus ``w N`` and ``-w N k (q_t - q)`` of
   :class:`~dualarm.control.tasks.NullSpacePostureTask`;
4. the unconstrained minimiser ``H x = -c`` by Cholesky: if the box holds it, it is the
   optimum (no inequality rows), projected onto the box, and the task residuals follow;
   then ``q_next = q + qdot dt``.

It calls the very functions of the composable path, in the same order, on the same arrays
(the :class:`~dualarm.control.arena.Arena` views of the tick and of its
:class:`~dualarm.control.qp.Assembler`), so its command is the composable one bit for bit
(``tests/test_fused_tick.py``). When the minimiser leaves the box (or ``H`` is not
numerically positive definite), ``H``, ``c`` and the bounds are assembled and the tick hands
them to DAQP (:meth:`Assembler.solve_assembled
<dualarm.control.qp.Assembler.solve_assembled>`), as the composable path does.

The plan is made once, when the tick is built: the model's home (the posture target), the
joint limits, the weights and ``dt`` are read then, as the composable path's caches do. The
fused tick does not update :attr:`ControlTick.ctx <dualarm.control.tick.ControlTick.ctx>`,
which only the composable path's tasks and limits read. ``q`` should be a C-contiguous
float64 array (what :meth:`ControlTick.step <dualarm.control.tick.ControlTick.step>` gives):
another dtype or layout is correct but compiles the kernel once more for it.

numba checks a cached kernel against its own source file only, and this one contains the
code of the functions it calls (:mod:`dualarm.control.kernel`, :mod:`dualarm.control.qp`,
:mod:`dualarm.control.linalg`, the tasks' kernels, :mod:`dualarm.core`): after editing one
of those in a source checkout, remove the ``__pycache__`` folders (an installed package is
rewritten as a whole, so its caches cannot go stale this way). The record layouts
(:mod:`dualarm.control.tick_types`, :mod:`dualarm.core.reference`) are guarded: a cached
kernel built with other layouts is detected (:func:`compiled_layout_key`) and not used.

The fused path is taken only where it computes exactly what the composable one does
(:func:`plan`): the weighted QP solved by DAQP with the unconstrained minimiser first, tasks
of the four built-in types (none hard), the two joint limits and no other limit, and the
cooperation not chosen by the QP. Any user-defined task or limit, a hierarchy, collision
rows or another solver take the composable path.

All constants of the call (dimensions, offsets into the two arenas, dof addresses, task row
ranges and parameters, joint limits) are in one float64 array, the plan (integers are exact
in float64 far beyond these sizes): each argument of a numba call costs about 0.14 us.
"""

from __future__ import annotations

import math
import warnings
import zlib
from typing import Any

import numpy as np
from numba import njit

from dualarm.control.arena import Records
from dualarm.control.kernel import control_kernel
from dualarm.control.limits.joint_position import JointPositionLimit
from dualarm.control.limits.joint_velocity import JointVelocityLimit
from dualarm.control.linalg import cholesky_solve
from dualarm.control.qp import Assembler, accumulate, empty_joint, finish, joint_box
from dualarm.control.tasks.absolute import AbsoluteTask
from dualarm.control.tasks.base import TickContext
from dualarm.control.tasks.kernels import copy_rows
from dualarm.control.tasks.null_posture import NullSpacePostureTask, null_weighted
from dualarm.control.tasks.posture import PostureTask
from dualarm.control.tasks.relative import RelativeTask
from dualarm.control.tick_types import STREAM_SIZE, TICK, TICK_INFO
from dualarm.core.reference import REFERENCE
from dualarm.core.types import GIVEN_SIZE
from dualarm.errors import InvalidInputError
from dualarm.rotations import Array

_TICK_BYTES = TICK.itemsize  # (a dtype's itemsize is not read inside a compiled function)
_INFO_BYTES = TICK_INFO.itemsize
_REFERENCE_BYTES = REFERENCE.itemsize


def layout_key() -> int:
    """A fingerprint of the three record layouts :func:`weighted_tick` views its buffer with."""
    text = repr((TICK.descr, TICK_INFO.descr, REFERENCE.descr,
                 TICK.itemsize, TICK_INFO.itemsize, REFERENCE.itemsize))
    return zlib.crc32(text.encode())


_LAYOUT_KEY = layout_key()


@njit(cache=True)
def compiled_layout_key():  # type: ignore[no-untyped-def]  # pragma: no cover
    """:func:`layout_key` as the cached compiled code of this module saw it.

    The record dtypes are constants of the compiled tick, not part of its signature, and
    numba checks a cached kernel against this file only: a changed
    :mod:`dualarm.control.tick_types` or :mod:`dualarm.core.reference` in a source checkout
    would leave a kernel that reads the buffer with the old layout. :func:`plan` compares the
    two keys and takes the composable path (with a warning) when they differ.
    """
    return _LAYOUT_KEY

#: Task kinds in the plan.
RELATIVE, ABSOLUTE, POSTURE, NULL_POSTURE = 0, 1, 2, 3
_KINDS = {RelativeTask: RELATIVE, AbsoluteTask: ABSOLUTE, PostureTask: POSTURE,
          NullSpacePostureTask: NULL_POSTURE}

#: Header of the plan: the slots, in order.
HEADER = (
    "n", "nv", "rows", "m_acc", "n_tasks", "model_nv", "n_joint_tasks",
    # offsets in the tick's arena
    "jac", "J", "b", "given", "stream",
    # byte offsets in the tick's records and the number of references
    "rec_prm", "rec_info", "rec_refs", "n_refs",
    # offsets in the assembler's arena
    "A", "v", "wacc", "H", "c", "lower", "upper", "L", "x", "residuals", "dw", "dv", "R",
    "r",
    # offsets in the plan itself
    "dof", "starts", "tasks", "q_min", "q_max", "v_max",
    # scalars
    "k_q", "lo_extra", "hi_extra",
    # the tasks whose residuals the tick reports (-1: none)
    "i_rel", "i_abs",
)
_AT = {name: i for i, name in enumerate(HEADER)}
(N, NV, ROWS, M_ACC, N_TASKS, MODEL_NV, N_JOINT, O_JAC, O_J, O_B, O_GIVEN, O_STREAM, O_PRM,
 O_INFO, O_REFS, N_REFS, O_A,
 O_V, O_WACC, O_H, O_C, O_LO, O_HI, O_L, O_X, O_RES, O_DW, O_DV, O_R, O_SR, O_DOF, O_STARTS,
 O_TASKS, O_QMIN, O_QMAX, O_VMAX, K_Q, LO_EXTRA, HI_EXTRA, I_REL, I_ABS) = range(len(HEADER))
#: Floats per task entry: kind, first row, end row, offset of its parameters, weight.
TASK_ENTRY = 5

#: Result codes of :func:`weighted_tick`.
SOLVED, NEEDS_SOLVER, EMPTY_JOINT, NOT_FINITE = 1, 0, 2, -100


@njit(cache=True, nogil=True)
def weighted_tick(  # type: ignore[no-untyped-def]
    records, site_xpos, site_xmat, tws, qws, plan, q, qdot_prev, r_prev, goal_prev, t, z_p, z_w,
):  # pragma: no cover - compiled
    """Steps 1-4 of the module docstring, in place on the two arenas ``tws``, ``qws``.

    The arguments that stay the same from tick to tick come first (the tick passes them as
    one prepared tuple).

    ``records``: the tick's :class:`~dualarm.control.arena.Records` buffer, which holds
    ``prm``, ``info`` and ``refs``; those and ``site_xpos``, ``site_xmat``, ``qdot_prev``,
    ``r_prev``, ``goal_prev``, ``t``, ``z_p``, ``z_w``: as
    :func:`~dualarm.control.kernel.control_kernel`; ``q``: the joints (rad); ``plan``: the
    constants (:func:`plan`). Returns ``(out, code,
    j, qdot, q_next, res_rel, res_abs)``: ``out`` the kernel's tuple, ``code``
    :data:`SOLVED` (``x`` is the QP's solution, projected, residuals written; ``qdot`` a copy
    of it, ``q_next = q + qdot dt`` the kinematic step, ``res_rel``, ``res_abs`` the
    residuals of the relative and absolute tasks, NaN without such a task),
    :data:`NEEDS_SOLVER` (the minimiser leaves the box: ``H``, ``c``, the bounds and rows are
    assembled), :data:`EMPTY_JOINT` (joint ``j``'s bounds cross) or :data:`NOT_FINITE`
    (``qdot``, ``q_next`` empty and the residuals NaN unless solved).
    """
    o = int(plan[O_PRM])
    prm = records[o:o + _TICK_BYTES].view(TICK)
    o = int(plan[O_INFO])
    info = records[o:o + _INFO_BYTES].view(TICK_INFO)
    o = int(plan[O_REFS])
    refs = records[o:o + int(plan[N_REFS]) * _REFERENCE_BYTES].view(REFERENCE)
    n = int(plan[N])
    nv = int(plan[NV])
    rows = int(plan[ROWS])
    mnv = int(plan[MODEL_NV])
    o = int(plan[O_JAC])
    jac = tws[o:o + 12 * mnv].reshape((2, 6, mnv))
    o = int(plan[O_J])
    J = tws[o:o + 12 * n].reshape((12, n))
    o = int(plan[O_B])
    b = tws[o:o + 12]
    o = int(plan[O_GIVEN])
    given = tws[o:o + GIVEN_SIZE]
    o = int(plan[O_STREAM])
    stream = tws[o:o + STREAM_SIZE]
    dof = np.empty(n, np.int64)
    o = int(plan[O_DOF])
    for j in range(n):
        dof[j] = int(plan[o + j])
    out = control_kernel(prm, z_p, z_w, t, jac, dof, site_xpos, site_xmat, given, r_prev,
                         qdot_prev, J, b, info, refs, stream, goal_prev)
    o = int(plan[O_A])
    A = qws[o:o + rows * nv].reshape((rows, nv))
    o = int(plan[O_V])
    v = qws[o:o + rows]
    o = int(plan[O_LO])
    lower = qws[o:o + nv]
    o = int(plan[O_HI])
    upper = qws[o:o + nv]
    n_tasks = int(plan[N_TASKS])
    tk = int(plan[O_TASKS])
    for e in range(n_tasks):  # the rows of the row tasks (Assembler.fill)
        base = tk + TASK_ENTRY * e
        kind = int(plan[base])
        r0 = int(plan[base + 1])
        r1 = int(plan[base + 2])
        if kind == RELATIVE:
            copy_rows(A[r0:r1], J[:6], v[r0:r1], b[:6], n)
        elif kind == ABSOLUTE:
            copy_rows(A[r0:r1], J[6:], v[r0:r1], b[6:], n)
    oq0 = int(plan[O_QMIN])
    oq1 = int(plan[O_QMAX])
    ovm = int(plan[O_VMAX])
    joint_box(q, plan[oq0:oq0 + n], plan[oq1:oq1 + n], plan[K_Q], plan[ovm:ovm + n], lower,
              upper, plan[LO_EXTRA], plan[HI_EXTRA])
    j = empty_joint(lower, upper, n)
    none = np.empty(0)
    nan = math.nan
    if j >= 0:
        return out, EMPTY_JOINT, j, none, none, nan, nan
    o = int(plan[O_DW])
    dw = qws[o:o + nv]
    o = int(plan[O_DV])
    dv = qws[o:o + nv]
    if int(plan[N_JOINT]) > 0:  # the joint tasks' w I and w v (Assembler.weighted)
        for i in range(nv):
            dw[i] = 0.0
            dv[i] = 0.0
        for e in range(n_tasks):
            base = tk + TASK_ENTRY * e
            if int(plan[base]) == POSTURE:
                r0 = int(plan[base + 1])
                p0 = int(plan[base + 3])
                wt = plan[base + 4]
                gain = plan[p0]
                for i in range(n):
                    vt = (plan[p0 + 1 + i] - q[i]) * gain
                    v[r0 + i] = vt
                    dw[i] += wt
                    dv[i] += wt * vt
    o = int(plan[O_WACC])
    wacc = qws[o:o + rows]
    o = int(plan[O_R])
    R = qws[o:o + nv * nv].reshape((nv, nv))
    o = int(plan[O_SR])
    r = qws[o:o + nv]
    o = int(plan[O_H])
    H = qws[o:o + nv * nv].reshape((nv, nv))
    o = int(plan[O_C])
    c = qws[o:o + nv]
    accumulate(A, v, wacc, int(plan[M_ACC]), dw, dv, R, r, H, c)
    for e in range(n_tasks):  # the fused tasks' own terms (Task.add_weighted)
        base = tk + TASK_ENTRY * e
        if int(plan[base]) == NULL_POSTURE:
            r0 = int(plan[base + 1])
            r1 = int(plan[base + 2])
            p0 = int(plan[base + 3])
            null_weighted(J[:6], plan[p0:p0 + 7 + n], q, A[r0:r1], v[r0:r1], H, c)
    o = int(plan[O_L])
    L = qws[o:o + nv * nv].reshape((nv, nv))
    o = int(plan[O_X])
    x = qws[o:o + nv]
    if not cholesky_solve(H, c, lower, upper, L, x):
        return out, NEEDS_SOLVER, -1, none, none, nan, nan
    o = int(plan[O_RES])
    res = qws[o:o + n_tasks]
    os_ = int(plan[O_STARTS])
    starts = np.empty(n_tasks + 1, np.int64)
    for i in range(n_tasks + 1):
        starts[i] = int(plan[os_ + i])
    if not finish(A, v, x, starts, lower, upper, res):
        return out, NOT_FINITE, -1, none, none, nan, nan
    qdot = x[:n].copy()
    dt = prm[0].dt
    q_next = np.empty(n)
    for i in range(n):  # the kinematic step q + qdot dt
        q_next[i] = q[i] + qdot[i] * dt
    i_rel = int(plan[I_REL])
    i_abs = int(plan[I_ABS])
    return (out, SOLVED, -1, qdot, q_next, res[i_rel] if i_rel >= 0 else nan,
            res[i_abs] if i_abs >= 0 else nan)


def plan(qp: Assembler, ctx: TickContext, tick_offsets: dict[str, int],
         records: Records) -> Array | None:
    """The constants of :func:`weighted_tick` for a tick's QP, or ``None`` off its domain.

    The domain (module docstring): a weighted QP solved by DAQP with the unconstrained
    minimiser first, no hard task, tasks of the four built-in types, exactly the joint
    position and velocity limits, no QP-chosen cooperation. ``tick_offsets``: the offsets of
    ``jac``, ``J``, ``b``, ``given`` and ``stream`` in the tick's arena; ``records``: the
    tick's ``prm`` (:data:`~dualarm.control.tick_types.TICK`), ``info``
    (:data:`~dualarm.control.tick_types.TICK_INFO`) and ``refs``
    (:data:`~dualarm.core.reference.REFERENCE`); ``qp`` and ``ctx``: the tick's assembler and
    context.
    """
    if compiled_layout_key() != _LAYOUT_KEY:
        warnings.warn("the compiled fused tick was cached with other record layouts "
                      "(dualarm.control.tick_types changed in a source checkout): the "
                      "composable path runs; remove the package's __pycache__ folders",
                      RuntimeWarning, stacklevel=3)
        return None
    s = qp.solver
    if (qp.hierarchical or s.solver != "daqp" or not s.unconstrained_first
            or qp.hard.shape[0] or qp.max_g or qp._joint_pair is None
            or len(qp.box_limits) != 2 or ctx.n_var != ctx.n):
        return None
    if any(type(t) not in _KINDS for t in qp.tasks):
        return None
    n, nv = ctx.n, ctx.n_var
    pos, vel = qp._joint_pair
    if type(pos) is not JointPositionLimit or type(vel) is not JointVelocityLimit:
        return None
    q_min, q_max = pos._limits(ctx)
    v_max = vel._limits(ctx)
    head = np.zeros(len(HEADER))
    tail: list[float] = []

    def put(values: Any) -> int:
        at = len(HEADER) + len(tail)
        tail.extend(float(x) for x in np.ravel(values))
        return at

    head[N], head[NV], head[ROWS], head[M_ACC] = n, nv, qp.m, qp.m_acc
    head[N_TASKS], head[MODEL_NV] = len(qp.tasks), ctx.model.nv
    head[N_JOINT] = len(qp._joint_tasks)
    for name in ("jac", "J", "b", "given", "stream"):
        head[_AT[name]] = tick_offsets[name]
    for name, dtype in (("prm", TICK), ("info", TICK_INFO), ("refs", REFERENCE)):
        if records[name].dtype != dtype:
            return None
        head[_AT["rec_" + name]] = records.offsets[name]
    head[N_REFS] = records["refs"].shape[0]
    for name in ("A", "v", "wacc", "H", "c", "lower", "upper", "L", "x", "residuals", "dw",
                 "dv", "R", "r"):
        head[_AT[name]] = qp.arena.offsets[name]
    head[O_DOF] = put(ctx._dof)
    head[O_STARTS] = put(qp.starts)
    params: list[tuple[int, Any]] = []
    entries: list[list[float]] = []
    for t, sl in zip(qp.tasks, qp._task_rows, strict=True):
        kind = _KINDS[type(t)]
        if kind == POSTURE:
            assert isinstance(t, PostureTask)
            qt = np.asarray(ctx.dm.q_home if t.target_q is None else t.target_q, float)
            if qt.shape != (n,):
                raise InvalidInputError(
                    f"PostureTask.target_q has {qt.size} values; the model has {n} joints")
            params.append((len(entries), np.concatenate([[t.gain], qt])))
        elif kind == NULL_POSTURE:
            assert isinstance(t, NullSpacePostureTask)
            params.append((len(entries), t._model(ctx)))
        entries.append([kind, sl.start, sl.stop, -1, float(t.weight)])
    head[O_TASKS] = put(np.zeros(TASK_ENTRY * len(entries)))
    for e, values in params:
        entries[e][3] = put(values)
    head[O_QMIN] = put(q_min)
    head[O_QMAX] = put(q_max)
    head[O_VMAX] = put(v_max)
    head[K_Q] = pos.gain / ctx.dt
    head[LO_EXTRA], head[HI_EXTRA] = qp.alpha_bounds
    kinds = [_KINDS[type(t)] for t in qp.tasks]
    head[I_REL] = kinds.index(RELATIVE) if RELATIVE in kinds else -1
    head[I_ABS] = kinds.index(ABSOLUTE) if ABSOLUTE in kinds else -1
    out = np.concatenate([head, np.asarray(tail, dtype=np.float64)])
    o = int(head[O_TASKS])
    out[o:o + TASK_ENTRY * len(entries)] = np.ravel(entries)
    return out
