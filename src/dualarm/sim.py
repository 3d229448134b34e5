"""Task-space closed loops: one scenario or many, through the compiled core.

One scenario runs in :mod:`dualarm.core.loop`; metrics-only RK4 batches of frame plants in
:mod:`dualarm.core.lanes`, the same composition of the same primitives on 64 scenarios in
lockstep (metrics equal to about 1e-13 relative; bit for bit without a barrier law, whose
exp/log1p there are call-free versions within 2 and 5 ulp).

The closed loop at each instant is :func:`dualarm.core.loop.controls` (CTS frame, errors,
relative task, couplings, absolute command, resolution, law rates); see
:mod:`dualarm.core.loop`. ``V = 1/2 |e_p|^2 + 2 (1 - eta_e) + V_p(z_p) + V_w(z_w)`` (points:
no orientation terms).

Integrators:

* ``"rk4"``: compiled fixed-step RK4, default ``dt = 5e-4`` s, metrics at every step. Used
  by ``dualarm paper``.
* ``"discrete"``: a digital controller at ``rate_hz``: commands held over each tick
  (zero-order hold), plant advanced exactly (``Q+ = Exp(omega dt) (x) Q``). Each law steps
  first (its exact or backward-Euler step with the coupling frozen), is moved back toward
  1/2 where that step would let ``V`` rise over the tick, and the held commands use the new
  alphas: ``V`` does not increase while ``dt Kp <= 2`` and ``dt Kw <= 4``
  (docs/math.md#discrete).
* ``"discrete-frozen"``: the former digital step, for comparison: commands with the alphas
  held from the start of the tick, then each law's step; ``V`` can rise.
* ``"adaptive"``: ``scipy.integrate.solve_ivp`` DOP853 on the compiled right-hand side;
  tolerance-controlled, slow; metrics from the samples every ``output_dt``.

A relative task that is a user callable runs in every integrator: the kernels then take its
``v_rd`` from Python at each evaluation (``"rk4"`` and ``"discrete"`` step in Python, with
the same compiled functions). :func:`simulate` is :func:`simulate_batch` of one problem.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dualarm.core import lanes as _lanes
from dualarm.core import loop as _loop
from dualarm.core.frames import shortest_branch_rows
from dualarm.core.reference import REFERENCE
from dualarm.core.types import (
    CONTROL,
    FRAMES,
    GIVEN_GOAL,
    GIVEN_RELATIVE,
    GIVEN_SIZE,
    METRICS,
    RK4,
    SAMPLE,
    SCENARIO,
    STATE_SIZE,
    ZOH,
    ZOH_FROZEN,
)
from dualarm.errors import DivergenceError, InvalidInputError
from dualarm.metrics import metrics_dict, samples_metrics
from dualarm.problem import TaskSpaceProblem
from dualarm.references import table as reference_table
from dualarm.rotations import Array

INTEGRATORS: tuple[str, ...] = ("rk4", "adaptive", "discrete", "discrete-frozen")
MAX_STEPS = 200_000_000  # integration steps of one run
MAX_SAMPLES = 5_000_000  # recorded samples of one run (about 0.8 GB for frames)
SCALAR_SLICE_WORK = 2_000_000
"""Scenario-steps per compiled call of the one-scenario kernel in a batch (0.4-1 s at its 200-500
ns a step): a KeyboardInterrupt is raised between two calls."""
RK4_STIFFNESS = 2.5  # RK4 is stable for gamma d dt < 2.78 on the law's linear part

__all__ = ["INTEGRATORS", "BatchRecords", "RunResult", "TaskSpaceProblem", "Trajectory",
           "commands", "initial_couplings", "run_records", "simulate", "simulate_adaptive",
           "simulate_batch", "simulate_batch_records", "simulate_discrete", "simulate_rk4",
           "state_vector"]


@dataclass(frozen=True)
class Trajectory:
    """A recorded closed loop. Arrays are sampled at times ``t`` (s).

    ``error_p = |e_p|`` (m), ``error_w = |eps_e|`` and ``angle`` (rad) of ``Q_e``, ``V``
    the total Lyapunov function; ``q1, q2, alpha_w, error_w, angle`` are ``None`` for points.
    The same names are used by the robot loops' records.
    """

    t: Array
    p1: Array
    p2: Array
    alpha_p: Array
    error_p: Array
    V: Array
    q1: Array | None = None
    q2: Array | None = None
    alpha_w: Array | None = None
    error_w: Array | None = None
    angle: Array | None = None
    metrics: dict[str, Any] = field(default_factory=dict)

    def arrays(self) -> dict[str, Array]:
        """All recorded arrays by name (for ``npz`` output)."""
        out = {}
        for k in ("t", "p1", "q1", "p2", "q2", "alpha_p", "alpha_w", "error_p", "error_w",
                  "angle", "V"):
            v = getattr(self, k)
            if v is not None:
                out[k] = np.asarray(v)
        return out


@dataclass(frozen=True)
class RunResult:
    """One scenario of a batch: its metrics and, if asked for, its trajectory.

    Attributes:
        metrics: the run's metrics dictionary.
        trajectory: the recorded :class:`Trajectory`, or ``None``.
        V_max_increase: the largest step-to-step increase of ``V`` (<= round-off when the
            Lyapunov function never increases).
        diverged: the run stopped early because its state became unbounded.

    """

    metrics: dict[str, Any]
    trajectory: Trajectory | None = None
    V_max_increase: float = 0.0
    diverged: bool = False


# ---------------------------------------------------------------------------- helpers
def _grid_steps(duration: float, dt: float) -> int:
    return int(round(duration / dt))


def _check_sizes(pb: TaskSpaceProblem, dt: float, output_dt: float) -> None:
    if not (math.isfinite(dt) and dt > 0 and math.isfinite(output_dt) and output_dt >= dt):
        raise InvalidInputError(f"need 0 < dt <= output_dt, got dt={dt}, output_dt={output_dt}")
    if dt > pb.duration:
        raise InvalidInputError(f"the step dt = {dt} s must not exceed the duration "
                                f"{pb.duration} s")
    if pb.duration / dt > MAX_STEPS or pb.duration / output_dt > MAX_SAMPLES:
        raise InvalidInputError(
            f"duration {pb.duration} s is too long for dt = {dt} s and output_dt = "
            f"{output_dt} s: at most {MAX_STEPS:.0e} steps and {MAX_SAMPLES:.0e} samples")


def _couplings(pb: TaskSpaceProblem, rec: np.void, x: Array, t: float = 0.0) -> tuple[float,
                                                                                    float]:
    ctl = np.zeros(1, CONTROL)
    _loop.controls_at(rec, pb.controller.references(), t, x, _given(pb, t, x), ctl)
    return float(ctl[0]["c_p"]), float(ctl[0]["c_w"])


def _check_rk4_step(pb: TaskSpaceProblem, c_p: float, c_w: float, dt: float) -> None:
    """Reject a step at which RK4 is unstable on the law's dynamics at the start.

    ``c_p``, ``c_w``: the couplings at ``t = 0`` (:func:`initial_couplings`).
    """
    for law, c, name in ((pb.law_p, c_p, "translation"), (pb.law_w, c_w, "rotation")):
        if not law.adaptive:
            continue
        stiff = law.gamma * float(law.damping(c)) * dt
        if stiff > RK4_STIFFNESS:
            limit = RK4_STIFFNESS / (law.gamma * float(law.damping(c)))
            raise InvalidInputError(
                f"dt = {dt} s is too large for RK4 with the {name} law: gamma (k + |c|) dt = "
                f"{stiff:.3g} > {RK4_STIFFNESS}; use dt <= {limit:.2g} s or integrator "
                "'adaptive' or 'discrete'")


def check_rk4(pb: TaskSpaceProblem, dt: float, output_dt: float = 1e-3) -> None:
    """Raise the error with which ``simulate_batch([pb], "rk4", dt=dt)`` would refuse ``pb``.

    :class:`InvalidInputError`: too many steps or samples, or an RK4 step too large for the
    laws at the start. For callers that must sort out the refused problems of a batch
    without running them one by one (a sweep chunk).
    """
    _check_sizes(pb, dt, max(output_dt, dt))
    c_p, c_w = _couplings(pb, pb.record(), pb.initial_vector())
    _check_rk4_step(pb, c_p, c_w, dt)


_NO_VRD = np.zeros(GIVEN_SIZE)


def _given(pb: TaskSpaceProblem, t: float, x: Array) -> Array:
    """What Python computes for the kernels at ``(t, x)``: the ``given`` array.

    ``v_rd`` of a user callable relative task (entries 0-5) and the pose and twist of a
    :class:`~dualarm.references.FunctionReference` goal or relative trajectory
    (:data:`~dualarm.core.types.GIVEN_GOAL`, :data:`~dualarm.core.types.GIVEN_RELATIVE`);
    zeros elsewhere.
    """
    c = pb.controller
    if c.compiled_relative and c.compiled_references:
        return _NO_VRD
    out = np.zeros(GIVEN_SIZE)
    for ref, base, at, q0 in ((c.reference, c.p_d, GIVEN_GOAL, c.q_d),
                              (c.relative_trajectory, None, GIVEN_RELATIVE, None)):
        if ref is None or ref.compiled:
            continue
        if base is None:  # the relative pose's base: the feedback's offset and Q_rd
            rel = c.relative
            base = rel.offset_for(3 if pb.plant == "frames" else pb.dim)  # type: ignore[attr-defined]
            q0 = rel.q_rd  # type: ignore[attr-defined]
        out[at:at + 13] = ref.sample([t], tuple(base) + (0.0,) * (3 - len(base)), q0)[0]
    if c.compiled_relative:
        return out
    x = x.copy()
    if pb.plant == "frames":
        x[3:7] /= np.linalg.norm(x[3:7])
        x[10:14] /= np.linalg.norm(x[10:14])
    v = np.asarray(pb.relative(float(t), pb.pair_state(x)), dtype=np.float64).ravel()
    m = 6 if pb.plant == "frames" else pb.dim
    if v.shape != (m,) or not np.all(np.isfinite(v)):
        raise InvalidInputError(
            f"the relative task must return {m} finite numbers, got {v.tolist()!r}")
    out[:m] = v
    return out


def _trajectory(pb: TaskSpaceProblem, s: np.ndarray, metrics: dict[str, Any]) -> Trajectory:
    """Field views of the recorded :data:`SAMPLE` records (no copies)."""
    n = pb.dim
    if pb.plant == "points":
        return Trajectory(s["t"], s["p1"][:, :n], s["p2"][:, :n], s["alpha_p"], s["error_p"],
                          s["V"], metrics=metrics)
    return Trajectory(s["t"], s["p1"], s["p2"], s["alpha_p"], s["error_p"], s["V"], s["q1"],
                      s["q2"], s["alpha_w"], s["error_w"], s["angle"], metrics)


def _diverged(integrator: str, index: int | None = None) -> DivergenceError:
    where = "" if index is None else f" (scenario {index})"
    return DivergenceError(
        f"the {integrator} integration diverged{where}: the state became unbounded; use a "
        "smaller step, or integrator 'adaptive'")


def _check_threads(threads: int) -> int:
    import numba

    if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
        raise InvalidInputError(f"threads must be a whole number >= 1, got {threads!r}")
    return min(threads, int(numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]


# ---------------------------------------------------------------------------- batches
def run_records(
    scenarios: np.ndarray,
    x0: np.ndarray,
    dt: Any,
    steps: Any,
    method: int = RK4,
    every: Any = 1,
    samples: int = 0,
    threads: int = 1,
    refs: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Run arrays of :data:`~dualarm.core.types.SCENARIO` records: the batch engine itself.

    Args:
        scenarios: ``(N,)`` records (e.g. from :meth:`TaskSpaceProblem.record`).
        x0: ``(N, 16)`` initial states ``[p1, q1, p2, q2, z_p, z_w]``.
        dt: step (s), scalar or ``(N,)``.
        steps: number of steps, scalar or ``(N,)``.
        method: :data:`~dualarm.core.types.RK4` or :data:`~dualarm.core.types.ZOH`.
        every: store every ``every``-th step (if ``samples > 0``), scalar or ``(N,)``.
        samples: samples to store per run (0: metrics only, memory flat in N).
        threads: 1 runs on the calling thread; more runs the lane blocks on that many
            Python threads (the kernel releases the GIL) and the other records on numba's
            thread pool. The batch runs as compiled calls of about a second each (a
            compiled call cannot be interrupted): a KeyboardInterrupt comes within about a
            second (plus one block of 64 runs for very long runs).
        refs: the :data:`~dualarm.core.reference.REFERENCE` table the records'
            ``reference`` and ``relative_reference`` index (default: row 0 only, fixed).

    Returns:
        ``(metrics, trajectories)``: ``(N,)`` :data:`~dualarm.core.types.METRICS` records and
        ``(N, samples)`` :data:`~dualarm.core.types.SAMPLE` records.

    """
    scenarios = np.ascontiguousarray(scenarios)
    if scenarios.dtype != SCENARIO or scenarios.ndim != 1:
        raise InvalidInputError("scenarios must be a 1-D array of dualarm.core.types.SCENARIO")
    n = scenarios.shape[0]
    x0 = np.ascontiguousarray(x0, dtype=np.float64)
    if x0.shape != (n, STATE_SIZE):
        raise InvalidInputError(f"x0 must have shape ({n}, {STATE_SIZE}), got {x0.shape}")
    try:
        dts = np.broadcast_to(np.asarray(dt, dtype=np.float64), (n,)).copy()
        nst = np.broadcast_to(np.asarray(steps, dtype=np.int64), (n,)).copy()
        ev = np.broadcast_to(np.asarray(every, dtype=np.int64), (n,)).copy()
    except (TypeError, ValueError):
        raise InvalidInputError(f"dt, steps and every must be scalars or {n} numbers, got "
                                f"{dt!r}, {steps!r}, {every!r}") from None
    if not (np.all(np.isfinite(dts)) and np.all(dts > 0)):
        raise InvalidInputError(f"dt must be finite and > 0 s, got {dt!r}")
    if np.any(nst < 0) or np.any(nst > MAX_STEPS):
        raise InvalidInputError(f"steps must be in [0, {MAX_STEPS:.0e}], got {steps!r}")
    if np.any(ev < 1):
        raise InvalidInputError(f"every must be a whole number >= 1, got {every!r}")
    refs = reference_table([]) if refs is None else np.ascontiguousarray(refs)
    if refs.dtype != REFERENCE or refs.ndim != 1 or refs.shape[0] < 1:
        raise InvalidInputError("refs must be a 1-D array of dualarm.core.reference.REFERENCE")
    _check_references(refs)
    for key in ("reference", "relative_reference"):
        idx = scenarios[key]
        if np.any(idx < 0) or np.any(idx >= refs.shape[0]):
            raise InvalidInputError(
                f"scenario {key} indices must be in [0, {refs.shape[0] - 1}] (rows of refs; "
                f"a Python reference runs through simulate_batch), got "
                f"{sorted(set(idx.tolist()))}")
    frames = scenarios["plant"] == FRAMES
    for name, sl in (("q1", slice(3, 7)), ("q2", slice(10, 14))):
        nq = np.linalg.norm(x0[:, sl], axis=1)
        bad = frames & ~(np.isfinite(nq) & (np.abs(nq - 1.0) < 1e-6))
        if np.any(bad):
            i = int(np.argmax(bad))
            raise InvalidInputError(f"x0[{i}] must hold a unit quaternion {name} (w, x, y, z), "
                                    f"got {x0[i, sl].tolist()}")
    if not np.all(np.isfinite(x0)):
        raise InvalidInputError("x0 must be finite")
    x0 = shortest_branch_rows(x0, frames)  # a copy if any flips: the caller's stays as given
    if method not in (RK4, ZOH, ZOH_FROZEN):
        raise InvalidInputError(f"method must be RK4 ({RK4}), ZOH ({ZOH}) or ZOH_FROZEN "
                                f"({ZOH_FROZEN}), got {method!r}")
    if samples and int(samples) < int(np.max(nst // ev)) + 1:
        raise InvalidInputError(f"samples = {samples} is too small for steps // every + 1 = "
                                f"{int(np.max(nst // ev)) + 1} (or 0 for metrics only)")
    mets = np.zeros(n, METRICS)
    trajs = np.zeros((n, max(0, int(samples))), SAMPLE)
    nt = _check_threads(threads)
    # RK4 metrics-only runs of frame plants go through the lockstep kernel (core/lanes.py:
    # the same metrics to about 1e-13, bit for bit without a barrier law), in blocks of
    # similar length (a block runs until its longest run ends; the order does not matter)
    lanes = np.zeros(n, np.bool_)
    if method == RK4 and not samples:
        lanes = _lanes.lane_eligible(scenarios)
    rest = np.flatnonzero(~lanes)
    lane_idx = np.flatnonzero(lanes)
    lane_idx = lane_idx[np.argsort(nst[lane_idx], kind="stable")]
    if nt > 1 and n > 1:
        import numba

        old = numba.get_num_threads()
        numba.set_num_threads(nt)
        try:
            if lanes.any():
                _lanes.run_sliced(scenarios, lane_idx, x0, dts, nst, mets, nt, refs)
            if rest.size:
                _run_subset(_loop.run_batch_parallel, rest, scenarios, refs, x0, dts, nst, ev,
                            method, trajs, mets)
        finally:
            numba.set_num_threads(old)
    else:
        if lanes.any():
            _lanes.run_sliced(scenarios, lane_idx, x0, dts, nst, mets, refs=refs)
        if rest.size:
            _run_subset(_loop.run_batch, rest, scenarios, refs, x0, dts, nst, ev, method, trajs,
                        mets)
    return mets, trajs


def _check_references(refs: np.ndarray) -> None:
    """Every row of a reference table is one the kernels can evaluate (else a clear error)."""
    from dualarm.core import reference as R

    for i, r in enumerate(refs):
        kind, n = int(r["kind"]), int(r["count"])
        if kind not in (R.FIXED, R.SEGMENTS, R.PERIODIC_PATH):
            raise InvalidInputError(f"refs[{i}] has kind {kind}; valid: {R.FIXED} (fixed), "
                                    f"{R.SEGMENTS} (segments), {R.PERIODIC_PATH} (periodic)")
        if kind == R.SEGMENTS:
            t = r["t"][:n + 1]
            if not (1 <= n <= R.MAX_SEGMENTS) or t[0] != 0.0 or np.any(np.diff(t) <= 0) or (
                    int(r["blend"]) not in (R.MINIMUM_JERK, R.HERMITE)):
                raise InvalidInputError(
                    f"refs[{i}] must hold 1 to {R.MAX_SEGMENTS} segments with increasing knot "
                    f"times from 0 and a known blend (build it with dualarm.references."
                    f"Waypoints), got count {n}, t {t.tolist()}")
        if not all(np.all(np.isfinite(r[f])) for f in REFERENCE.names or () if f != "kind"):
            raise InvalidInputError(f"refs[{i}] must be finite")


def _run_subset(kernel: Any, rest: np.ndarray, scenarios: np.ndarray, refs: np.ndarray,
                x0: np.ndarray, dts: np.ndarray, nst: np.ndarray, ev: np.ndarray, method: int,
                trajs: np.ndarray, mets: np.ndarray) -> None:
    """``kernel`` (one-scenario batch) on the records ``rest``; results written in place.

    As compiled calls of about :data:`SCALAR_SLICE_WORK` scenario-steps each (a compiled call
    cannot be interrupted: a KeyboardInterrupt is raised between two).
    """
    cuts = np.cumsum(nst[rest] + 1) // SCALAR_SLICE_WORK
    for part in np.split(rest, np.flatnonzero(np.diff(cuts)) + 1):
        a, b = int(part[0]), int(part[-1]) + 1
        if b - a == part.size:  # consecutive records: views, written in place
            kernel(scenarios[a:b], refs, x0[a:b], dts[a:b], nst[a:b], ev[a:b], method,
                   trajs[a:b], mets[a:b])
            continue
        sub_m = mets[part]
        sub_t = trajs[part]
        kernel(scenarios[part], refs, x0[part], dts[part], nst[part], ev[part], method, sub_t,
               sub_m)
        mets[part] = sub_m
        trajs[part] = sub_t


@dataclass(frozen=True)
class BatchRecords:
    """What a compiled batch computed, as arrays (:func:`simulate_batch_records`).

    Attributes:
        metrics: ``(N,)`` :data:`~dualarm.core.types.METRICS` records, in input order.
        couplings: ``(N, 2)`` initial couplings ``c_p = e_p . p_rd`` and ``c_w = eps_e .
            w_rd`` at ``t = 0`` (``c_w = 0`` for points).
        trajectories: ``(N, samples)`` :data:`~dualarm.core.types.SAMPLE` records (no
            column without ``trajectories``).
    """

    metrics: np.ndarray
    couplings: np.ndarray
    trajectories: np.ndarray


def _problem_list(problems: Sequence[TaskSpaceProblem]) -> list[TaskSpaceProblem]:
    if isinstance(problems, TaskSpaceProblem) or not isinstance(problems, Iterable):
        raise InvalidInputError("problems must be a sequence of TaskSpaceProblem (a list, "
                                f"even of one), got a value of type {type(problems).__name__}")
    problems = list(problems)
    for i, pb in enumerate(problems):
        if not isinstance(pb, TaskSpaceProblem):
            raise InvalidInputError(f"problems[{i}] must be a TaskSpaceProblem, got {pb!r}")
    return problems


def _records_of(problems: Sequence[TaskSpaceProblem]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The problems' :data:`SCENARIO` records, initial states ``(N, 16)`` and reference table.

    Each compiled reference (the goal's, the relative trajectory) gets one row of the table,
    once per reference object; the records index it.
    """
    recs = np.zeros(len(problems), SCENARIO)
    x0 = np.zeros((len(problems), STATE_SIZE))
    rows: dict[int, int] = {}
    refs: list[Any] = []
    for i, pb in enumerate(problems):
        recs[i] = pb.record()
        x0[i] = pb.initial_vector()
        c = pb.controller
        for key, ref in (("reference", c.reference),
                         ("relative_reference", c.relative_trajectory)):
            if ref is not None and ref.compiled:
                if id(ref) not in rows:
                    refs.append(ref)
                    rows[id(ref)] = len(refs)
                recs[i][key] = rows[id(ref)]
    return recs, x0, reference_table(refs)


def _couplings_of(problems: Sequence[TaskSpaceProblem], recs: np.ndarray,
                  x0: np.ndarray, refs: np.ndarray) -> np.ndarray:
    """``(N, 2)`` couplings at ``t = 0``: one compiled call, Python tasks one by one."""
    out = np.zeros((len(problems), 2))
    _loop.couplings_batch(recs, refs, x0, out)
    for i, pb in enumerate(problems):
        c = pb.controller
        if not (c.compiled_relative and c.compiled_references):
            out[i] = _couplings(pb, pb.record(), x0[i])
    return out


def _batch_arrays(problems: list[TaskSpaceProblem], integrator: str, dt: float | None,
                  output_dt: float, rate_hz: float, trajectories: bool, threads: int,
                  couplings: bool = False) -> BatchRecords:
    """The compiled work of :func:`simulate_batch` (``"rk4"`` or ``"discrete"``).

    The initial couplings are computed for RK4 (its step check needs them) or if asked for
    (a Python relative task is then called once more, at ``t = 0``); NaN otherwise.
    """
    if integrator == "rk4":
        step = 5e-4 if dt is None else dt
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise InvalidInputError(f"dt must be a finite number > 0 s, got {dt!r}")
        step = float(step)
        if not (isinstance(output_dt, (int, float)) and math.isfinite(output_dt)
                and output_dt > 0):
            raise InvalidInputError(f"output_dt must be a finite number > 0 s, got "
                                    f"{output_dt!r}")
        method = RK4
    else:
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise InvalidInputError(f"control rate must be > 0 Hz, got {rate_hz!r}")
        step = 1.0 / rate_hz
        output_dt = step
        method = ZOH_FROZEN if integrator == "discrete-frozen" else ZOH
    n = len(problems)
    for pb in problems:
        _check_sizes(pb, step, max(output_dt, step))
    recs, x0, refs = _records_of(problems)
    nsteps = np.array([_grid_steps(pb.duration, step) for pb in problems], np.int64)
    every = max(1, int(round(output_dt / step)))
    python = [i for i, pb in enumerate(problems)
              if not (pb.controller.compiled_relative and pb.controller.compiled_references)]
    c0 = (_couplings_of(problems, recs, x0, refs) if (couplings or method == RK4)
          else np.full((n, 2), math.nan))
    if method == RK4:
        for i, pb in enumerate(problems):
            _check_rk4_step(pb, float(c0[i, 0]), float(c0[i, 1]), step)
    samples = int(nsteps.max()) // every + 1 if (trajectories and n) else 0
    if not python:  # the usual case: one compiled call, its arrays used as they are
        mets, trajs = run_records(recs, x0, step, nsteps, method, every, samples, threads,
                                  refs)
    else:
        compiled = np.setdiff1d(np.arange(n), python)
        mets = np.zeros(n, METRICS)
        trajs = np.zeros((n, samples), SAMPLE)
        if compiled.size:
            m, recorded = run_records(recs[compiled], x0[compiled], step, nsteps[compiled],
                                      method, every, samples, threads, refs)
            mets[compiled] = m
            trajs[compiled] = recorded
        for i in python:
            mets[i], trajs[i] = _run_python(problems[i], problems[i].record(), x0[i], step,
                                            int(nsteps[i]), method, every, samples)
    return BatchRecords(mets, c0, trajs)


def simulate_batch_records(
    problems: Sequence[TaskSpaceProblem],
    integrator: str = "rk4",
    *,
    dt: float | None = None,
    rate_hz: float = 1000.0,
    threads: int = 1,
) -> BatchRecords:
    """:func:`simulate_batch` without the Python result objects: the metrics as records.

    The same runs, checks and kernels (``"rk4"`` or ``"discrete"``, metrics only; a diverged
    run has ``diverged`` set, as with ``errors="flag"``), and the initial couplings (for
    them a Python relative task is called once more, at ``t = 0``, with ``"discrete"``). For
    callers that turn thousands of runs into table columns (:mod:`dualarm.sweep`): reading
    the fields of an array is much cheaper than building a dictionary per run.

    Raises:
        InvalidInputError: as :func:`simulate_batch` (e.g. an RK4 step too large for a law).
    """
    if integrator not in ("rk4", "discrete", "discrete-frozen"):
        raise InvalidInputError(f"integrator must be 'rk4' or 'discrete', got {integrator!r}")
    return _batch_arrays(_problem_list(problems), integrator, dt, 1e-3, rate_hz, False,
                         threads, couplings=True)


def initial_couplings(problems: Sequence[TaskSpaceProblem]) -> np.ndarray:
    """``(N, 2)``: ``c_p = e_p . p_rd`` and ``c_w = eps_e . w_rd`` of each problem at ``t = 0``.

    The couplings whose sign decides whether an asymmetric split helps at the start (the
    paper's update laws raise alpha when ``c > 0``); ``c_w = 0`` for points.
    """
    problems = _problem_list(problems)
    return _couplings_of(problems, *_records_of(problems))


def simulate_batch(
    problems: Sequence[TaskSpaceProblem],
    integrator: str = "rk4",
    *,
    dt: float | None = None,
    output_dt: float = 1e-3,
    rate_hz: float = 1000.0,
    trajectories: bool = False,
    threads: int = 1,
    errors: str = "raise",
) -> list[RunResult]:
    """Advance many scenarios together; one :class:`RunResult` per problem, in input order.

    Any mix of plants, laws and shipped relative tasks runs in one compiled call
    (:func:`run_records`); metrics stream at every step, so without ``trajectories`` memory
    stays flat in N. Problems with a user-callable relative task are run one by one.

    Args:
        problems: the scenarios.
        integrator: ``"rk4"`` (fixed step ``dt``, default 5e-4 s) or ``"discrete"`` (a
            digital controller at ``rate_hz``). ``"adaptive"`` runs the problems one at a
            time through :func:`simulate_adaptive`.
        dt: RK4 step (s).
        output_dt: sampling of the trajectories (s), if recorded.
        rate_hz: control rate of ``"discrete"`` (Hz).
        trajectories: also record each run's samples.
        threads: threads for the compiled batch (1: the calling thread only).
        errors: ``"raise"`` (a diverged run raises :class:`DivergenceError` naming it) or
            ``"flag"`` (its result has ``diverged=True`` and the metrics up to divergence).

    """
    if integrator not in INTEGRATORS:
        raise InvalidInputError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    if errors not in ("raise", "flag"):
        raise InvalidInputError(f"errors must be 'raise' or 'flag', got {errors!r}")
    problems = _problem_list(problems)
    if integrator == "adaptive":
        res = []
        for i, pb in enumerate(problems):
            try:
                tr = simulate_adaptive(pb, output_dt=output_dt)
            except DivergenceError:
                if errors == "raise":
                    raise _diverged(integrator, i if len(problems) > 1 else None) from None
                res.append(RunResult({}, None, math.inf, True))
                continue
            dv = float(np.max(np.diff(tr.V))) if tr.V.size > 1 else 0.0
            res.append(RunResult(tr.metrics, tr if trajectories else None, dv, False))
        return res
    arr = _batch_arrays(problems, integrator, dt, output_dt, rate_hz, trajectories, threads)
    mets, trajs = arr.metrics, arr.trajectories
    n = len(problems)
    out = []
    for i, pb in enumerate(problems):
        met = mets[i]
        if bool(met["diverged"]) and errors == "raise":
            raise _diverged(integrator, i if n > 1 else None)
        metrics = metrics_dict(met, pb.plant == "frames")
        run: Trajectory | None = None
        if trajectories:
            run = _trajectory(pb, trajs[i, :int(met["samples"])], metrics)
        out.append(RunResult(metrics, run, float(met["V_max_increase"]), bool(met["diverged"])))
    return out


def _run_python(pb: TaskSpaceProblem, rec: np.void, x0: Array, dt: float, steps: int,
                method: int, every: int, samples: int) -> tuple[np.void, np.ndarray]:
    """A run whose relative task is a Python callable: Python steps, compiled functions."""
    xs = np.empty((steps + 1, STATE_SIZE))
    xs[0] = x0
    x = x0.copy()
    k = np.empty((4, STATE_SIZE))
    refs = pb.controller.references()
    moving = not pb.controller.compiled_references  # the samples need the goal then
    givens = [_given(pb, 0.0, x0) if moving else _NO_VRD]
    for s in range(steps):
        t = s * dt
        if method in (ZOH, ZOH_FROZEN):
            nxt = np.empty(STATE_SIZE)
            _loop.zoh_step_at(rec, refs, t, x, _given(pb, t, x), dt, nxt, method)
            x = nxt
        else:
            h = 0.5 * dt
            _loop.derivative_at(rec, refs, t, x, _given(pb, t, x), k[0])
            xt = x + h * k[0]
            _loop.derivative_at(rec, refs, t + h, xt, _given(pb, t + h, xt), k[1])
            xt = x + h * k[1]
            _loop.derivative_at(rec, refs, t + h, xt, _given(pb, t + h, xt), k[2])
            xt = x + dt * k[2]
            _loop.derivative_at(rec, refs, t + dt, xt, _given(pb, t + dt, xt), k[3])
            x = x + dt / 6.0 * (k[0] + 2.0 * (k[1] + k[2]) + k[3])
            if pb.plant == "frames":
                x[3:7] /= np.linalg.norm(x[3:7])
                x[10:14] /= np.linalg.norm(x[10:14])
        xs[s + 1] = x
        if moving:
            givens.append(_given(pb, (s + 1) * dt, x))
        if not (np.all(np.isfinite(x)) and abs(x[14]) <= _loop.ALPHA_BOUND
                and abs(x[15]) <= _loop.ALPHA_BOUND):
            steps = s + 1  # diverged: stop here, as the compiled loop does
            xs = xs[:steps + 1]
            break
    ts = np.arange(steps + 1) * dt
    smp = np.zeros(steps + 1, SAMPLE)
    _loop.evaluate_samples(rec, refs, ts, xs, np.array(givens[:steps + 1] if moving
                                                  else givens), smp)
    met = _metrics_from_samples(pb, smp)
    tr = np.zeros(samples, SAMPLE)
    if samples:
        sel = smp[::every]
        tr[:sel.size] = sel
        met["samples"] = sel.size
    return met, tr


def _metrics_from_samples(pb: TaskSpaceProblem, smp: np.ndarray) -> np.void:
    """A METRICS record from samples, with the kernels' divergence rule."""
    met = samples_metrics(smp)
    bound = _loop.DIVERGENCE_FACTOR * max(1.0, float(smp["error_p"][0]))
    ok = np.all(np.isfinite(smp["V"])) and np.all(np.isfinite(smp["error_p"]))
    big = max(float(np.max(np.abs(smp["alpha_p"]))), float(np.max(np.abs(smp["alpha_w"]))))
    if not ok or np.max(smp["error_p"]) > bound or big > _loop.ALPHA_BOUND:
        met["diverged"] = True
    return met


def state_vector(pb: TaskSpaceProblem, p1: Any, q1: Any, p2: Any, q2: Any, z_p: float,
                 z_w: float = 0.5) -> Array:
    """The closed-loop state ``[p1, q1, p2, q2, z_p, z_w]`` (16) of ``pb``'s plant."""
    return pb.state_vector(p1, q1, p2, q2, z_p, z_w)


def commands(pb: TaskSpaceProblem, t: float, x: Array) -> np.void:
    """What the controller computes at state ``x`` (:func:`state_vector`) and time ``t``.

    A :data:`dualarm.core.types.CONTROL` record: ``v1``, ``v2``, ``v_rd`` (6 each), ``e_p``,
    ``q_e``, ``c_p``, ``c_w``, ``alpha_p``, ``alpha_w``, ... (points use the first ``n``
    components).
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.shape != (STATE_SIZE,):
        raise InvalidInputError(f"x must be a state vector of {STATE_SIZE}, got {x.shape}")
    out = np.zeros(1, CONTROL)
    _loop.controls_at(pb.record(), pb.controller.references(), float(t), x,
                      _given(pb, t, x), out)
    return out[0]


# ---------------------------------------------------------------------------- one scenario
def _single(pb: TaskSpaceProblem, integrator: str, **kw: Any) -> Trajectory:
    if not isinstance(pb, TaskSpaceProblem):
        raise InvalidInputError(f"expected a TaskSpaceProblem, got {pb!r}")
    res = simulate_batch([pb], integrator, trajectories=True, **kw)[0]
    if res.trajectory is None:  # pragma: no cover - trajectories=True always records
        raise InvalidInputError("internal error: no trajectory recorded")
    return res.trajectory


def simulate_rk4(pb: TaskSpaceProblem, dt: float = 5e-4, output_dt: float = 1e-3) -> Trajectory:
    """Compiled fixed-step RK4 with metrics at full resolution (a batch of one).

    The default step (0.5 ms) is the one of ``dualarm paper``; steps at which RK4 would be
    unstable on the cooperation law are rejected, and a diverged run raises.
    """
    return _single(pb, "rk4", dt=dt, output_dt=output_dt)


def simulate_discrete(pb: TaskSpaceProblem, rate_hz: float = 1000.0,
                      law_step: str = "safe") -> Trajectory:
    """A digital controller at ``rate_hz``: ZOH commands, exact plant, V-safe law steps.

    ``law_step = "frozen"`` runs the former step (integrator ``"discrete-frozen"``).
    """
    if law_step not in ("safe", "frozen"):
        raise InvalidInputError(f"law_step must be 'safe' or 'frozen', got {law_step!r}")
    return _single(pb, "discrete" if law_step == "safe" else "discrete-frozen",
                   rate_hz=rate_hz)


def simulate_adaptive(
    pb: TaskSpaceProblem, rtol: float = 1e-10, atol: float = 1e-12, output_dt: float = 1e-3
) -> Trajectory:
    """Integrate with DOP853 (tolerance-controlled) on the compiled right-hand side."""
    from scipy.integrate import solve_ivp  # imported here: it costs 0.7 s at start-up

    if not isinstance(pb, TaskSpaceProblem):
        raise InvalidInputError(f"expected a TaskSpaceProblem, got {pb!r}")
    for name, tol in (("rtol", rtol), ("atol", atol)):
        if isinstance(tol, bool) or not isinstance(tol, numbers.Real) or not (
                0.0 < tol < (1.0 if name == "rtol" else math.inf)):
            want = "in (0, 1)" if name == "rtol" else "a finite number > 0"
            raise InvalidInputError(f"{name} must be {want}, got {tol!r}")
    _check_sizes(pb, output_dt, output_dt)
    rec = pb.record()
    refs = pb.controller.references()
    steps = _grid_steps(pb.duration, output_dt)
    t_eval = np.linspace(0.0, steps * output_dt, steps + 1)

    def rhs(t: float, x: Array) -> Array:
        out = np.empty(STATE_SIZE)
        _loop.derivative_at(rec, refs, t, x, _given(pb, t, x), out)
        return out

    sol = solve_ivp(rhs, (0.0, float(t_eval[-1])), pb.initial_vector(), method="DOP853",
                    rtol=rtol, atol=atol, t_eval=t_eval)
    if not sol.success:
        raise InvalidInputError(f"adaptive integration failed: {sol.message}")
    xs = np.ascontiguousarray(sol.y.T)
    smp = np.zeros(xs.shape[0], SAMPLE)
    givens = (np.array([_given(pb, float(t), x) for t, x in zip(sol.t, xs, strict=True)])
              if not pb.controller.compiled_references else _NO_VRD[None, :])
    _loop.evaluate_samples(rec, refs, np.ascontiguousarray(sol.t), xs, givens, smp)
    met = _metrics_from_samples(pb, smp)
    if met["diverged"]:
        raise _diverged("adaptive")
    return _trajectory(pb, smp, metrics_dict(met, pb.plant == "frames"))


_OPTIONS = {"rk4": ("dt", "output_dt"), "adaptive": ("rtol", "atol", "output_dt"),
            "discrete": ("rate_hz", "law_step"), "discrete-frozen": ("rate_hz",)}
"""The options :func:`simulate` passes on, by integrator."""


def simulate(pb: TaskSpaceProblem, integrator: str = "rk4", **options: Any) -> Trajectory:
    """Run ``pb`` with the named integrator (``rk4``, ``adaptive``, ``discrete``).

    Options are passed on: ``dt``, ``output_dt`` (rk4); ``rtol``, ``atol``, ``output_dt``
    (adaptive); ``rate_hz`` (discrete, and ``law_step``: :func:`simulate_discrete`).

    Raises:
        InvalidInputError: an unknown integrator, or an option it does not take (named,
            with those it takes).
    """
    takes = _OPTIONS.get(integrator)
    unknown = sorted(set(options) - set(takes)) if takes is not None else []
    if unknown:
        raise InvalidInputError(
            f"integrator {integrator!r} takes the options {', '.join(takes or ())}; got "
            f"{', '.join(unknown)}")
    if integrator == "rk4":
        return simulate_rk4(pb, **options)
    if integrator == "adaptive":
        return simulate_adaptive(pb, **options)
    if integrator == "discrete":
        return simulate_discrete(pb, **options)
    if integrator == "discrete-frozen":
        return simulate_discrete(pb, law_step="frozen", **options)
    raise InvalidInputError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
