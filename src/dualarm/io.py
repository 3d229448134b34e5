"""Atomic output: nothing a user computed is left half-written by a crash."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

from dualarm.errors import InvalidInputError
from dualarm.interrupts import critical, on_abandon


def _proc_umask() -> int | None:
    """The umask from the ``Umask:`` line of ``/proc/self/status`` (Linux 4.7+), else ``None``."""
    try:
        with open("/proc/self/status", "rb") as f:
            for line in f:
                if line.startswith(b"Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        return None
    return None


_umask_cache: list[int] = []


def current_umask() -> int:
    """The process umask (e.g. ``0o022``), without changing it where ``/proc`` tells it.

    Elsewhere it is read once, at import, by setting it to ``0o077`` and back (the only
    portable way): a file another thread created in that moment would be private, never
    world-writable. A later ``os.umask`` change is then not seen.
    """
    m = _proc_umask()
    if m is not None:
        return m
    if not _umask_cache:
        old = os.umask(0o077)
        os.umask(old)
        _umask_cache.append(old)
    return _umask_cache[0]


current_umask()  # where /proc cannot tell: the one umask round trip, now, at import


@contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``, else vanishes.

    For writers that need a file name (e.g. ffmpeg). The file gets the permissions a plain
    ``open()`` would give it (``mkstemp`` alone makes it 0600).
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp: str | None = None
    try:
        # a Ctrl-C / SIGTERM between creating the file and knowing its name would leave it
        # behind (seen once in the interrupt tests: an empty .mp4): the dualarm command
        # defers it to the end of this block, where the name is known and removed below
        with critical():
            fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=suffix, dir=p.parent)
            try:
                os.fchmod(fd, 0o666 & ~current_umask())
            finally:
                os.close(fd)
        yield Path(tmp)
        os.replace(tmp, p)
    except BaseException:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], object]) -> Path:
    """Write through ``write(file)`` into a temporary file beside ``path``, then rename.

    The data are flushed and ``fsync``-ed before the rename (:func:`atomic_path`).
    """
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    return Path(path)


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Atomically write ``data`` to ``path`` (:func:`atomic_write`)."""
    return atomic_write(path, lambda f: f.write(data))


def json_safe(x: Any) -> Any:
    """``x`` with numpy scalars as Python numbers and non-finite floats as ``None``."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def write_json(path: str | Path, data: Any) -> Path:
    """Atomically write ``data`` as indented JSON (non-finite floats become ``null``)."""
    return write_bytes(path, (json.dumps(json_safe(data), indent=2) + "\n").encode())


def write_npz(path: str | Path, arrays: Mapping[str, Any]) -> Path:
    """Atomically write arrays to a compressed ``.npz`` file."""
    return atomic_write(path, lambda f: np.savez_compressed(f, **arrays))  # type: ignore[arg-type]


def write_text(path: str | Path, text: str) -> Path:
    """Atomically write a text file (UTF-8)."""
    return write_bytes(path, text.encode())


class OutputError(InvalidInputError):
    """An output path (``--out``, ``--video``) cannot be created or written."""


def remove_temporaries(folder: str | Path) -> list[Path]:
    """Delete the temporary files of interrupted atomic writes in ``folder``; return them.

    :func:`atomic_path` (behind every writer here and the sweep's store) names them
    ``.NAME.XXXXXXXX.tmp``; a process killed while writing (SIGKILL, a power cut) leaves one
    behind. Any file of that form is incomplete by construction, so a new run may delete it.
    """
    d = Path(folder)
    removed = []
    if d.is_dir():
        for p in d.glob(".*.tmp"):
            if p.is_file():
                p.unlink(missing_ok=True)
                removed.append(p)
    return removed


def _missing_dirs(path: Path) -> list[Path]:
    """``path`` and those of its ancestors that do not exist, deepest first."""
    missing = []
    for p in (path, *path.parents):
        if p.exists():
            break
        missing.append(p)
    return missing


def _remove_if_empty(dirs: list[Path]) -> None:
    for d in dirs:  # deepest first
        try:
            d.rmdir()
        except OSError:  # not empty (a resumable state), or already gone
            return


def check_writable(path: str | Path, option: str = "--out") -> list[Path]:
    """Create directory ``path`` if needed and prove it writable; return the folders created.

    The proof is a real write (a temporary file, removed at once): permission bits say
    nothing for root, nor for read-only mounts or full disks.

    Raises:
        OutputError: ``path`` is a file, lies under a file, or cannot be created or written
            (``option`` names the command-line option in the message). Nothing is left
            behind.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(f"{option} {str(p)!r} is a file, not a directory; give a writable "
                          "directory (it is created if missing)")
    created = _missing_dirs(p)
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".dualarm-probe.", suffix=".tmp", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        _remove_if_empty(created)
        why = exc.strerror or type(exc).__name__
        raise OutputError(f"{option} {str(p)!r} is not writable ({why}); give a writable "
                          "directory (it is created if missing)") from None
    return created


@contextmanager
def output_dir(path: str | Path, option: str = "--out") -> Iterator[Path]:
    """Check ``path`` writable before any work (:func:`check_writable`); clean up on failure.

    If the block raises (bad input, a model error, Ctrl-C, SIGTERM), the temporary files of
    unfinished atomic writes are removed and so are the folders this call created, as long
    as they hold nothing: no empty ``--out`` is left behind, and complete files (a
    resumable state) are kept.
    """
    created = check_writable(path, option)
    entry = (Path(path), created)
    _IN_USE.append(entry)
    try:
        yield Path(path)
    except BaseException:
        if Path(path).is_dir():
            remove_temporaries(path)
        _remove_if_empty(created)
        raise
    finally:
        _IN_USE.remove(entry)


_IN_USE: list[tuple[Path, list[Path]]] = []
"""The folders of the :func:`output_dir` blocks running now, with the folders each created."""


def abandon_outputs() -> None:
    """The cleanup of :func:`output_dir` for every block in use, for a process about to end.

    Called by the CLI when it must exit at once (a signal during a compiled kernel): removes
    temporaries, then the folders that the blocks created if they are empty.
    """
    for path, created in reversed(_IN_USE):
        if path.is_dir():
            remove_temporaries(path)
        _remove_if_empty(created)


on_abandon(abandon_outputs)


def file_damage(path: str | Path) -> str | None:
    """Why the file ``path`` cannot be read completely, or ``None`` if it can (or is absent).

    Checked by suffix: ``.npz`` (every array decompressed), ``.json`` (parsed), ``.png``
    (signature and final ``IEND`` chunk), ``.svg`` (parsed as XML), ``.parquet`` (read),
    ``.md`` (UTF-8 text ending in a newline). Other suffixes are not checked.
    """
    p = Path(path)
    if not p.is_file():
        return None
    try:
        data = p.read_bytes()
        if p.suffix == ".npz":
            with np.load(p, allow_pickle=False) as f:
                for k in f.files:
                    f[k]
        elif p.suffix == ".json":
            json.loads(data)
        elif p.suffix == ".png":
            if not (data.startswith(b"\x89PNG\r\n\x1a\n")
                    and data[-12:-4] == b"\x00\x00\x00\x00IEND"):
                return "not a complete PNG"
        elif p.suffix == ".svg":
            import xml.etree.ElementTree as ET

            ET.fromstring(data)
        elif p.suffix == ".parquet":
            import pyarrow.parquet as pq

            pq.read_table(p)
        elif p.suffix == ".md":
            if not data.decode().endswith("\n"):
                return "truncated text"
    except Exception as exc:  # noqa: BLE001 - any failure to read means damaged
        return f"unreadable ({type(exc).__name__})"
    return None


def damaged_files(folder: str | Path, skip: tuple[str, ...] = ()) -> list[tuple[Path, str]]:
    """``(file, reason)`` for the files directly in ``folder`` that :func:`file_damage` rejects.

    Files matching a glob pattern of ``skip`` are not looked at.
    """
    d = Path(folder)
    if not d.is_dir():
        return []
    out = []
    for p in sorted(d.iterdir()):
        if p.name.startswith(".") or any(p.match(s) for s in skip):
            continue
        why = file_damage(p)
        if why is not None:
            out.append((p, why))
    return out
