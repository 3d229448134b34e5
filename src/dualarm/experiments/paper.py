"""Regenerate the paper's five figures, its metrics table and ``metrics.json``.

All runs use the compiled RK4 integrator (:func:`dualarm.sim.simulate_rk4`) at
``dt = 5e-4`` s; ``tests/test_paper.py`` checks that halving ``dt`` changes no metric by
more than 0.1 % and ``benchmarks/bench_paper.py`` that an independent DOP853 integration
(rtol 1e-10) agrees to 1e-4.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dualarm.experiments import scenarios as S
from dualarm.io import remove_temporaries, write_json, write_text
from dualarm.metrics import format_value
from dualarm.sim import Trajectory, simulate_rk4
from dualarm.style import FORMATS

DT = 5e-4
OUTPUT_DT = 1e-3


Progress = Callable[[str, int, int], None]
"""``progress(stage, done, total)``: called as the work advances (for a progress bar)."""


RUN_ORDER = ("pose", "planar", "damping", "one_d")
"""The order :func:`run_all` integrates the groups in: that of their figures' drawing cost,
the most expensive first (:func:`figure_jobs`), so that the figure pool starts on it while
the other groups are integrated."""


def run_all(dt: float = DT, output_dt: float = OUTPUT_DT,
            progress: Progress | None = None,
            on_group: Callable[[str, dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Every experiment's trajectory, keyed as ``metrics.json``.

    The groups are integrated in :data:`RUN_ORDER`; ``on_group(group, runs)`` is called as
    each one is done (:func:`run_paper` hands its figures to the pool then). The result is
    in the order of :func:`dualarm.experiments.scenarios.all_problems` (that of
    ``metrics.json``).
    ``progress("runs", done, total)`` is called before the first run (``done = 0``: the
    first one may compile the kernels) and after each of the runs.
    """
    problems = S.all_problems()
    if sorted(problems) != sorted(RUN_ORDER):  # a group without a place or without figures
        raise RuntimeError(f"the paper's groups {sorted(problems)} are not RUN_ORDER's "
                           f"{sorted(RUN_ORDER)}")
    total = sum(len(pb) if isinstance(pb, dict) else 1
                for items in problems.values() for pb in items.values())
    done = 0

    def run(p: Any) -> Trajectory:
        nonlocal done
        tr = simulate_rk4(p, dt, output_dt)
        done += 1
        if progress is not None:
            progress("runs", done, total)
        return tr

    if progress is not None:
        progress("runs", 0, total)
    out: dict[str, Any] = {}
    for group in RUN_ORDER:
        out[group] = {}
        for name, pb in problems[group].items():
            if isinstance(pb, dict):
                out[group][name] = {k: run(p) for k, p in pb.items()}
            else:
                out[group][name] = run(pb)
        if on_group is not None:
            on_group(group, out[group])
    return {g: out[g] for g in problems}


def metrics_of(runs: dict[str, Any]) -> dict[str, Any]:
    """The nested metrics dictionary in the issue's exact form."""

    def walk(x: Any) -> Any:
        if isinstance(x, Trajectory):
            return x.metrics
        return {k: walk(v) for k, v in x.items()}

    return walk(runs)  # type: ignore[no-any-return]


def planar_components(tr: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Absolute error components along and across the line ``p1 - p2`` (m)."""
    e = np.asarray(S.planar("symmetric").p_d) - 0.5 * (tr.p1 + tr.p2)
    u = tr.p2 - tr.p1
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    perp = np.stack([-u[:, 1], u[:, 0]], -1)
    return np.sum(e * u, -1), np.sum(e * perp, -1)


FIGURE_POINTS = 1000  # samples per plotted line (the runs hold 10,001 or 20,001)


def decimated(tr: Trajectory, max_points: int = FIGURE_POINTS) -> Trajectory:
    """Every k-th sample of ``tr`` (at most about ``max_points``), for plotting."""
    step = max(1, len(tr.t) // max_points)
    fields: dict[str, Any] = {k: v[::step] if isinstance(v, np.ndarray) else v
                              for k, v in tr.__dict__.items()}
    return Trajectory(**fields)


FigureJob = tuple[str, str, dict[str, Trajectory], dict[str, Any]]
"""``(file stem, title, labelled runs, keyword arguments of plots.figure)``"""

DAMPING_TITLES = {"asymmetric": "law 1 (asymmetric)", "barrier": "law 2 (barrier)"}


FIGURES = 5
"""The paper's figures: one of each group, two of the damping sweep."""


def group_jobs(group: str, runs: dict[str, Any]) -> list[FigureJob]:
    """The :func:`figure_jobs` entries of one group's runs (``runs[group]`` of :func:`run_all`)."""
    from dualarm.style import LawStyle, law_style, shades

    d: dict[str, Any] = {n: (decimated(v) if isinstance(v, Trajectory) else
                             {k: decimated(t) for k, t in v.items()}) for n, v in runs.items()}
    if group == "one_d":
        return [("fig_one_d", "1-D point pair (p1=0, p2=1, p_d=3, k=0.25)", d, {})]
    if group == "damping":
        jobs: list[FigureJob] = []
        for law, title in reversed(DAMPING_TITLES.items()):
            labelled = {f"k = {k}": tr for k, tr in d[law].items()}
            base = law_style(law)
            styles = {n: LawStyle(c, "-", base.marker, n)
                      for n, c in zip(labelled, shades(law, len(labelled)), strict=True)}
            jobs.append((f"fig_damping_{law}", f"Damping k of {title}, 1-D case", labelled,
                         {"styles": styles}))
        return jobs
    if group == "planar":
        comps = {n: planar_components(tr) for n, tr in d.items()}
        extra = {
            "along": ("p_d − p_a along p_2 − p_1 (m)", {n: c[0] for n, c in comps.items()}),
            "across": ("p_d − p_a across p_2 − p_1 (m)", {n: c[1] for n, c in comps.items()}),
        }
        p_d = np.asarray(S.planar("symmetric").p_d, dtype=float)
        centre = {n: 0.5 * (tr.p1 + tr.p2) for n, tr in d.items()}
        path = ("absolute point p_a, x (m)", "absolute point p_a, y (m)",
                {n: (c[:, 0], c[:, 1]) for n, c in centre.items()},
                (float(p_d[0]), float(p_d[1])))
        return [("fig_planar", "Planar point pair (p_d = [-0.1, 0.1])", d,
                 {"extra": extra, "path": path})]
    if group == "pose":
        return [("fig_pose", "Dual-arm pose (two rigid frames)", d, {})]
    raise ValueError(f"no figure of the group {group!r}; groups: {', '.join(RUN_ORDER)}")


def figure_jobs(runs: dict[str, Any]) -> list[FigureJob]:
    """``(file stem, title, labelled runs, options)`` of the five figures, decimated.

    The runs of a law comparison are keyed by law name (styled by
    :func:`dualarm.style.law_style`); those of a damping sweep by ``k = ...``, in shades of
    the law's colour (dark: small k). The most expensive first (:data:`RUN_ORDER`), so that
    two workers finish together.
    """
    return [job for g in RUN_ORDER for job in group_jobs(g, runs[g])]


class _WorkerExit(SystemExit):
    """A figure worker's exit on a signal (code 128 + the signal's number)."""

    def __init__(self, signum: int) -> None:
        super().__init__(128 + signum)
        self.signum = signum


_WORKER_RETRY_S = 0.02
"""How often a figure worker looks again at a SIGTERM it deferred out of unsafe code (s)."""


def _worker_signals() -> None:
    """A figure worker leaves Ctrl-C to the parent and exits cleanly on SIGTERM.

    Ctrl-C reaches the whole process group: a worker that died of it would lose its task
    and the parent would wait for it forever. The parent instead ends the workers
    (:meth:`FigurePool.terminate`, SIGTERM), which raises ``SystemExit`` here so that an
    atomic write in progress removes its temporary file. Not inside code where Python would
    swallow it (a weakref callback run by the garbage collector prints "Exception ignored"
    with a traceback and goes on) or C code would garble it (matplotlib's): there the signal
    is kept and looked at again every :data:`_WORKER_RETRY_S` s (SIGALRM), as in the parent
    (:func:`dualarm.interrupts.unsafe_code`, which looks at the worker's own frames only,
    from :func:`_figure_seed` up: below it are ``multiprocessing``'s fork frames); one
    swallowed all the same (a callback of other code) is raised again
    (``sys.unraisablehook``).
    """
    import signal
    import sys

    from dualarm.interrupts import unsafe_code

    pending: list[int] = []
    default_hook = sys.unraisablehook

    def _defer(signum: int) -> None:
        pending[:] = [signum]
        signal.setitimer(signal.ITIMER_REAL, _WORKER_RETRY_S)

    def _exit(signum: int, frame: object) -> None:
        if unsafe_code(frame, _figure_seed.__code__):
            _defer(signum)
            return
        pending.clear()
        raise _WorkerExit(signum)

    def _retry(signum: int, frame: object) -> None:
        if pending:
            _exit(pending[0], frame)

    def _unraisable(info: Any) -> None:
        # raised in a callback of code not known to be unsafe, and swallowed there: again
        if isinstance(info.exc_value, _WorkerExit):
            _defer(info.exc_value.signum)
            return
        default_hook(info)

    sys.unraisablehook = _unraisable

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _exit)
    signal.signal(signal.SIGALRM, _retry)
    signal.setitimer(signal.ITIMER_REAL, 0)
    signal.set_wakeup_fd(-1)  # the parent's watchdog pipe (dualarm.interrupts) is not ours


def _import_plots() -> None:
    _worker_signals()
    from dualarm import plots  # matplotlib, imported while the parent computes

    plots.warm_mathtext_grammar()  # built once here, for every worker forked after


def build_figure(job: FigureJob) -> Any:
    """The matplotlib ``Figure`` of one :func:`figure_jobs` entry."""
    from dualarm import plots

    stem, title, labelled, options = job
    panels = plots.PANELS_POSE if stem == "fig_pose" else plots.PANELS_POINTS
    return plots.figure(labelled, panels, title, **options)


def _render(job: FigureJob, out: str, formats: Sequence[str] = FORMATS) -> list[str]:
    from dualarm import plots

    return [str(p) for p in plots.save(build_figure(job), Path(out) / job[0], formats)]


def _serve(conn: Any) -> None:
    """Say ready, then render each ``(job, out, formats)`` received on ``conn``.

    Until ``None``, or until the parent is gone (its end closed: end of file on a read, a
    broken pipe on a reply, e.g. an interrupted parent that ended before this worker was
    ready). Replies: ``(None, None)`` ready, then per job ``(True, files)`` or
    ``(False, exception)``.
    """
    reply: tuple[Any, Any] = (None, None)
    while True:
        try:
            conn.send(reply)
            msg = conn.recv()
        except (EOFError, BrokenPipeError, ConnectionResetError):  # the parent is gone
            return
        if msg is None:
            return
        job, out, formats = msg
        try:
            reply = (True, _render(job, out, formats))
        except Exception as exc:  # noqa: BLE001 - reported by the parent
            reply = (False, exc)


def _figure_seed(conns: list[Any], parent_ends: list[Any]) -> None:
    """The first figure worker: import matplotlib, fork the others from itself, serve ``conns[0]``.

    Importing matplotlib costs each worker about 0.9 s of CPU, on a machine whose cores the
    parent's integration needs at the same time; the workers forked from this one after its
    import share it (on 2 cores the paper command went from 3.7 to 3.2 s, median of six).
    When this worker ends (the parent's ``None``, or SIGTERM from
    :meth:`FigurePool.terminate`) it ends the others too: SIGTERM, SIGKILL after 5 s. The
    parent's ends of the pipes (``parent_ends``, inherited by the fork) are closed first, so
    that a worker sees the end of its pipe when the parent is gone.
    """
    import os
    import signal
    import time

    for conn in parent_ends:
        conn.close()
    _import_plots()
    kids: list[int] = []
    ended = False
    try:
        # SIGTERM (and SIGALRM, which raises a deferred one) waits until every forked
        # worker is known (then it ends them all)
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM, signal.SIGALRM})
        try:
            for conn in conns[1:]:
                pid = os.fork()
                if pid == 0:  # a worker with matplotlib imported
                    code = 0
                    try:
                        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
                        for other in conns:
                            if other is not conn:
                                other.close()
                        _serve(conn)
                    except SystemExit as exc:
                        code = exc.code if isinstance(exc.code, int) else 1
                    except BaseException:  # noqa: BLE001 - never run the seed's code
                        code = 1
                    finally:
                        os._exit(code)
                kids.append(pid)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        for conn in conns[1:]:
            conn.close()
        _serve(conns[0])
        ended = True
    finally:
        if not ended:  # SIGTERM or an error: end the others now
            for pid in kids:
                try:
                    os.kill(pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + 5.0
        for pid in kids:
            while True:
                try:
                    done, _ = os.waitpid(pid, os.WNOHANG)
                except ChildProcessError:
                    break
                if done:
                    break
                if time.monotonic() > deadline:
                    try:
                        os.kill(pid, signal.SIGKILL)
                        os.waitpid(pid, 0)
                    except (ProcessLookupError, ChildProcessError):
                        pass
                    break
                time.sleep(0.01)


def _format_rank(formats: Sequence[str]) -> Callable[[str], int]:
    """Sort key of a written file: the place of its suffix in ``formats``."""
    order = {f: k for k, f in enumerate(formats)}
    return lambda path: order.get(Path(path).suffix.lstrip("."), len(order))


class FigurePool:
    """Forked figure workers, one pipe each (no lock is shared between processes).

    ``multiprocessing.Pool.terminate`` can block for ever on the task queue's lock when an
    idle worker holds it (it waits in ``get()`` with the lock taken), which is what an
    interrupt during the last figures met. Here each worker has its own pipe, the parent
    hands out one job at a time (``multiprocessing.connection.wait``, which a signal
    interrupts), and :meth:`terminate` sends SIGTERM (a worker exits through
    ``SystemExit``, so a figure being written leaves no temporary file), then SIGKILL to
    any worker still alive after 5 s. The first worker imports matplotlib and forks the others
    from itself (:func:`_figure_seed`), which it ends when it ends.
    """

    def __init__(self, n: int) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("fork")
        self.conns: list[Any] = []
        children = []
        for _ in range(n):
            parent, child = ctx.Pipe()
            self.conns.append(parent)
            children.append(child)
        proc = ctx.Process(target=_figure_seed, args=(children, list(self.conns)), daemon=True)
        proc.start()
        for child in children:
            child.close()
        self.procs: list[Any] = [proc]
        self.ready: set[Any] = set()  # the workers that have said they are ready

    def render(self, jobs: list[FigureJob], out: str, formats: Sequence[str] = FORMATS,
               report: Callable[[int], None] | None = None) -> list[list[str]]:
        """``_render(job, out, formats)`` of every job in the workers; results in job order.

        ``report(done)`` is called as each figure is written; each job's files come in the
        order of ``formats`` (validated and deduplicated by the caller,
        :func:`make_figures`). After an error the pool must be terminated (the workers'
        other replies are not read). See :class:`FigureBatch` for the last job.
        """
        batch = self.batch(out, formats, report)
        batch.add(jobs, last=True)
        return batch.finish()

    def batch(self, out: str, formats: Sequence[str] = FORMATS,
              report: Callable[[int], None] | None = None) -> FigureBatch:
        """A :class:`FigureBatch` of this pool: jobs handed out as they are added."""
        return FigureBatch(self, out, tuple(formats), report)

    def close(self) -> None:
        """Let the workers finish and wait for them."""
        for conn in self.conns:
            try:
                conn.send(None)
            except OSError:
                pass
        for proc in self.procs:
            proc.join()

    def terminate(self) -> None:
        """End the workers now: SIGTERM, then SIGKILL after 5 s."""
        for proc in self.procs:
            proc.terminate()
        for proc in self.procs:
            proc.join(5)
            if proc.is_alive():
                proc.kill()
                proc.join()


class FigureBatch:
    """Figures drawn by a :class:`FigurePool` while their jobs are still being added.

    :meth:`add` queues jobs and hands them to the workers that are free, without waiting: a
    worker counts as free once it has said it is ready (matplotlib imported) and while it
    draws nothing, so that handing out a job never waits on a worker still starting (a job
    is more than a pipe's buffer: the parent would stall in ``send``). A worker that
    finishes while the parent integrates takes its next job at the next :meth:`add` or in
    :meth:`finish`, which waits for every job and returns their files, in the order the jobs
    were added. The last job (``last=True``; the cheapest: :func:`figure_jobs` puts them in
    decreasing cost) is drawn once per format, as two tasks that go to whichever workers are
    free first: otherwise one worker draws both of its files while the other has nothing left
    to do (0.2 s of the paper command on two cores). If one worker is still busy, the other
    draws both tasks, building that figure twice (about 0.03 s). After an error the pool
    must be terminated (the workers' other replies are not read).
    """

    def __init__(self, pool: FigurePool, out: str, formats: tuple[str, ...],
                 report: Callable[[int], None] | None) -> None:
        self.pool, self.out, self.formats, self.report = pool, out, formats, report
        self.rank = _format_rank(formats)
        self.results: list[list[str]] = []  # per job, its files so far
        self.left: list[int] = []  # per job, its tasks not yet drawn
        self.todo: list[tuple[int, FigureJob, tuple[str, ...]]] = []
        self.free = [c for c in pool.conns if c in pool.ready]
        self.busy: dict[Any, int] = {c: -1 for c in pool.conns if c not in pool.ready}

    def add(self, jobs: Sequence[FigureJob], last: bool = False) -> None:
        """Queue ``jobs`` and hand out what free workers can take; does not wait.

        ``last``: these are the batch's last jobs (the final one is split by format).
        """
        for k, job in enumerate(jobs):
            i = len(self.results)
            split = (last and k == len(jobs) - 1 and len(self.pool.conns) > 1
                     and len(self.formats) > 1)
            tasks = [(i, job, (f,)) for f in self.formats] if split else [
                (i, job, self.formats)]
            self.todo += tasks
            self.results.append([])
            self.left.append(len(tasks))
        self._collect(0.0)
        self._hand_out()

    def finish(self) -> list[list[str]]:
        """Wait for every job; their files, in the order the jobs were added."""
        while self.todo or any(i >= 0 for i in self.busy.values()):
            self._hand_out()
            self._collect(None)
        return self.results

    def _hand_out(self) -> None:
        while self.todo and self.free:
            conn = self.free.pop()
            i, job, fmts = self.todo.pop(0)
            conn.send((job, self.out, fmts))
            self.busy[conn] = i

    def _collect(self, timeout: float | None) -> None:
        """Read the replies that are in (waiting up to ``timeout`` s for one; None: for ever)."""
        from multiprocessing.connection import wait

        if not self.busy:
            return
        ready: list[Any] = wait(list(self.busy), timeout)
        for conn in ready:
            try:
                ok, value = conn.recv()
            except EOFError:
                raise RuntimeError("a figure worker died") from None
            i = self.busy.pop(conn)
            self.free.append(conn)
            if ok is None:  # the worker's first word: ready
                self.pool.ready.add(conn)
                continue
            if not ok:
                raise value
            self.results[i] = sorted(self.results[i] + value, key=self.rank)
            self.left[i] -= 1
            if self.report is not None and self.left[i] == 0:
                self.report(sum(1 for n in self.left if n == 0))


def figure_pool(workers: int | None = None) -> FigurePool | None:
    """Forked workers that import matplotlib right away (``None`` on one core).

    Start it before computing: the workers load matplotlib while the parent integrates.
    """
    import multiprocessing as mp
    import os

    n = min(5, workers if workers is not None else (os.cpu_count() or 1))
    if n < 2 or "fork" not in mp.get_all_start_methods():
        return None
    return FigurePool(n)


def _figure_report(progress: Progress | None, total: int) -> Callable[[int], None]:
    """``report(done)`` for a figure pool: ``progress("figures", done, total)``, if any."""

    def report(done: int) -> None:
        if progress is not None:
            progress("figures", done, total)

    return report


def make_figures(runs: dict[str, Any], out: Path, pool: FigurePool | None = None,
                 formats: Sequence[str] = FORMATS,
                 progress: Progress | None = None) -> list[Path]:
    """The paper's five figures (PNG and SVG, or ``formats``) under ``out``, in ``pool`` if given.

    ``progress("figures", done, 5)`` is called as each figure is written.
    """
    from dualarm.style import check_formats

    formats = check_formats(formats)
    jobs = figure_jobs(runs)
    report = _figure_report(progress, len(jobs))
    if pool is None:
        done = []
        for j in jobs:
            done.append(_render(j, str(out), tuple(formats)))
            report(len(done))
    else:
        done = pool.render(jobs, str(out), tuple(formats), report)
    return sorted(Path(p) for files in done for p in files)


TABLE_HEADER = ["experiment", "law", "settling p (s)", "IAE p (m·s)", "final p (m)",
                "α_p range (-)", "settling ε (s)", "IAE ε (s)", "final ε (-)",
                "α_ω range (-)"]
"""Columns of the metrics table: ``p`` is the position error ``|p_d - p_a|`` (m), ``ε`` the
orientation error ``|eps_e|`` of ``Q_d Q_a^-1`` (dimensionless, ``sin(theta/2)``), so its IAE
is in s; settling at 2 % of the initial error (``never``: not by the end)."""
TABLE_CAPTION = ("p: position error |p_d - p_a| (m); ε: orientation error |ε_e| of "
                 "Q_d Q_a^-1 (-, = sin(θ/2)); settling at 2 % of the initial error; "
                 "-: no such channel")
"""A caption for :data:`TABLE_HEADER`."""


def _range(m: dict[str, Any], key: str) -> str:
    return f"[{m[key + '_min']:.3g}, {m[key + '_max']:.3g}]"


def metric_row(experiment: str, law: str, m: dict[str, Any]) -> list[str]:
    """One row of :data:`TABLE_HEADER` from a run's metrics (points or frames)."""
    if "position" in m:  # frames: both channels
        pos, ori = m["position"], m["orientation"]
        rot = [format_value(ori["settling_time"]), format_value(ori["iae"], 4),
               format_value(ori["final_error"]), _range(m, "alpha_w")]
    else:
        pos, rot = m, ["-"] * 4
    return [experiment, law, format_value(pos["settling_time"]), format_value(pos["iae"], 4),
            format_value(pos["final_error"]), _range(m, "alpha_p"), *rot]


def table_rows(metrics: dict[str, Any]) -> list[list[str]]:
    """Rows of :data:`TABLE_HEADER`, one per experiment and law (or damping k)."""
    rows = [metric_row(g, name, m) for g in ("one_d", "planar") for name, m in metrics[g].items()]
    rows += [metric_row(f"damping k={k}", law, m)
             for law, ks in metrics["damping"].items() for k, m in ks.items()]
    rows += [metric_row("pose", name, m) for name, m in metrics["pose"].items()]
    return rows


def markdown_table(metrics: dict[str, Any]) -> str:
    """The metrics table as GitHub markdown."""
    lines = ["| " + " | ".join(TABLE_HEADER) + " |", "|" + "---|" * len(TABLE_HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in table_rows(metrics)]
    return "\n".join(lines) + "\n\n" + TABLE_CAPTION + "\n"


def run_paper(out: str | Path, figures: bool = True, formats: Sequence[str] = FORMATS,
              progress: Progress | None = None) -> dict[str, Any]:
    """Run everything; write ``metrics.json``, ``table.md`` (and figures); return metrics.

    Args:
        out: output directory (created).
        figures: also draw the five figures.
        formats: their file formats (:data:`dualarm.style.ALL_FORMATS`).
        progress: ``progress(stage, done, total)``, stage ``"runs"`` or ``"figures"`` (with
            the pool, the first figures are drawn while the last groups are integrated).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if figures:
        from dualarm.style import check_formats

        formats = check_formats(formats)  # bad formats: fail before computing
    pool = figure_pool() if figures else None
    try:
        if pool is None:
            runs = run_all(progress=progress)
        else:  # each group's figures are drawn while the next groups are integrated
            batch = pool.batch(str(out), tuple(formats), _figure_report(progress, FIGURES))
            runs = run_all(progress=progress, on_group=lambda group, got: batch.add(
                group_jobs(group, got), last=group == RUN_ORDER[-1]))
        metrics = metrics_of(runs)
        write_json(out / "metrics.json", metrics)
        write_text(out / "table.md", markdown_table(metrics))
        if pool is not None:
            batch.finish()
        elif figures:
            make_figures(runs, out, None, formats, progress)
    except BaseException:  # Ctrl-C, SIGTERM, an error: stop the workers, do not wait on them
        if pool is not None:
            pool.terminate()
            pool = None
        remove_temporaries(out)
        raise
    finally:
        if pool is not None:
            pool.close()
    return metrics
