"""Helpers of tests/test_interrupts.py and tests/test_damaged.py: run the CLI, signal it, check.

``signal_cli`` starts ``python -m dualarm.cli ...`` in its own session, waits for a point in
time given by a predicate on what the command printed and wrote, sends SIGINT to the whole
process group (as Ctrl-C in a terminal does) or SIGTERM to the process alone (as a
supervisor's ``kill`` does), and returns what happened. ``assert_complete`` opens every file
of an output folder completely.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import psutil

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
    """The environment of the child: this test's ``sys.path`` first (the worktree's src)."""
    e = dict(os.environ)
    src = str(Path(__file__).resolve().parents[1] / "src")
    e["PYTHONPATH"] = os.pathsep.join([src, e.get("PYTHONPATH", "")]).rstrip(os.pathsep)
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


def _check_png(data: bytes) -> None:
    assert data.startswith(b"\x89PNG\r\n\x1a\n") and data[-12:-4] == b"\x00\x00\x00\x00IEND"


def _check_mp4(data: bytes) -> None:
    assert data[4:8] == b"ftyp" and b"moov" in data and b"mdat" in data


def assert_complete(folder: Path) -> list[Path]:
    """Every file under ``folder`` reads completely (npz, json, png, svg, md, parquet, mp4).

    No temporary file of an unfinished atomic write may be left. Returns the files.
    """
    files = sorted(p for p in folder.rglob("*") if p.is_file()) if folder.exists() else []
    for p in files:
        assert not p.name.endswith(".tmp"), f"temporary file left: {p}"
        data = p.read_bytes()
        if p.suffix == ".npz":
            with np.load(p, allow_pickle=False) as f:
                for k in f.files:
                    f[k]
        elif p.suffix == ".json":
            json.loads(data)
        elif p.suffix == ".png":
            _check_png(data)
        elif p.suffix == ".svg":
            ET.fromstring(data)
        elif p.suffix == ".md":
            assert data.endswith(b"\n")
        elif p.suffix == ".parquet":
            import pyarrow.parquet as pq

            pq.read_table(p)
        elif p.suffix == ".mp4":
            _check_mp4(data)
        else:
            raise AssertionError(f"unexpected file {p}")
    return files
