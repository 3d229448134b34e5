"""Execute a sweep: chunks computed locally or as Dask tasks, stored, resumed, joined.

Each chunk is a pure function of the sweep (``compute_chunk``): its runs are seeded by the
chunk index (:mod:`dualarm.sweep.sample`), so the table does not depend on where or in which
order chunks run. The process that drives the sweep writes every finished chunk atomically
(:mod:`dualarm.sweep.store`); a sweep started again with the same file and ``--out``
recomputes only the chunks whose file is missing or cannot be trusted, and ends with the
same ``results.parquet``.

Engines: ``workers = None`` runs the chunks one after another in this process; ``workers =
N`` starts a Dask ``LocalCluster`` of ``N`` single-threaded worker processes; ``scheduler =
"tcp://host:8786"`` uses an existing Dask cluster (an unreachable one is a one-line
:class:`SweepError` after ``connect_timeout`` seconds). With Dask, chunks are submitted as
tasks and their tables come back to this process, so workers need no shared file system.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dualarm.errors import DualArmError
from dualarm.interrupts import critical
from dualarm.io import remove_temporaries, write_text
from dualarm.sweep.sample import chunk_runs, chunk_tasks
from dualarm.sweep.spec import FORMAT_VERSION, SweepSpec, sweep_hash
from dualarm.sweep.store import check_manifest, chunk_path, read_chunk, write_table


class SweepError(DualArmError):
    """A sweep cannot run: unreachable scheduler, unwritable output, bad engine options."""


@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes:
        table: all rows (a ``pyarrow.Table``, sorted by ``run_id``).
        computed: chunks computed in this call; ``resumed``: chunks read from disk;
        damaged: ``(chunk, reason)`` of chunk files that were not trusted and recomputed.
        repaired: one line per other damaged file that was rewritten (the manifest).
        seconds: wall time; ``dashboard``: the Dask dashboard address, if any.
    """

    table: Any
    computed: list[int] = field(default_factory=list)
    resumed: list[int] = field(default_factory=list)
    damaged: list[tuple[int, str]] = field(default_factory=list)
    repaired: list[str] = field(default_factory=list)
    seconds: float = 0.0
    dashboard: str | None = None


def compute_chunk(spec_json: str, base: dict[str, Any], chunk: int) -> Any:
    """The ``pyarrow.Table`` of chunk ``chunk`` (runs in a worker; pure)."""
    import pyarrow as pa

    spec = SweepSpec.model_validate_json(spec_json)
    runs = chunk_runs(spec, base, chunk)
    if spec.kind == "robot":
        from dualarm.sweep.robot import run_chunk as run_robot

        cols = run_robot(spec, runs)
    else:
        from dualarm.sweep.taskspace import run_chunk

        cols = run_chunk(spec, runs)
    return pa.table(cols)


def check_runs(spec: SweepSpec, base: dict[str, Any]) -> None:
    """Validate the first task's runs (one per grid point) before any work starts.

    A bad ``[grid]`` value or ``[random]`` key path is then a one-line error before the
    manifest is written or a Dask cluster is started (not a worker traceback).

    Raises:
        ScenarioError: a run's configuration fails the base's schema.
    """
    first = chunk_runs(spec.model_copy(update={"chunk_size": 1}), base, 0)
    if spec.kind == "robot":
        try:  # the robot engine knows variants the experiment schema does not ("mink")
            from dualarm.sweep.robot import check_config
        except ImportError:  # pragma: no cover - compute_chunk reports it
            return
        for r in first:
            check_config(r.config)
    else:
        from dualarm.config import parse_scenario

        for r in first:
            parse_scenario(r.config).problem()


def _runs_in(spec: SweepSpec, chunk: int) -> int:
    return len(chunk_tasks(spec, chunk)) * spec.grid_size


HOUSEKEEPING: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.worker.memory.monitor-interval": "500ms",
    "distributed.admin.system-monitor.interval": "2s",
}
"""Dask settings of the engine's own ``LocalCluster``, where a chunk is one long compiled call.

Dask's defaults suit many short Python tasks: each worker samples its task's stack every 10
ms for the dashboard's profile (a sweep's profile shows one compiled call and nothing
inside it), measures its event loop every 20 ms, its nanny polls its memory every 100 ms and
the system monitor runs every 500 ms. On a 2-core machine running 2 workers, over a 10 s
sweep, these took 0.38-0.47 s of CPU in each worker's event loop and 0.43-0.59 s in this
process's (scheduler and nannies); with these settings 0.11-0.12 s and 0.20-0.22 s (CPU time
per thread), time given back to the chunks when the workers fill the cores. A setting the
user has made (a config file, a ``DASK_*`` variable, ``dask.config.set``) is kept
(:func:`housekeeping`)."""


def housekeeping() -> dict[str, Any]:
    """:data:`HOUSEKEEPING`, less the settings the user has made.

    A setting counts as the user's when a Dask configuration file or a ``DASK_*``
    environment variable names it (even at Dask's default value) or when its current value
    is not Dask's default (``dask.config.set`` in this process). A setting this Dask does
    not have is left out.
    """
    import dask.config
    import distributed  # noqa: F401 - adds its defaults to Dask's

    defaults = dask.config.merge(*dask.config.defaults)
    # the configuration files and DASK_* variables; not the configuration a process started
    # by Dask inherits whole (DASK_INTERNAL_INHERIT_CONFIG), which would name every setting
    env = {k: v for k, v in os.environ.items() if k != "DASK_INTERNAL_INHERIT_CONFIG"}
    try:
        files = dask.config.collect(env=env)
    except (OSError, ValueError):  # a file broken since Dask read it: values only
        files = {}
    missing = object()
    out = {}
    for key, value in HOUSEKEEPING.items():
        default = dask.config.get(key, missing, config=defaults)
        if default is missing:
            continue
        if dask.config.get(key, missing, config=files) is not missing:
            continue
        if dask.config.get(key, default) == default:
            out[key] = value
    return out


def local_cluster(workers: int) -> Any:
    """A Dask ``LocalCluster`` of ``workers`` single-threaded worker processes.

    Its workers ignore Ctrl-C (:mod:`dualarm.sweep.worker_init`: the signal reaches the whole
    process group, and the driving process handles it) and run with :func:`housekeeping`'s
    settings (a nanny hands its worker the configuration current when it starts).
    """
    import dask.config
    from distributed import LocalCluster

    with dask.config.set(housekeeping()):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL,
                            preload=["dualarm.sweep.worker_init"])


def _client(workers: int | None, scheduler: str | None, connect_timeout: float) -> Any:
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - dask is a declared dependency
        raise SweepError(f"--workers/--scheduler need dask[distributed] ({exc})") from None
    if scheduler is not None:
        try:
            return Client(scheduler, timeout=f"{connect_timeout}s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"cannot reach the Dask scheduler {scheduler!r} within "
                             f"{connect_timeout:g} s ({type(exc).__name__}); start one with "
                             "`dask scheduler` and `dask worker ADDRESS`") from None
    assert workers is not None
    # a signal while the cluster starts is acted on once it has started (critical), so that
    # it can be closed here
    cluster = None
    try:
        with critical():
            cluster = local_cluster(workers)
        return Client(cluster), cluster
    except BaseException:
        if cluster is not None:
            cluster.close()
        raise


_POLL_S = 0.02  # how often finished Dask futures are collected (s)


def _quiet_dask() -> None:
    """Silence Dask's and Tornado's loggers (for a shutdown after an interrupt)."""
    import logging

    for name in ("distributed", "tornado"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def run_sweep(
    spec: SweepSpec,
    base: dict[str, Any],
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    fresh: bool = False,
    connect_timeout: float = 5.0,
    progress: Callable[[int, int, str], None] | None = None,
    on_dashboard: Callable[[str], None] | None = None,
) -> SweepResult:
    """Run (or resume) the sweep into ``out`` and return its table.

    Args:
        spec: the sweep, from :func:`dualarm.sweep.load_sweep`.
        base: its base scenario (a mapping), from the same call.
        out: output directory.
        workers: Dask ``LocalCluster`` workers (``None``: in this process).
        scheduler: address of an existing Dask scheduler (overrides ``workers``).
        fresh: discard what ``out`` holds.
        connect_timeout: seconds to wait for ``scheduler``.
        progress: called as ``progress(runs_done, runs_total, message)`` after each chunk.
        on_dashboard: called with the Dask dashboard address when there is one.

    Raises:
        ScenarioError: ``out`` holds a different sweep (and not ``fresh``).
        SweepError: engine problems (bad ``workers``, unreachable scheduler).
    """
    try:
        import pyarrow as pa
    except ImportError:
        raise SweepError("dualarm sweep needs pyarrow and dask: pip install "
                         "'dualarm[sweep]'") from None
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise SweepError(f"workers must be an integer >= 1, got {workers!r}")
    t0 = time.perf_counter()
    out = Path(out)
    digest = sweep_hash(spec, base)
    check_runs(spec, base)
    note = check_manifest(out, digest, {"name": spec.name, "runs": spec.n_runs,
                                        "chunks": spec.n_chunks, "format": FORMAT_VERSION},
                          fresh)
    res = SweepResult(table=None, repaired=[note] if note else [])
    remove_temporaries(out)
    remove_temporaries(out / "chunks")
    tables: dict[int, Any] = {}
    todo: list[int] = []
    for c in range(spec.n_chunks):
        table, why = read_chunk(chunk_path(out, c), digest, c, _runs_in(spec, c))
        if table is None:
            todo.append(c)
            if why != "missing":
                res.damaged.append((c, why))
        else:
            tables[c] = table
            res.resumed.append(c)
    total = spec.n_runs
    done = sum(_runs_in(spec, c) for c in tables)
    if progress:
        progress(done, total, f"{len(tables)} chunks on disk, {len(todo)} to compute")

    def finish(c: int, table: Any) -> None:
        nonlocal done
        write_table(chunk_path(out, c), table,
                    {"dualarm.sweep_hash": digest, "dualarm.chunk": str(c)})
        tables[c] = table
        res.computed.append(c)
        done += table.num_rows
        if progress:
            progress(done, total, f"chunk {c}")

    spec_json = spec.model_dump_json()
    if todo and workers is None and scheduler is None:
        for c in todo:
            finish(c, compute_chunk(spec_json, base, c))
    elif todo:
        if scheduler is None and spec.kind == "taskspace" and spec.integrator == "rk4":
            # compile the lane kernel here (or load it from numba's cache) before the local
            # workers start: they then load it from the cache instead of each compiling it
            # (once per install, but about 20-30 s and 300 MB each)
            if progress:
                progress(done, total, "compiling the lane kernel (once per install)")
            from dualarm.core import lanes

            lanes.compiled()
        client, cluster = _client(workers, scheduler, connect_timeout)
        try:
            res.dashboard = client.dashboard_link
            if on_dashboard and res.dashboard:
                on_dashboard(res.dashboard)
            futures = {client.submit(compute_chunk, spec_json, base, c, key=f"chunk-{c}-"
                                     f"{digest[:12]}", pure=False): c for c in todo}
            # poll here rather than block inside distributed's own waits: Ctrl-C then lands
            # in this loop, not in a half-done gather (whose cancellation logs errors)
            while futures:
                ready = [f for f in futures if f.done()]
                for fut in ready:
                    with critical():
                        table = fut.result()
                    finish(futures.pop(fut), table)
                if not ready:
                    time.sleep(_POLL_S)
        except BaseException:
            _quiet_dask()  # interrupted: the cancelled tasks' log lines are noise
            raise
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    table = pa.concat_tables([tables[c] for c in range(spec.n_chunks)],
                             promote_options="default")
    table = table.sort_by("run_id").replace_schema_metadata(None)
    write_table(out / "results.parquet", table, {"dualarm.sweep_hash": digest})
    res.table = table
    res.seconds = time.perf_counter() - t0
    write_text(out / "timing.json", json.dumps({"seconds": res.seconds,
                                                "computed": len(res.computed),
                                                "resumed": len(res.resumed)}))
    return res
