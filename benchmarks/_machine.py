"""The machine a benchmark ran on: CPU model, vector width, cores (shared by the scripts).

Every script in ``benchmarks/`` prints :func:`line` near its start and puts :func:`machine`
(or, where the script's JSON had a string there already, :func:`line`'s text) under the
``machine`` key of its last JSON line. ``benchmarks/`` is on ``sys.path`` when a script in it
is run, so the scripts import this module by name (``import _machine``).
"""

from __future__ import annotations

import os
import platform
from typing import Any


def cpu_model() -> str:
    """The CPU model (``/proc/cpuinfo``'s ``model name``; else what ``platform`` knows)."""
    try:
        with open("/proc/cpuinfo") as f:
            for row in f:
                if row.startswith("model name"):
                    return row.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def vector_width() -> dict[str, Any]:
    """The host's widest SIMD extension as LLVM (numba's compiler) sees it.

    ``{"bits": 512 | 256 | 128 | None, "isa": "AVX-512" | "AVX2" | "AVX" | "SSE" | "unknown",
    "llvm_cpu": LLVM's name of the host CPU}``.
    """
    try:
        import llvmlite.binding as llvm

        feats = llvm.get_host_cpu_features()
        name = str(llvm.get_host_cpu_name())
    except Exception:  # noqa: BLE001 - a host llvmlite cannot describe
        return {"bits": None, "isa": "unknown", "llvm_cpu": "unknown"}
    for flag, isa, bits in (("avx512f", "AVX-512", 512), ("avx2", "AVX2", 256),
                            ("avx", "AVX", 256)):
        if feats.get(flag, False):
            return {"bits": bits, "isa": isa, "llvm_cpu": name}
    return {"bits": 128, "isa": "SSE", "llvm_cpu": name}


def vector_label(v: dict[str, Any] | None = None) -> str:
    """``"AVX2 (256 bit, znver2)"``: :func:`vector_width` as text."""
    v = vector_width() if v is None else v
    if v["bits"] is None:
        return "unknown vector width"
    return f"{v['isa']} ({v['bits']} bit, {v['llvm_cpu']})"


def machine() -> dict[str, Any]:
    """CPU model, vector width (text and bits), cores, Python."""
    v = vector_width()
    return {"cpu": cpu_model(), "vector": vector_label(v), "vector_bits": v["bits"],
            "cores": os.cpu_count(), "python": platform.python_version()}


def text(m: dict[str, Any] | None = None) -> str:
    """``"<CPU>, <vector>, <n> cores, Python <x.y.z>"``."""
    m = machine() if m is None else m
    return f"{m['cpu']}, {m['vector']}, {m['cores']} cores, Python {m['python']}"


def line(m: dict[str, Any] | None = None) -> str:
    """The line every benchmark prints: ``"machine: " + text()``."""
    return f"machine: {text(m)}"
