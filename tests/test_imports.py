"""Every module of the package can be the first one a user imports (no circular imports).

``import dualarm.robot.qp`` on its own was an ``ImportError`` (before the QP moved to
``dualarm.control``: it imported ``robot.ik``, whose default ``IKConfig()`` imported
``robot.qp`` back while it was half initialised); a test that
imports the package first cannot see that. Here each module is imported first in a fresh
interpreter; one interpreter for all of them (the package's modules are dropped from
``sys.modules`` between imports, the third-party ones stay loaded: seconds, not minutes).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import dualarm

SCRIPT = r"""
import importlib, sys, traceback
failed = []
for name in sys.argv[1:]:
    for m in [m for m in sys.modules if m == "dualarm" or m.startswith("dualarm.")]:
        del sys.modules[m]
    try:
        importlib.import_module(name)
    except Exception as exc:  # noqa: BLE001 - report every module that fails
        failed.append(f"{name}: {type(exc).__name__}: {exc}")
print("\n".join(failed))
sys.exit(1 if failed else 0)
"""


def _modules() -> list[str]:
    root = Path(dualarm.__file__).parent
    names = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root.parent).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        names.append(".".join(parts))
    return names


def test_every_module_imports_first() -> None:
    names = _modules()
    assert "dualarm.control.qp" in names and "dualarm.sweep.engine" in names
    # the one that was broken goes first: before anything else has loaded the package
    names.remove("dualarm.control.qp")
    names.insert(0, "dualarm.control.qp")
    got = subprocess.run([sys.executable, "-c", SCRIPT, *names], capture_output=True,
                         text=True, timeout=600)
    assert got.returncode == 0, got.stdout + got.stderr[-2000:]
