"""The documentation cannot lie: its code runs, its commands exist, its reference is complete.

* every ```python block of the user guide (and of the home and math pages) runs, the blocks
  of a page in order in one namespace, in a fresh directory;
* every ``dualarm SUB ...`` line of a ```bash block names a real subcommand and only
  options that ``dualarm SUB --help`` lists, and every ``examples/...`` file it names exists;
* every public name (``__all__`` of :mod:`dualarm` and of each public subpackage) has a
  docstring and a row in the API reference, pointing into a module that a reference page
  documents (the strict site build then checks that each row's link resolves);
* every citation ``docs/math.md#anchor`` in the repository names a heading of the math page,
  and no file names a path outside the repository;
* the build's math hook turns the math page into MathML and refuses a formula it cannot read.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import inspect
import os
import re
import shlex
import subprocess
import sys
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.rglob("*.md"))
RUN_PAGES = sorted([*(DOCS / "guide").glob("*.md"), DOCS / "index.md", DOCS / "math.md"])
FENCE = re.compile(r"^```(\w+)[^\n]*\n(.*?)^```", re.S | re.M)
SRC = ROOT / "src"
#: every package of dualarm that declares public names (``__all__`` in its ``__init__``)
PUBLIC_PACKAGES = sorted(
    ".".join(p.relative_to(SRC).parts[:-1]) for p in (SRC / "dualarm").rglob("__init__.py")
    if re.search(r"^__all__\b", p.read_text(), flags=re.M))


def blocks(path: Path, lang: str) -> list[str]:
    return [code for kind, code in FENCE.findall(path.read_text()) if kind == lang]


def test_the_public_packages_are_found() -> None:
    assert {"dualarm", "dualarm.robot", "dualarm.control", "dualarm.render",
            "dualarm.control.tasks", "dualarm.control.limits"} <= set(PUBLIC_PACKAGES)


def test_the_guide_has_its_pages() -> None:
    names = {p.stem for p in (DOCS / "guide").glob("*.md")}
    assert {"install", "taskspace", "robot", "custom", "sweeps", "viewer-video", "reliability",
            "study", "benchmarks"} <= names
    assert (DOCS / "math.md").is_file() and (DOCS / "reference" / "index.md").is_file()
    assert sum(len(blocks(p, "python")) for p in RUN_PAGES) >= 10  # the extractor sees them


@pytest.mark.parametrize("page", [p for p in RUN_PAGES if blocks(p, "python")],
                         ids=lambda p: p.relative_to(DOCS).as_posix())
def test_python_blocks_run(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("DUALARM_ROOT", str(ROOT))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    # a real module, as a script has (dataclasses look their module up in sys.modules)
    module = types.ModuleType(f"docs_{page.stem.replace('-', '_')}")
    monkeypatch.setitem(sys.modules, module.__name__, module)
    for i, code in enumerate(blocks(page, "python")):
        try:
            exec(compile(code, f"{page.name}[block {i}]", "exec"), module.__dict__)
        except Exception as exc:  # name the block that failed
            raise AssertionError(f"{page.name}, python block {i} failed: {exc!r}") from exc


def _commands() -> list[tuple[str, list[str]]]:
    found = []
    for page in [*PAGES, ROOT / "README.md"]:
        for code in blocks(page, "bash"):
            for line in code.replace("\\\n", " ").splitlines():
                for part in re.split(r"&&|;|\|", line.split("#")[0]):
                    words = shlex.split(part.strip().removeprefix("$ "))
                    if words and words[0] == "dualarm":
                        found.append((page.name, words))
    return found


def _help(sub: str) -> str:
    got = subprocess.run([sys.executable, "-m", "dualarm.cli", sub, "--help"],
                         capture_output=True, text=True, env=dict(os.environ, COLUMNS="200"),
                         timeout=120)
    assert got.returncode == 0, f"`dualarm {sub}` is not a subcommand: {got.stderr[-400:]}"
    return got.stdout


def test_shell_commands_exist() -> None:
    commands = _commands()
    assert len(commands) >= 10
    helps: dict[str, str] = {}
    bad = []
    for page, words in commands:
        if len(words) < 2 or words[1].startswith("-"):
            continue
        sub = words[1]
        text = helps.setdefault(sub, _help(sub))
        for w in words[2:]:
            opt = w.split("=")[0]
            if opt.startswith("--") and not re.search(rf"(?<![\w-]){re.escape(opt)}(?![\w-])",
                                                      text):
                bad.append(f"{page}: `dualarm {sub}` has no option {opt}")
            if w.startswith("examples/") and not (ROOT / w).exists():
                bad.append(f"{page}: {w} does not exist")
    assert not bad, "\n".join(bad)


def _documented_modules() -> set[str]:
    mods = set()
    for page in (DOCS / "reference").glob("*.md"):
        mods |= set(re.findall(r"^::: ([\w.]+)", page.read_text(), flags=re.M))
    return mods


def _attribute_docstring(module: str, name: str) -> str | None:
    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin is not None
    body = ast.parse(Path(spec.origin).read_text()).body
    for node, after in zip(body, body[1:], strict=False):
        targets = (node.targets if isinstance(node, ast.Assign)
                   else [node.target] if isinstance(node, ast.AnnAssign) else [])
        if any(getattr(t, "id", None) == name for t in targets):
            if isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant):
                return str(after.value.value)
            return None
    return None


@pytest.mark.parametrize("package", PUBLIC_PACKAGES)
def test_public_names_have_docstrings_and_reference_rows(package: str) -> None:
    mod = importlib.import_module(package)
    assert mod.__doc__, f"{package} has no docstring"
    documented = _documented_modules()
    assert package in documented, f"no reference page documents {package}"
    problems = []
    for name in [n for n in mod.__all__ if not n.startswith("__")]:
        obj = getattr(mod, name)
        ident = next((i for n, i in _rows_of(package) if n == name), None)
        if ident is None:
            problems.append(f"{package}.{name}: no row in docs/reference/index.md")
            continue
        home, _, leaf = ident.rpartition(".")
        if inspect.ismodule(obj):
            home, leaf = ident, ""
        if home not in documented:
            problems.append(f"{package}.{name}: its module {home} is on no reference page")
        if leaf and leaf != name:
            problems.append(f"{package}.{name}: its row points to {ident}")
        callable_like = inspect.isclass(obj) or inspect.isroutine(obj) or hasattr(obj, "py_func")
        doc = (inspect.getdoc(obj) if callable_like or inspect.ismodule(obj)
               else _attribute_docstring(home, name))
        if not doc:
            problems.append(f"{package}.{name}: no docstring")
    assert not problems, "\n".join(problems)


def _rows_of(package: str) -> list[tuple[str, str]]:
    """The rows under the heading of ``package`` in the reference index."""
    text = (DOCS / "reference" / "index.md").read_text()
    part = text.split(f"## `{package}`\n", 1)
    assert len(part) == 2, f"the reference index has no section for {package}"
    section = part[1].split("\n## ", 1)[0]
    return re.findall(r"\[`(\w+)`\]\[([\w.]+)\]", section)


def _anchors(page: Path) -> set[str]:
    out = set()
    for line in page.read_text().splitlines():
        if line.startswith("#"):
            m = re.search(r"\{#([\w-]+)\}\s*$", line)
            if m:
                out.add(m.group(1))
            else:
                title = line.lstrip("#").strip().lower()
                out.add(re.sub(r"[^\w\s-]", "", title).strip().replace(" ", "-"))
    return out


def _tracked_text_files() -> list[Path]:
    got = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                         capture_output=True, text=True, check=True)
    files = [ROOT / f for f in got.stdout.split()]
    return [f for f in files if f.suffix in {".py", ".md", ".toml", ".yml", ".txt", ".cfg"}
            or f.name == "run"]


def test_math_citations_resolve_and_no_path_leaves_the_repository() -> None:
    anchors = _anchors(DOCS / "math.md")
    assert {"frames", "disturbance", "laws", "proof", "erratum-1", "erratum-2", "discrete",
            "jacobian"} <= anchors
    bad = []
    cited = 0
    outside = re.compile(r"/work/|\.\./shared|shared/design|shared/paper")
    for f in _tracked_text_files():
        if not f.is_file() or f == Path(__file__):
            continue
        text = f.read_text(errors="replace")
        for anchor in re.findall(r"docs/math\.md#([\w-]+)", text):
            cited += 1
            if anchor not in anchors:
                bad.append(f"{f.relative_to(ROOT)}: docs/math.md#{anchor} is not a heading")
        if re.search(r"(?<![/\w])MATH\.md", text):
            bad.append(f"{f.relative_to(ROOT)}: cites MATH.md, which is not in the repository")
        if outside.search(text):
            bad.append(f"{f.relative_to(ROOT)}: names a path outside the repository")
    assert cited >= 10 and not bad, "\n".join(bad)


def _hook():
    spec = importlib.util.spec_from_file_location("mathml_hook", DOCS / "hooks" / "mathml.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_math_page_becomes_mathml() -> None:
    pytest.importorskip("latex2mathml")
    hook = _hook()
    text, found = hook.render_math((DOCS / "math.md").read_text())
    assert len(found) >= 50  # the page's formulas, each made MathML
    assert all(m.startswith("<math") and "\\" not in m for m in found.values())
    outside_code = hook._CODE.sub("", text)
    assert "$$" not in outside_code
    html = hook.restore(f"<p>{next(iter(found))}</p>", found)
    assert html.startswith("<math")
    kept, none = hook.render_math("cost `$HOME` and\n```bash\necho $PATH $X\n```\n")
    assert not none and "$HOME" in kept


def test_math_hook_refuses_unreadable_formulas() -> None:
    pytest.importorskip("latex2mathml")
    with pytest.raises(ValueError, match="cannot convert"):
        _hook().render_math(r"$$ \frac{1}{ $$")


def test_sphinx_roles_become_optional_links() -> None:
    pytest.importorskip("griffe")
    spec = importlib.util.spec_from_file_location("roles", DOCS / "hooks" / "griffe_roles.py")
    assert spec is not None and spec.loader is not None
    roles = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(roles)

    class Obj:  # what the extension reads of a griffe object: a method of ControlTick
        module = types.SimpleNamespace(path="dualarm.control.tick")
        parent = types.SimpleNamespace(path="dualarm.control.tick.ControlTick", is_class=True)
        is_class = False

    got = roles.convert("see :class:`~dualarm.control.record.Record` and :func:`run_kinematic`"
                        ", :meth:`solve`", Obj())
    assert ('<autoref identifier="dualarm.control.record.Record" optional><code>Record</code>'
            in got)
    assert 'identifier="dualarm.control.tick.run_kinematic" optional' in got
    assert 'identifier="dualarm.control.tick.ControlTick.solve" optional' in got
    assert ":class:" not in got and ":func:" not in got and ":meth:" not in got


def test_every_module_is_on_a_reference_page() -> None:
    modules = {".".join(p.relative_to(SRC).with_suffix("").parts).removesuffix(".__init__")
               for p in (SRC / "dualarm").rglob("*.py")}
    missing = sorted(modules - _documented_modules() - {"dualarm.experiments"})
    assert not missing, f"modules on no page of docs/reference/: {missing}"
