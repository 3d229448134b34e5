"""The ``dualarm`` command line.

Bad input (any :class:`dualarm.errors.DualArmError`, a bad option or argument) prints one
line on stderr and exits with code 2, without a traceback.
"""

from __future__ import annotations

import contextlib
import functools
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, ParamSpec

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
from rich.table import Table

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

        print(f"dualarm {__version__}")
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


console = Console(width=None if sys.stdout.isatty() else 130)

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


def _table(title: str, header: list[str], rows: list[list[str]]) -> None:
    t = Table(title=title)
    for i, h in enumerate(header):
        t.add_column(h, no_wrap=i < 2)  # names stay whole; numbers may wrap
    for r in rows:
        t.add_row(*r)
    console.print(t)


@app.command()
@_checked_outputs()
def paper(
    out: OutOption = Path("out/paper"),
    no_figures: Annotated[bool, typer.Option("--no-figures", help="metrics only")] = False,
) -> None:
    """Regenerate the paper's five figures, its metrics table and metrics.json."""
    from dualarm.experiments.paper import TABLE_HEADER, run_paper, table_rows

    t0 = time.perf_counter()
    metrics = run_paper(out, figures=not no_figures)
    _table("Absolute-task metrics (settling at 2 % of the initial error)", TABLE_HEADER,
           table_rows(metrics))
    what = "metrics.json and table.md" if no_figures else "metrics.json, table.md, 5 figures"
    console.print(f"wrote {what} to {out} in {time.perf_counter() - t0:.2f} s")


@app.command()
@_checked_outputs()
def simulate(
    scenario: Annotated[Path, typer.Argument(help="scenario TOML file")],
    out: OutOption = Path("out/simulate"),
) -> None:
    """Simulate one task-space scenario: trajectory.npz, metrics.json and a figure."""
    from dualarm import plots
    from dualarm.config import load_scenario
    from dualarm.io import json_safe, write_json, write_npz
    from dualarm.sim import simulate as run

    sc = load_scenario(scenario)
    tr = run(sc.problem(), sc.integrator.kind, **sc.integrator_options())
    out.mkdir(parents=True, exist_ok=True)
    write_npz(out / "trajectory.npz", tr.arrays())
    write_json(out / "metrics.json", tr.metrics)
    panels = plots.PANELS_POSE if sc.plant == "frames" else plots.PANELS_POINTS
    plots.save(plots.figure({sc.name: tr}, panels, f"{sc.name} ({sc.integrator.kind})"),
               out / "figure", formats=("png",))
    console.print_json(data=json_safe(tr.metrics))
    console.print(f"wrote {out}/trajectory.npz, metrics.json, figure.png")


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
        Path | None, typer.Option("--video", help="render one variant to this MP4 file")
    ] = None,
    video_variant: Annotated[
        str, typer.Option("--video-variant", help="variant shown in the video")
    ] = "asymmetric",
    dynamic: Annotated[
        bool, typer.Option("--dynamic", help="MuJoCo dynamics, velocity servos, <= 250 Hz")
    ] = False,
    fresh: Annotated[bool, typer.Option("--fresh", help="re-run up-to-date variants")] = False,
    no_figure: Annotated[bool, typer.Option("--no-figure", help="metrics only")] = False,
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
        if video_variant not in cfg.variants:
            raise InvalidInputError(f"--video-variant {video_variant!r} is not run; choose "
                                    f"one of {', '.join(cfg.variants)}")
        if video.suffix.lower() != ".mp4" or video.is_dir():
            raise InvalidInputError(f"--video must name an .mp4 file, got {str(video)!r}")
        from dualarm.robot.render import gl_backend

        gl_backend()  # no GL: fail now, not after the runs (the folder is checked already)
    res = rx.run_experiment(cfg, out, fresh=fresh, figure=not no_figure,
                            progress=lambda line: console.print(f"  {line}"))
    m = res.metrics
    _table(f"{cfg.name}: model {m['model']}, {cfg.mode}, {cfg.duration:g} s at "
           f"{cfg.rate_hz:g} Hz", rx.TABLE_HEADER, rx.table_rows(m))
    console.print(rx.TABLE_UNITS)
    qc = m.get("qp_comparison")
    if qc:
        rows = [[mode, f"{s['position_iae']:.4g}", f"{s['orientation_iae']:.4g}",
                 f"{s['residual_relative_max']:.1e}", f"{s['residual_absolute_max']:.1e}",
                 f"{s['clearance_mm']:.1f}", "yes" if s["V_monotone"] else "no",
                 str(s["fallbacks"])]
                for mode, s in qc.items() if mode != "variant"]
        _table(f"weighted vs hierarchical QP ({qc['variant']})",
               ["QP", "IAE p", "IAE θ", "max |r_rel|", "max |r_abs|", "clear", "V↓", "fb"],
               rows)
    for ch, changes in m["comparison"].items():
        parts = [f"{v} {100 * c:+.1f} %" for v, c in changes.items() if v != "symmetric"]
        console.print(f"{ch.replace('_', ' ')} vs symmetric: {', '.join(parts)}")
    console.print(f"wrote {out}/metrics.json, {len(cfg.variants)} npz"
                  f"{'' if no_figure else ', robot.png/svg'} in {res.timings['total']:.2f} s "
                  f"(ran {len(res.ran)}, resumed {len(res.skipped)})")
    if video is not None:
        t1 = time.perf_counter()
        n = rx.render_run_video(res.setup, res.records[video_variant], video)
        console.print(f"wrote {video} ({n} frames, {video_variant}) in "
                      f"{time.perf_counter() - t1:.2f} s")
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
    figs = [] if no_figure else S.make_figure(res.table, keys, out / "sweep")
    console.print(f"wrote {out}/results.parquet ({res.table.num_rows} rows), summary.json"
                  f"{''.join(', ' + p.name for p in figs)}; computed {len(res.computed)} "
                  f"chunks, resumed {len(res.resumed)}, in {time.perf_counter() - t0:.1f} s")


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the app, turning user errors into one line and exit code 2."""
    main_thread = threading.current_thread() is threading.main_thread()
    previous = _install_handlers() if main_thread else {}
    watchdog = _start_watchdog() if main_thread else None
    try:
        try:
            command = typer.main.get_command(app)
            rv = command.main(args=argv, prog_name="dualarm", standalone_mode=False)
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
        sys.exit(getattr(e, "exit_code", 0))
    except tuple(_USAGE) as e:
        if type(e).__name__ == "NoArgsIsHelpError":  # bare `dualarm`: show the help
            print(e.format_message())  # type: ignore[attr-defined]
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


if __name__ == "__main__":  # pragma: no cover
    main()
