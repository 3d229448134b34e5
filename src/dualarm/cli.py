"""The ``dualarm`` command line.

Bad input (any :class:`dualarm.errors.DualArmError`, a bad option or argument) prints one
line on stderr and exits with code 2, without a traceback.

Output: the width is ``COLUMNS`` if set, else the terminal's, else 80 (stdout not a
terminal); a table wider than that is printed in parts that repeat its key columns
(:mod:`dualarm.tables`), never with a cut number. Steps longer than about a second show a
progress bar. Figures are written as PNG and SVG; ``--pdf`` adds PDF.
``dualarm simulate --json`` prints only the metrics, as JSON, on stdout.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any, ParamSpec

if getattr(sys.modules.get("multiprocessing") and sys.modules["multiprocessing"]
           .current_process(), "_inheriting", False):  # pragma: no cover - in a child
    # a process spawned by this command (a Dask worker) that imports the command's main
    # module: Ctrl-C reaches it too, but the command handles it and ends its children
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
elif (__name__ == "__main__" or Path(sys.argv[0]).name == "dualarm") and (
        threading.current_thread() is threading.main_thread()):
    # started as the command: until main() installs its handlers (the imports below take
    # a few tenths of a second), a signal ends the process at once with the one line
    import signal

    from dualarm.interrupts import exit_at_once

    signal.signal(signal.SIGINT, exit_at_once)
    signal.signal(signal.SIGTERM, exit_at_once)

import typer
from rich.console import Console

from dualarm.errors import DualArmError, InvalidInputError
from dualarm.interrupts import Terminated as _Terminated
from dualarm.interrupts import from_signal as _from_signal
from dualarm.interrupts import install_handlers as _install_handlers
from dualarm.interrupts import raise_pending as _raise_pending
from dualarm.interrupts import restore_handlers as _restore_handlers
from dualarm.interrupts import start_watchdog as _start_watchdog
from dualarm.interrupts import stop_watch as _stop_watch
from dualarm.interrupts import stop_watchdog as _stop_watchdog

# Usage errors: recent typer releases vendor click (typer._click), older ones raise the
# click package's exceptions; click itself is not a dependency of recent typer.
_USAGE: list[type[Exception]] = []
_EXIT: list[type[BaseException]] = [typer.Exit]
_ABORT: list[type[BaseException]] = [typer.Abort]
try:
    from typer._click import exceptions as _vendored  # type: ignore[import-not-found]

    _USAGE.append(_vendored.UsageError)
except ImportError:  # pragma: no cover
    pass
try:
    import click

    _USAGE.append(click.UsageError)
    _EXIT.append(click.exceptions.Exit)
    _ABORT.append(click.exceptions.Abort)
except ImportError:  # pragma: no cover
    pass

P = ParamSpec("P")


def _version(value: bool) -> None:
    if value:
        from dualarm import __version__

        _echo(f"dualarm {__version__}")
        raise typer.Exit()


app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Cooperative dual-arm control with online-adapted cooperation (asymmetric ECTS).",
)


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True,
                           help="print the version and exit")
    ] = False,
) -> None:
    """Cooperative dual-arm control with online-adapted cooperation (asymmetric ECTS)."""


def console_width(environ: Mapping[str, str] | None = None) -> int:
    """Width of the console output (characters).

    ``COLUMNS`` if it is a positive integer; else the terminal's width if stdout is a
    terminal; else 80. Tables are split to fit it (:mod:`dualarm.tables`), never cut.
    """
    import os
    import shutil

    env = os.environ if environ is None else environ
    cols = env.get("COLUMNS", "").strip()
    if cols.isdigit() and int(cols) > 0:
        return int(cols)
    if sys.stdout.isatty():
        return shutil.get_terminal_size((80, 24)).columns
    return 80


def _discard_stdout() -> None:
    """Point standard output at the null device (its reader has gone: ``dualarm ... | head``)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # no file descriptor (a test's capture): nothing to redirect
        pass


def _stdout_reader_gone() -> bool:
    """Whether standard output is a pipe whose reading end has been closed."""
    try:
        import select

        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        # Linux reports a closed reader as POLLERR; other systems may say POLLHUP
        return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in poll.poll(0))
    except (AttributeError, OSError, ValueError):  # no poll (Windows), no descriptor
        return False


def _echo(text: str) -> None:
    """Print ``text`` on standard output; a reader that has gone (``| head``) is no error.

    (click would turn the broken pipe into exit code 1 with no message.)
    """
    try:
        print(text, flush=True)
    except BrokenPipeError:
        _discard_stdout()


class _Console(Console):
    """rich's console, which keeps the command going when its reader goes away.

    rich's own reaction to a broken pipe is to exit (code 1): ``dualarm robot ... | head -1``
    then stopped after its first lines, with the remaining runs, ``metrics.json`` or a sweep's
    summary never written. Here the console falls silent and the work goes on.
    """

    def on_broken_pipe(self) -> None:
        self.quiet = True
        _discard_stdout()


# soft wrap: a message line (paths, numbers) is never broken by rich; the terminal wraps it
console = _Console(width=console_width(), soft_wrap=True)


def _caption(text: str) -> None:
    """Print prose wrapped at the console width (at spaces)."""
    console.print(text, soft_wrap=False)

def _out_dir(value: Path) -> Path:
    """``--out`` must be a directory or not exist yet (it is created)."""
    if value.exists() and not value.is_dir():
        raise InvalidInputError(f"--out {str(value)!r} exists and is not a directory; give a "
                                "directory (it is created if missing)")
    for parent in value.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InvalidInputError(
                    f"--out {str(value)!r} cannot be created: {str(parent)!r} is a file, not a "
                    "directory; give a directory (it is created if missing)")
            break
    return value


OutOption = Annotated[Path, typer.Option("--out", "-o", help="output directory (created)",
                                         callback=_out_dir)]


def _checked_outputs(*, resumed: tuple[str, ...] = ()) -> Callable[
        [Callable[P, None]], Callable[P, None]]:
    """Run the command inside :func:`dualarm.io.output_dir` for ``out`` (and ``video``'s folder).

    Every output folder is created and proven writable before any work (one line, exit 2,
    if not); if the command fails or is interrupted, the folders it created are removed
    again unless they hold complete files. Damaged files already in ``out`` are reported,
    one line each, before the command rewrites them (files matching ``resumed`` are left to
    the command, which checks and reports them itself).
    """

    def decorate(command: Callable[P, None]) -> Callable[P, None]:
        @functools.wraps(command)
        def wrapper(*args: P.args, **kwargs: P.kwargs) -> None:
            from dualarm.io import damaged_files, output_dir, remove_temporaries

            with contextlib.ExitStack() as stack:
                out = kwargs.get("out")
                if isinstance(out, Path):
                    stack.enter_context(output_dir(out, "--out"))
                    remove_temporaries(out)  # of writes killed by SIGKILL
                    for path, why in damaged_files(out, skip=resumed):
                        console.print(f"{path}: damaged ({why}); it is computed again")
                video = kwargs.get("video")
                if isinstance(video, Path) and not video.is_dir():
                    stack.enter_context(output_dir(video.parent, "--video"))
                command(*args, **kwargs)

        return wrapper

    return decorate


def _table(title: str, header: list[str], rows: list[list[str]], keys: int = 1) -> None:
    """Print a table at the console width, split into parts that repeat the ``keys`` columns."""
    from dualarm.tables import fitted_tables

    for t in fitted_tables(title, header, rows, console.width, keys):
        console.print(t, soft_wrap=False)  # the title wraps at the width too


PdfOption = Annotated[bool, typer.Option("--pdf", help="also write the figures as PDF")]


def _first_use(kernel: Any) -> str:
    """A note for a progress bar when ``kernel`` is not in numba's cache yet ("" if it is)."""
    from dualarm.core.jit import is_cached

    if is_cached(kernel) is False:
        return " (first run since installing: compiling the kernels, once)"
    return ""


@contextmanager
def _progress(enabled: bool = True) -> Iterator[Any]:
    """A ``rich`` progress display (bar, count, elapsed time) on the console, or ``None``.

    No refresh thread (``auto_refresh=False``; callers pass ``refresh=True``): the paper's
    figure workers are forked while it is shown, and a fork must not copy a thread's locks.
    """
    if not enabled:
        yield None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    columns = (TextColumn("{task.description}"), BarColumn(bar_width=24),
               MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=False, auto_refresh=False) as bar:
        yield bar


@app.command()
@_checked_outputs()
def paper(
    out: OutOption = Path("out/paper"),
    no_figures: Annotated[bool, typer.Option("--no-figures", help="metrics only")] = False,
    pdf: PdfOption = False,
) -> None:
    """Regenerate the paper's five figures, its metrics table and metrics.json."""
    from dualarm.core.loop import run_batch
    from dualarm.experiments.paper import TABLE_CAPTION, TABLE_HEADER, run_paper, table_rows
    from dualarm.style import formats_with

    t0 = time.perf_counter()
    first = _first_use(run_batch)
    with _progress() as bar:
        tasks: dict[str, Any] = {}

        def progress(stage: str, done: int, total: int) -> None:
            what = "integrating the runs" if stage == "runs" else "drawing the figures"
            if stage == "runs" and done == 0:  # the first run compiles, if any
                what += first
            if stage not in tasks:
                tasks[stage] = bar.add_task(what, total=total)
            bar.update(tasks[stage], description=what, completed=done, total=total,
                       refresh=True)

        metrics = run_paper(out, figures=not no_figures, formats=formats_with(pdf),
                            progress=progress)
    _table("Absolute-task metrics (settling at 2 % of the initial error)", TABLE_HEADER,
           table_rows(metrics), keys=2)
    _caption(TABLE_CAPTION)
    kinds = "PNG, SVG, PDF" if pdf else "PNG, SVG"
    what = ("metrics.json and table.md" if no_figures
            else f"metrics.json, table.md, 5 figures ({kinds})")
    console.print(f"wrote {what} to {out} in {time.perf_counter() - t0:.2f} s")


def _law_name(sc: Any) -> str:
    """The law of a scenario: the translation law's kind, or ``translation/rotation``."""
    p, w = sc.law.translation.kind, sc.law.rotation.kind
    return p if sc.plant == "points" or p == w else f"{p}/{w}"


@app.command()
@_checked_outputs()
def simulate(
    scenario: Annotated[Path, typer.Argument(help="scenario TOML file")],
    out: OutOption = Path("out/simulate"),
    as_json: Annotated[
        bool, typer.Option("--json", help="print the metrics as JSON on stdout, nothing else")
    ] = False,
    pdf: PdfOption = False,
) -> None:
    """Simulate one task-space scenario: trajectory.npz, metrics.json and a figure (PNG, SVG)."""
    import json

    from dualarm import plots
    from dualarm.config import load_scenario
    from dualarm.experiments.paper import TABLE_CAPTION, TABLE_HEADER, metric_row
    from dualarm.io import json_safe, write_json, write_npz
    from dualarm.sim import simulate as run
    from dualarm.style import formats_with, law_style

    sc = load_scenario(scenario)
    law = _law_name(sc)
    with _progress(enabled=not as_json) as bar:
        step = bar.add_task(f"integrating ({sc.integrator.kind})", total=1) if bar else None
        if bar:
            bar.refresh()
        tr = run(sc.problem(), sc.integrator.kind, **sc.integrator_options())
        out.mkdir(parents=True, exist_ok=True)
        write_npz(out / "trajectory.npz", tr.arrays())
        write_json(out / "metrics.json", tr.metrics)
        if bar:
            bar.update(step, completed=1)
            step = bar.add_task("drawing the figure", total=1)
            bar.refresh()
        panels = plots.PANELS_POSE if sc.plant == "frames" else plots.PANELS_POINTS
        first = law_style(law.split("/")[0])  # mixed laws: the translation law's colour
        styles = {law: first if "/" not in law else first._replace(label=law)}
        fig = plots.figure({law: tr}, panels, f"{sc.name} ({law}, {sc.integrator.kind})",
                           styles=styles)
        files = plots.save(fig, out / "figure", formats_with(pdf))
        if bar:
            bar.update(step, completed=1, refresh=True)
    if as_json:
        _echo(json.dumps(json_safe(tr.metrics), indent=2))
        return
    _table(f"{sc.name}: metrics (settling at 2 % of the initial error)", TABLE_HEADER,
           [metric_row(sc.plant, law, tr.metrics)], keys=2)
    _caption(TABLE_CAPTION)
    console.print(f"wrote {out}/trajectory.npz, metrics.json, "
                  f"{', '.join(p.name for p in files)}")


def _video_size(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` (pixels, each a multiple of 16 from 320x240 up) as ``(w, h)``."""
    parts = text.lower().split("x")
    try:
        w, h = (int(parts[0]), int(parts[1])) if len(parts) == 2 else (0, 0)
    except ValueError:
        w, h = 0, 0
    if not (320 <= w <= 7680 and 240 <= h <= 4320 and w % 16 == 0 and h % 16 == 0):
        raise InvalidInputError(f"--video-size {text!r}: give WIDTHxHEIGHT in pixels, "
                                f"multiples of 16 between 320x240 and 7680x4320, e.g. 1280x720")
    return w, h


@app.command()
@_checked_outputs(resumed=("*.npz",))
def robot(
    config: Annotated[
        Path | None, typer.Argument(help="experiment TOML (default: the built-in demo)")
    ] = None,
    out: OutOption = Path("out/robot"),
    model: Annotated[
        str | None, typer.Option("--model", help="model: default, panda_pair or yumi")
    ] = None,
    video: Annotated[
        Path | None, typer.Option("--video", help="render all variants side by side to this "
                                  "MP4 file")
    ] = None,
    video_variant: Annotated[
        str | None, typer.Option("--video-variant", help="render only this variant")
    ] = None,
    video_size: Annotated[
        str, typer.Option("--video-size", help="video size WIDTHxHEIGHT in pixels")
    ] = "1280x720",
    video_meshes: Annotated[
        bool, typer.Option("--video-meshes/--video-capsules",
                           help="draw the default model with the Panda meshes if installed")
    ] = True,
    dynamic: Annotated[
        bool, typer.Option("--dynamic", help="MuJoCo dynamics, velocity servos, <= 250 Hz")
    ] = False,
    fresh: Annotated[bool, typer.Option("--fresh", help="re-run up-to-date variants")] = False,
    no_figure: Annotated[bool, typer.Option("--no-figure", help="metrics only")] = False,
    pdf: PdfOption = False,
    no_collision: Annotated[
        bool, typer.Option("--no-collision", help="switch collision avoidance off")
    ] = False,
    hierarchical: Annotated[
        bool | None, typer.Option("--hierarchical/--weighted",
                                  help="strict task priorities, or the weighted QP")
    ] = None,
) -> None:
    """Two hands mate two parts while the pair moves to a goal: the cooperation laws compared."""
    from dualarm.errors import InvalidInputError
    from dualarm.experiments import robot as rx

    t0 = time.perf_counter()
    if config is None:
        cfg = rx.builtin_experiment(model or "default")
    else:
        cfg = rx.load_experiment(config)
        if model is not None:
            cfg = rx.parse_experiment({**cfg.model_dump(), "model": {"name": model}})
    if no_collision or hierarchical is not None:
        ik = cfg.ik.model_dump()
        if no_collision:
            ik["collision"] = False
        if hierarchical is not None:
            ik["hierarchical"] = hierarchical
        cfg = rx.parse_experiment({**cfg.model_dump(), "ik": ik})
    if dynamic:
        cfg = rx.parse_experiment({**cfg.model_dump(), "mode": "dynamic",
                                   "rate_hz": min(cfg.rate_hz, 250.0)})
    if video is not None:
        if video_variant is not None and video_variant not in cfg.variants:
            raise InvalidInputError(f"--video-variant {video_variant!r} is not run; choose "
                                    f"one of {', '.join(cfg.variants)}")
        video_wh = _video_size(video_size)
        if video.suffix.lower() != ".mp4" or video.is_dir():
            raise InvalidInputError(f"--video must name an .mp4 file, got {str(video)!r}")
        from dualarm.render.offscreen import gl_backend
        from dualarm.render.panels import video_indices
        from dualarm.render.video import render_grid_video

        gl_backend()  # no GL: fail now, not after the runs (the folder is checked already)
    from dualarm.control.kernel import control_kernel

    first = _first_use(control_kernel)
    with _progress() as bar:
        steps = bar.add_task("running the variants" + first, total=len(cfg.variants) + 1)
        bar.refresh()

        def progress(line: str) -> None:
            bar.console.print(f"  {line}")
            bar.advance(steps)
            bar.update(steps, description="running the variants")
            if bar.tasks[0].completed >= len(cfg.variants):
                bar.update(steps, description="metrics, QP comparison"
                           + ("" if no_figure else ", figure"))
            bar.refresh()

        res = rx.run_experiment(cfg, out, fresh=fresh, figure=not no_figure and not pdf,
                                progress=progress)
        if pdf and not no_figure:
            from dualarm.style import formats_with

            rx.make_figure(res.setup, res.records, out / "robot", formats_with(True))
        bar.update(steps, completed=len(cfg.variants) + 1, refresh=True)
    m = res.metrics
    _table(f"{cfg.name}: model {m['model']}, {cfg.mode}, {cfg.duration:g} s at "
           f"{cfg.rate_hz:g} Hz", rx.TABLE_HEADER, rx.table_rows(m))
    _caption(rx.TABLE_UNITS)
    if cfg.parts is not None:
        from dualarm.experiments.robot.held import parts_rows

        header, rows = parts_rows(m)
        _table(f"held parts: {cfg.parts.scene}", header, rows)
    qc = m.get("qp_comparison")
    if qc:
        rows = [[mode, f"{s['position_iae']:.4g}", f"{s['orientation_iae']:.4g}",
                 f"{s['residual_relative_max']:.1e}", f"{s['residual_absolute_max']:.1e}",
                 f"{s['clearance_mm']:.1f}", "yes" if s["V_monotone"] else "no",
                 str(s["fallbacks"])]
                for mode, s in qc.items() if mode != "variant"]
        _table(f"weighted vs hierarchical QP ({qc['variant']})",
               ["QP", "IAE p (m·s)", "IAE θ (rad·s)", "max |r_rel| (SI)", "max |r_abs| (SI)",
                "clear (mm)", "V↓", "fb (count)"], rows)
    for ch, changes in m["comparison"].items():
        parts = [f"{v} {100 * c:+.1f} %" for v, c in changes.items() if v != "symmetric"]
        console.print(f"{ch.replace('_', ' ')} vs symmetric: {', '.join(parts)}")
    console.print(f"wrote {out}/metrics.json, {len(cfg.variants)} npz"
                  f"{'' if no_figure else ', robot.png/svg' + ('/pdf' if pdf else '')}"
                  f"{'' if no_figure or cfg.parts is None else ', parts.png/svg'} in "
                  f"{res.timings['total']:.2f} s "
                  f"(ran {len(res.ran)}, resumed {len(res.skipped)})")
    if video is not None:
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

        t1 = time.perf_counter()
        shown = [video_variant] if video_variant is not None else list(cfg.variants)
        with Progress(TextColumn("  rendering video"), BarColumn(),
                      TextColumn("{task.completed}/{task.total} frames"),
                      TimeRemainingColumn(), console=console, transient=True) as bar:
            job = bar.add_task("video", total=len(video_indices(res.records[shown[0]])))
            n = render_grid_video(
                res.setup, res.records, video, shown, width=video_wh[0], height=video_wh[1],
                meshes=video_meshes,
                progress=lambda done, total: bar.update(job, completed=done, total=total))
        console.print(f"wrote {video} ({n} frames, {', '.join(shown)}, "
                      f"{video_wh[0]}x{video_wh[1]}) in {time.perf_counter() - t1:.2f} s")
    console.print(f"total {time.perf_counter() - t0:.2f} s")


@app.command()
@_checked_outputs(resumed=("sweep.json",))
def sweep(
    config: Annotated[Path, typer.Argument(help="sweep TOML (examples/sweep_quick.toml)")],
    out: OutOption = Path("out/sweep"),
    workers: Annotated[
        int | None, typer.Option("--workers", help="start a Dask LocalCluster of N workers")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="address of a running Dask scheduler")
    ] = None,
    fresh: Annotated[bool, typer.Option("--fresh", help="discard what --out holds")] = False,
    no_figure: Annotated[bool, typer.Option("--no-figure", help="table only")] = False,
    pdf: PdfOption = False,
    tasks: Annotated[
        int | None, typer.Option("--tasks", help="run only the first N tasks (a smoke test)")
    ] = None,
) -> None:
    """Many closed-loop runs from one sweep file: chunks, Parquet, resumable, local or Dask."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from dualarm.io import write_json
    from dualarm.sweep import load_sweep, run_sweep
    from dualarm.sweep import summary as S

    if workers is not None and scheduler is not None:
        raise InvalidInputError("give --workers or --scheduler, not both")
    spec, base = load_sweep(config)
    if tasks is not None:
        if tasks < 1:
            raise InvalidInputError(f"--tasks must be >= 1, got {tasks}")
        spec = spec.model_copy(update={"tasks": min(tasks, spec.tasks)})
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    console.print(f"{spec.name}: {spec.n_runs} runs ({spec.tasks} tasks x {spec.grid_size} "
                  f"grid points) in {spec.n_chunks} chunks -> {out}")
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TimeRemainingColumn())
    with Progress(*columns, console=console, transient=False) as bar:
        task = bar.add_task("runs", total=spec.n_runs, rate="")
        first: list[int] = []
        t_first = [time.perf_counter()]

        def progress(done: int, total: int, message: str) -> None:
            if not first:  # the first call reports what was already on disk
                first.append(done)
                t_first[0] = time.perf_counter()
            dt = time.perf_counter() - t_first[0]
            new = done - first[0]
            rate = f"{new / dt:,.0f} runs/s" if dt > 0 and new > 0 else ""
            bar.update(task, completed=done, rate=rate)

        res = run_sweep(spec, base, out, workers=workers, scheduler=scheduler, fresh=fresh,
                        progress=progress,
                        on_dashboard=lambda url: console.print(f"Dask dashboard: {url}"))
    for line in res.repaired:
        console.print(line)
    if res.damaged:
        for c, why in res.damaged:
            console.print(f"chunk {c}: {why}; recomputed")
    keys = list(spec.grid)
    summ = S.summarise(res.table, keys)
    write_json(out / "summary.json", {"sweep": spec.name, "runs": res.table.num_rows,
                                      "summary": summ})
    if summ:
        _table(f"{spec.name}: each law against symmetric on the same tasks (ratio < 1: better)",
               S.TABLE_HEADER, S.table_rows(summ, keys))
    elif res.table.num_rows:  # say why there is no table (summary.json holds an empty list)
        why = ("the sweep has no 'law' grid key" if "law" not in keys else
               "its 'law' grid has no 'symmetric' entry")
        console.print(f"no summary table: it compares each law with 'symmetric' on the same "
                      f"tasks, and {why} (add it to [grid] law); the runs are in "
                      f"results.parquet")
    from dualarm.style import formats_with

    figs = [] if no_figure else S.make_figure(res.table, keys, out / "sweep", formats_with(pdf))
    console.print(f"wrote {out}/results.parquet ({res.table.num_rows} rows), summary.json"
                  f"{''.join(', ' + p.name for p in figs)}; computed {len(res.computed)} "
                  f"chunks, resumed {len(res.resumed)}, in {time.perf_counter() - t0:.1f} s")


@app.command()
def view(
    out_dir: Annotated[Path, typer.Argument(help="folder of a finished `dualarm robot` run")],
    port: Annotated[
        int, typer.Option("--port", help="TCP port (the next free one if taken; 0: any)")
    ] = 8080,
    host: Annotated[
        str, typer.Option("--host", help="interface to listen on (default: this machine only)")
    ] = "127.0.0.1",
) -> None:
    """Serve an interactive 3-D page of a finished robot run in the browser (Ctrl-C stops)."""
    from dualarm.viewer import ViewerDependencyError, load_run_dir

    if not 0 <= port <= 65535:
        raise InvalidInputError(f"--port must be in 0..65535, got {port}")
    run = load_run_dir(out_dir)
    try:
        import viser  # noqa: F401
    except ImportError:
        raise ViewerDependencyError("dualarm view needs viser: pip install 'dualarm[view]'"
                                    ) from None
    from dualarm.viewer.app import LOCAL_HOSTS, Viewer, check_host

    check_host(host)
    if host not in LOCAL_HOSTS:
        print(f"dualarm: warning: listening on {host}: anyone who can reach this machine on "
              f"port {port} can view this run", file=sys.stderr, flush=True)
    _echo(f"dualarm view: preparing {len(run.variants)} variants of {run.directory} ...")
    viewer = Viewer(run, host=host, port=port)
    try:
        moved = f" (port {port} was taken)" if port not in (0, viewer.port) else ""
        _echo(f"dualarm view: serving {run.directory} ({', '.join(run.variants)}) at "
              f"{viewer.url}{moved}; Ctrl-C stops")
        while True:
            time.sleep(0.5)
    finally:
        viewer.stop()


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the app, turning user errors into one line and exit code 2."""
    console.width = console_width()  # COLUMNS as it is now (tests, wrappers)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = _install_handlers() if main_thread else {}
    watchdog = _start_watchdog() if main_thread else None
    try:
        try:
            command = typer.main.get_command(app)
            rv = command.main(args=argv, prog_name="dualarm", standalone_mode=False)
            sys.stdout.flush()  # here, not at exit: a closed pipe is then handled below
            _raise_pending()  # a signal deferred until the very end is not lost
        except Exception as e:  # an interrupt that a library turned into another error
            sig = _from_signal(e)  # (numba's SystemError, ctypes' ArgumentError, click's Abort)
            if sig is None:
                raise
            raise sig from None
    except KeyboardInterrupt:
        _stop_watch(main_thread)
        print("dualarm: interrupted", file=sys.stderr)
        sys.exit(130)
    except _Terminated:
        _stop_watch(main_thread)
        print("dualarm: terminated", file=sys.stderr)
        sys.exit(143)
    except tuple(_EXIT) as e:
        try:  # (--version, --help: their text is still in the buffer)
            sys.stdout.flush()
        except BrokenPipeError:
            _discard_stdout()
        sys.exit(getattr(e, "exit_code", 0))
    except tuple(_USAGE) as e:
        if type(e).__name__ == "NoArgsIsHelpError":  # bare `dualarm`: show the help
            _echo(e.format_message())  # type: ignore[attr-defined]
            sys.exit(0)
        msg = " ".join(e.format_message().split())  # type: ignore[attr-defined]
        print(f"dualarm: error: {msg}", file=sys.stderr)
        sys.exit(2)
    except tuple(_ABORT):
        print("dualarm: aborted", file=sys.stderr)
        sys.exit(130)
    except DualArmError as e:
        msg = " ".join(str(e).split())
        print(f"dualarm: error: {msg}", file=sys.stderr)
        sys.exit(2)
    except BrokenPipeError as e:
        if not _stdout_reader_gone():  # another pipe than standard output's
            print(f"dualarm: error: {e}", file=sys.stderr)
            sys.exit(2)
        _discard_stdout()  # the reader of the output stopped reading (| head): not an error
        sys.exit(0)
    except OSError as e:  # e.g. an unwritable output directory or a full disk
        print(f"dualarm: error: {e}", file=sys.stderr)
        sys.exit(2)
    finally:
        if main_thread:
            _stop_watchdog(watchdog)
            _restore_handlers(previous)
    # click returns the exit code instead of raising in non-standalone mode (e.g. 130 after
    # a KeyboardInterrupt it handled itself): honour it
    if isinstance(rv, int) and rv != 0:
        if rv == 130:
            print("dualarm: interrupted", file=sys.stderr)
        sys.exit(rv)


def run() -> None:
    """The ``dualarm`` console script: :func:`main`, then a quick exit.

    The objects left when the command ends are moved out of the garbage collector's reach
    (``gc.freeze``) before the interpreter shuts down: its last collections over everything
    numba and matplotlib loaded took 0.29 s of the paper command (0.04 s frozen). ``atexit``
    handlers and buffered output are unchanged; objects caught in reference cycles are not
    finalised at exit (everything the commands write is closed explicitly before). In-process
    callers (tests, notebooks) use :func:`main`, which does not freeze.
    """
    try:
        main()
    finally:
        gc.freeze()


if __name__ == "__main__":  # pragma: no cover
    run()
