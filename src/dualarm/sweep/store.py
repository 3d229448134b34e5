"""Where a sweep lives on disk: a manifest, one Parquet file per chunk, the final table.

``OUT/sweep.json`` (the sweep's hash, size and format), ``OUT/chunks/chunk-NNNNNN.parquet``
(one per finished chunk, written atomically: temporary file, fsync, ``os.replace``; its schema
metadata holds the sweep hash and the chunk index), ``OUT/results.parquet`` (all rows, by
``run_id``),
``OUT/summary.json`` and figures. A chunk file is trusted only if it opens completely, carries
this sweep's hash and index, and has the expected number of rows; anything else is reported
and recomputed.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from dualarm.errors import ScenarioError
from dualarm.io import write_bytes

MANIFEST = "sweep.json"
"""Manifest file name."""


def chunk_path(out: Path, chunk: int) -> Path:
    """The Parquet file of chunk ``chunk``."""
    return out / "chunks" / f"chunk-{chunk:06d}.parquet"


def write_table(path: Path, table: Any, metadata: dict[str, str] | None = None) -> Path:
    """Write a ``pyarrow.Table`` to Parquet atomically, with extra schema metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if metadata:
        meta = dict(table.schema.metadata or {})
        meta.update({k.encode(): v.encode() for k, v in metadata.items()})
        table = table.replace_schema_metadata(meta)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    write_bytes(path, sink.getvalue().to_pybytes())
    return path


def read_chunk(path: Path, digest: str, chunk: int, n_rows: int) -> tuple[Any | None, str]:
    """The chunk's table if it is complete and this sweep's, else ``(None, reason)``."""
    import pyarrow.parquet as pq

    if not path.exists():
        return None, "missing"
    try:
        table = pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is recomputed
        return None, f"unreadable ({type(exc).__name__})"
    meta = table.schema.metadata or {}
    if meta.get(b"dualarm.sweep_hash", b"").decode() != digest:
        return None, "from another sweep"
    if meta.get(b"dualarm.chunk", b"").decode() != str(chunk):
        return None, "holds another chunk"
    if table.num_rows != n_rows:
        return None, f"has {table.num_rows} rows, expected {n_rows}"
    return table, "ok"


def _chunk_hashes(out: Path) -> set[str]:
    """The sweep hashes found in the metadata of the chunk files under ``out`` (readable ones)."""
    import pyarrow.parquet as pq

    found = set()
    for p in sorted((out / "chunks").glob("chunk-*.parquet")) if (out / "chunks").exists() else ():
        try:
            meta = pq.read_schema(p).metadata or {}
        except Exception:  # noqa: BLE001 - a damaged chunk is recomputed anyway
            continue
        found.add(meta.get(b"dualarm.sweep_hash", b"").decode())
    return found


def check_manifest(out: Path, digest: str, info: dict[str, Any], fresh: bool) -> str | None:
    """Create the manifest, or check that ``out`` holds this sweep.

    A manifest that cannot be read (truncated, corrupt, not a manifest) is rewritten if no
    chunk file under ``out`` belongs to another sweep (each chunk carries its sweep's hash,
    so none is trusted blindly); the reason is returned for the caller to report.

    ``info`` is stored beside the hash; its ``format`` (the sweep format,
    :data:`~dualarm.sweep.spec.FORMAT_VERSION`) tells a sweep another version of dualarm wrote
    from a changed sweep file in the error.

    Raises:
        ScenarioError: ``out`` holds another sweep (a changed sweep file, another sweep
            format, or a damaged manifest beside another sweep's chunks) and not ``fresh``.
    """
    path = out / MANIFEST
    note = None
    if path.exists() and not fresh:
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            old = f"unreadable ({type(exc).__name__})"
        if not (isinstance(old, dict) and isinstance(old.get("hash"), str)):
            why = old if isinstance(old, str) else "not a sweep manifest"
            if _chunk_hashes(out) - {digest}:
                raise ScenarioError(
                    f"{str(out)!r}: the manifest {MANIFEST} is damaged ({why}) and chunk "
                    "files of another sweep are present; use a new --out or pass --fresh "
                    "to discard them")
            note = f"{MANIFEST}: damaged ({why}); rewritten (every chunk is checked)"
        elif old["hash"] != digest:
            fmt, now = old.get("format"), info.get("format")
            if fmt != now and fmt is not None:
                why = f"written in sweep format {fmt}; this version of dualarm writes {now}"
            elif fmt != now:  # a manifest of a version before the format was recorded
                why = ("the sweep file or an option such as --tasks changed, or an earlier "
                       "version of dualarm wrote it")
            else:
                why = "the sweep file or an option such as --tasks changed"
            raise ScenarioError(
                f"{str(out)!r} holds a different sweep ({why}); use a new --out or pass "
                "--fresh to discard its results")
        else:
            return None
    if fresh:
        for p in (out / "chunks").glob("chunk-*.parquet") if (out / "chunks").exists() else ():
            p.unlink()
        for name in ("results.parquet", "summary.json"):
            (out / name).unlink(missing_ok=True)
    write_bytes(path, json.dumps({"hash": digest, **info}, indent=2).encode())
    return note
