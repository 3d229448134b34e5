"""The package's layers as the folders show them: no import circles, nothing runs back up.

Read from the source with :mod:`ast` (every ``import``, at module level, inside functions
and under ``TYPE_CHECKING``): a module that imports another only lazily still depends on it.
``from pkg import name`` counts as importing ``pkg.name`` when that is a module, else as
importing ``pkg`` (a name its ``__init__`` re-exports; package ``__init__`` files are left
out of the circle check, as re-exporting is their job).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import dualarm

ROOT = Path(dualarm.__file__).parent


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}
PACKAGES = {_module_name(p) for p in ROOT.rglob("__init__.py")}


def _imports(name: str) -> set[str]:
    """The dualarm modules that module ``name`` imports (anywhere in its source)."""
    tree = ast.parse(MODULES[name].read_text())
    package = name if name in PACKAGES else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                       for a in node.names]
        else:
            continue
        out.update(t for t in targets if t in MODULES and t != name)
    return out


GRAPH = {name: _imports(name) for name in MODULES}


def _cycle_from(start: str) -> list[str] | None:
    """A shortest import circle through ``start`` among non-package modules, or None."""
    frontier = [[start]]
    seen = {start}
    while frontier:
        nxt = []
        for path in frontier:
            for dep in sorted(GRAPH[path[-1]]):
                if dep in PACKAGES:
                    continue
                if dep == start:
                    return [*path, start]
                if dep not in seen:
                    seen.add(dep)
                    nxt.append([*path, dep])
        frontier = nxt
    return None


def test_the_graph_is_read() -> None:
    # the reader sees lazy, relative and from-package imports (a reader that saw none
    # would pass every test below)
    assert "dualarm.control.qp" in GRAPH["dualarm.control.tick"]
    assert "dualarm.render.grid_video" in GRAPH["dualarm.render.video"]
    assert "dualarm.interrupts" in GRAPH["dualarm.io"]
    assert len(MODULES) > 80


def test_no_import_circles() -> None:
    circles = {name: c for name in MODULES if name not in PACKAGES
               if (c := _cycle_from(name)) is not None}
    assert not circles, "\n".join(" -> ".join(c) for c in circles.values())


def _within(name: str, packages: tuple[str, ...]) -> bool:
    """``name`` is one of ``packages`` or inside one (``dualarm.controller`` is not inside
    ``dualarm.control``)."""
    return any(name == p or name.startswith(p + ".") for p in packages)


def _reaches(name: str, packages: tuple[str, ...]) -> set[str]:
    return {d for d in GRAPH[name] if _within(d, packages)}


#: (layer, what it must not import): the plant knows no controller or renderer; the
#: controller no renderer, experiment, study or viewer; the renderer no experiment or study.
RULES = [
    ("dualarm.robot", ("dualarm.control", "dualarm.render", "dualarm.experiments",
                       "dualarm.sweep", "dualarm.viewer", "dualarm.cli")),
    ("dualarm.control", ("dualarm.render", "dualarm.experiments", "dualarm.sweep",
                         "dualarm.viewer", "dualarm.cli")),
    ("dualarm.render", ("dualarm.experiments", "dualarm.sweep", "dualarm.viewer",
                        "dualarm.cli")),
] + [  # the task-space layer knows nothing of robots, rendering, experiments or studies
    (m, ("dualarm.robot", "dualarm.control", "dualarm.render", "dualarm.experiments",
         "dualarm.sweep", "dualarm.viewer", "dualarm.cli"))
    for m in ("dualarm.frames", "dualarm.rotations", "dualarm.feedback", "dualarm.laws",
              "dualarm.relative", "dualarm.controller", "dualarm.problem", "dualarm.sim",
              "dualarm.metrics", "dualarm.plants", "dualarm.config", "dualarm.ufuncs")
]


@pytest.mark.parametrize(("layer", "forbidden"), RULES, ids=[r[0] for r in RULES])
def test_layers_do_not_import_upward(layer: str, forbidden: tuple[str, ...]) -> None:
    assert _within(layer, tuple(MODULES)) or any(_within(m, (layer,)) for m in MODULES)
    bad = {name: sorted(_reaches(name, forbidden)) for name in MODULES
           if _within(name, (layer,))}
    bad = {k: v for k, v in bad.items() if v}
    assert not bad, bad


def test_the_core_imports_only_itself() -> None:
    # the compiled core: nothing of the package but its own modules and the error types
    bad = {name: sorted(d for d in deps if not _within(d, ("dualarm.core", "dualarm.errors")))
           for name, deps in GRAPH.items() if _within(name, ("dualarm.core",))}
    assert not {k: v for k, v in bad.items() if v}, bad


def test_no_private_names_across_modules() -> None:
    # "no module imports another's private names": from x import _y with x another module
    found = []
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("dualarm"):
                found += [f"{name}: from {node.module} import {a.name}" for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")]
    assert not found, "\n".join(found)
