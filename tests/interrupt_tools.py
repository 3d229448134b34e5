"""Helpers of tests/test_interrupts.py and tests/test_damaged.py: run the CLI, signal it, check.

``signal_cli`` starts ``python -m dualarm.cli ...`` in its own session, waits for a point in
time given by a predicate on what the command printed and wrote, sends SIGINT to the whole
process group (as Ctrl-C in a terminal does) or SIGTERM to the process alone (as a
supervisor's ``kill`` does), and returns what happened. ``assert_complete`` checks that every
file of an output folder reads completely (with dualarm.io's own check, plus videos).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import psutil

from dualarm.io import file_damage

#: Seconds a command may take to reach the signal point, and to exit after the signal.
REACH_S = 240.0
EXIT_S = 60.0

Point = Callable[[list[str], float], bool]


@dataclass
class Signalled:
    """What a signalled command did: exit code, stderr, signal-to-exit time (s)."""

    returncode: int
    stderr: str
    stdout: str
    exit_s: float
    at_s: float
    children: int


def cli(*args: str) -> list[str]:
    """The command line of ``dualarm ARGS`` with this interpreter."""
    return [sys.executable, "-m", "dualarm.cli", *args]


def env() -> dict[str, str]:
    """The environment of the child: the folder of the ``dualarm`` this test imported first.

    So the child runs the same code as the test process (the worktree's ``src`` under
    ``PYTHONPATH=src``, the installed package in CI) and shares its numba cache: a kernel
    compiled in one is not compiled again in the other (the lane kernel takes minutes).
    """
    import site

    import dualarm

    e = dict(os.environ)
    home = Path(dualarm.__file__).resolve().parents[1]
    if home in {Path(p).resolve() for p in site.getsitepackages()}:
        return e  # installed: the child finds it there too
    e["PYTHONPATH"] = os.pathsep.join([str(home), e.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return e


def after(seconds: float) -> Point:
    """The point ``seconds`` after the start."""
    return lambda lines, t: t >= seconds


def printed(text: str) -> Point:
    """The point when a line containing ``text`` was printed on stdout."""
    return lambda lines, t: any(text in line for line in lines)


def exists(path: Path, pattern: str | None = None) -> Point:
    """The point when ``path`` (or a file matching ``pattern`` under it) exists."""
    if pattern is None:
        return lambda lines, t: path.exists()
    return lambda lines, t: path.is_dir() and any(path.glob(pattern))


def _descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.Error:
        return []


def _alive(procs: list[psutil.Process]) -> list[psutil.Process]:
    out = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except psutil.NoSuchProcess:
            pass
    return out


def signal_cli(args: list[str], point: Point, sig: int, group: bool) -> Signalled:
    """Run ``args``, send ``sig`` at ``point``, and check the common contract.

    Asserts: the command was still running at the point, it exits within ``EXIT_S`` s, and
    no process it started outlives it (all descendants seen at the signal are gone within
    10 s).
    """
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env(), start_new_session=True)
    lines: list[str] = []
    err: list[str] = []
    readers = [threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True),  # type: ignore[arg-type]
               threading.Thread(target=lambda: err.extend(proc.stderr), daemon=True)]  # type: ignore[arg-type]
    for r in readers:
        r.start()
    t0 = time.monotonic()
    try:
        while not point(list(lines), time.monotonic() - t0):
            assert proc.poll() is None, f"finished before the point: {''.join(err)[-2000:]}"
            assert time.monotonic() - t0 < REACH_S, "the point was not reached"
            time.sleep(0.01)
        kids = _descendants(proc.pid)
        assert proc.poll() is None, "finished before the signal"
        t_sig = time.monotonic()
        if group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        try:
            proc.wait(timeout=EXIT_S)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"no exit {EXIT_S:g} s after the signal (a hang)") from None
        exit_s = time.monotonic() - t_sig
        for r in readers:
            r.join(10)
        deadline = time.monotonic() + 10
        while _alive(kids) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = _alive(kids)
        assert not left, f"orphans: {[(p.pid, p.name()) for p in left]}"
        return Signalled(proc.returncode, "".join(err), "".join(lines), exit_s, t_sig - t0,
                         len(kids))
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        for p in _alive(_descendants(proc.pid)):
            p.kill()


def assert_one_line(res: Signalled, sig: int) -> None:
    """Exit 130 / 143 and exactly the one line on stderr, no traceback."""
    code, line = {signal.SIGINT: (130, "dualarm: interrupted"),
                  signal.SIGTERM: (143, "dualarm: terminated")}[sig]
    assert "Traceback" not in res.stderr and "SystemError" not in res.stderr, res.stderr
    assert res.stderr.strip().splitlines() == [line], res.stderr
    assert res.returncode == code, res.stderr


def _check_mp4(data: bytes) -> None:
    assert data[4:8] == b"ftyp" and b"moov" in data and b"mdat" in data


#: Suffixes that :func:`dualarm.io.file_damage` reads completely.
CHECKED = (".npz", ".json", ".png", ".svg", ".md", ".parquet")


def assert_complete(folder: Path) -> list[Path]:
    """Every file under ``folder`` (recursively, hidden ones too) reads completely.

    The content check is dualarm's own :func:`dualarm.io.file_damage` (the one a resumed
    run trusts; tests/test_damaged.py checks it on truncated and random files of every
    suffix). Stricter here: no temporary file of an unfinished atomic write may be left, an
    ``.mp4`` must have its ``ftyp``, ``moov`` and ``mdat`` boxes (dualarm does not check
    videos), and a file of any other suffix is an error. Returns the files.
    """
    files = sorted(p for p in folder.rglob("*") if p.is_file()) if folder.exists() else []
    for p in files:
        assert not p.name.endswith(".tmp"), f"temporary file left: {p}"
        if p.suffix == ".mp4":
            _check_mp4(p.read_bytes())
            continue
        assert p.suffix in CHECKED, f"unexpected file {p}"
        why = file_damage(p)
        assert why is None, f"{p}: {why}"
    return files
