"""Shared fixtures and helpers of the test suite.

Under pytest-xdist each worker process gets its own numba cache folder (set here, before
numba is imported): numba's cache index is not safe against two processes compiling
different signatures of one function at the same time (one entry can end up naming the
other's machine code: a worker crashed loading it, and again after a restart). A worker's
CLI children inherit the folder, so they share that worker's compiled kernels. The folder
is named after a digest of the package's sources: numba checks a cached kernel against its
own file only, so a kernel that inlines a function of another file (the tick inlines the
stream filter) would otherwise keep a stale copy after that file changed. A new folder
starts with the kernels of an installed (not editable) package (:func:`_seed_from_installed`).
"""

import hashlib
import importlib.util
import os
import shutil
from pathlib import Path


def _seed_from_installed(cache_dir: Path) -> None:
    """Start a new worker cache folder with the installed package's compiled kernels.

    When dualarm is installed from a copy (``pip install .``, as in CI), the kernels its
    commands compiled since the last install (in CI: the lane kernel and the paper, run just
    before the tests) are in the ``__pycache__`` folders beside it. numba's cache is a folder
    per source folder (``<folder name>_<sha1 of its path>``, numba's
    ``UserProvidedCacheLocator``) holding the same files, each checked against its own
    source's size and time stamp, so a copy is valid as is; a worker then loads those kernels
    instead of compiling them again. Not for an editable install: its in-tree caches may hold
    a kernel that inlined an older version of another file (the reason for the per-digest
    folders above).
    """
    import json
    from importlib import metadata

    spec = importlib.util.find_spec("dualarm")
    if spec is None or spec.origin is None:
        return
    try:  # an editable install says so (PEP 660), whatever its layout
        url = metadata.distribution("dualarm").read_text("direct_url.json") or "{}"
        if json.loads(url).get("dir_info", {}).get("editable"):
            return
    except (metadata.PackageNotFoundError, ValueError):
        return
    pkg = Path(os.path.abspath(spec.origin)).parent
    src = Path(__file__).resolve().parents[1] / "src"  # (a venv may live inside the clone)
    if src in pkg.resolve().parents:
        return
    for pyc in pkg.rglob("__pycache__"):
        kernels = [f for f in pyc.iterdir() if f.suffix in (".nbi", ".nbc")]
        if not kernels:
            continue
        folder = str(pyc.parent)
        dest = cache_dir / f"{os.path.basename(folder)}_{hashlib.sha1(folder.encode()).hexdigest()}"
        dest.mkdir(parents=True, exist_ok=True)
        for f in kernels:
            shutil.copy2(f, dest / f.name)


if os.environ.get("PYTEST_XDIST_WORKER") and "NUMBA_CACHE_DIR" not in os.environ:
    _src = Path(__file__).resolve().parents[1] / "src" / "dualarm"
    _digest = hashlib.sha256()
    for _f in sorted(_src.rglob("*.py")):
        _digest.update(_f.read_bytes())
    _dir = (Path(__file__).resolve().parents[1] / ".pytest_cache" / "numba"
            / _digest.hexdigest()[:12] / os.environ["PYTEST_XDIST_WORKER"])
    if not _dir.exists():
        _seed_from_installed(_dir)
    os.environ["NUMBA_CACHE_DIR"] = str(_dir)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from dualarm.rotations import quat_normalize  # noqa: E402


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_quat(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    shape = (4,) if n is None else (n, 4)
    return quat_normalize(rng.normal(size=shape))


#: The paper's pose scenario as a sweep's inline ``[base]`` (``duration`` filled in); the
#: law and relative sections state the defaults (symmetric law, feedback with kr = 1/s).
SWEEP_BASE = """
[base]
plant = "frames"
duration = {duration}
[base.initial]
p1 = [1.0, 0.0, -0.2]
p2 = [0.0, 0.2, 0.25]
q1 = [0.9, 0.261, 0.0, 0.348]
q2 = [0.9, -0.195, -0.389, 0.0]
[base.target]
p = [0.0, 0.0, 0.0]
q = [0.921, 0.275, 0.0, 0.275]
[base.law.translation]
kind = "symmetric"
[base.law.rotation]
kind = "symmetric"
[base.relative]
kind = "feedback"
kr = 1.0
"""

#: Random start, relative rotation, target (m) and relative gain of each task.
SWEEP_RANDOM = """
[random]
"initial.p1" = {uniform = [[0.7, -0.3, -0.5], [1.3, 0.3, 0.1]]}
"initial.q2" = {rotation = 1.0}
"target.p" = {uniform = [[-0.3, -0.3, -0.3], [0.3, 0.3, 0.3]]}
"relative.kr" = {choice = [0.5, 1.0, 2.0]}
"""

#: Only the target position (m) random.
SWEEP_RANDOM_TARGET = """
[random]
"target.p" = {uniform = [[-0.3, -0.3, -0.3], [0.3, 0.3, 0.3]]}
"""


def sweep_toml(*, tasks: int = 12, chunk_size: int = 4, seed: int = 1, duration: float = 2.0,
               dt: float = 1e-3, laws: str = '["symmetric", "barrier"]', name: str = "t",
               random: str = SWEEP_RANDOM) -> str:
    """A task-space sweep file over the pose scenario: ``tasks`` x ``laws``, ``dt`` (s) RK4.

    ``duration`` (s) is each run's horizon, ``chunk_size`` tasks go in one chunk file;
    ``random`` is the ``[random]`` table (:data:`SWEEP_RANDOM`, :data:`SWEEP_RANDOM_TARGET`).
    Shared by tests/test_sweep.py, tests/test_damaged.py and tests/test_interrupts.py.
    """
    return (f'name = "{name}"\nkind = "taskspace"\ntasks = {tasks}\nseed = {seed}\n'
            f"chunk_size = {chunk_size}\ndt = {dt}\n\n[grid]\nlaw = {laws}\n{random}"
            + SWEEP_BASE.format(duration=duration))


def run_cli(capsys: pytest.CaptureFixture[str], *args: str,
            joined: bool = False) -> tuple[int, str, str]:
    """``dualarm ARGS`` in this process: (exit code, stdout, stderr).

    ``joined``: stdout with its runs of whitespace as single spaces (rich wraps long lines).
    """
    from dualarm import cli

    code = 0
    try:
        cli.main(list(args))
    except SystemExit as e:
        code = int(e.code or 0)
    cap = capsys.readouterr()
    return code, " ".join(cap.out.split()) if joined else cap.out, cap.err


@pytest.fixture(scope="module")
def backend() -> str:
    """The offscreen OpenGL backend (EGL or OSMesa); the module's tests skip without one."""
    from dualarm.errors import RenderError
    from dualarm.render.offscreen import gl_backend

    try:
        return gl_backend()
    except RenderError as exc:
        pytest.skip(f"no offscreen OpenGL backend: {exc}")

