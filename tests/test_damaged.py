"""Damaged files in an ``--out`` (issue 9, item 2): detected, reported in one line, redone.

Three kinds of damage per file type: truncated to half, random bytes, and a whole valid
file of another kind (an npz of another variant or of ``dualarm simulate``, a Parquet chunk
of another sweep, JSON that is not a manifest). A resumed run never trusts a file it
cannot read completely; the result equals that of a clean run.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from dualarm.cli import main as cli_main
from dualarm.io import damaged_files, file_damage, write_json, write_npz
from tests.conftest import SWEEP_RANDOM_TARGET, run_cli, sweep_toml
from tests.interrupt_tools import assert_complete

ROOT = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(9)


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """:func:`tests.conftest.run_cli`, stdout's whitespace joined."""
    return run_cli(capsys, *args, joined=True)


def truncate(p: Path) -> None:
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def scramble(p: Path) -> None:
    p.write_bytes(RNG.integers(0, 256, size=max(64, p.stat().st_size), dtype=np.uint8)
                  .tobytes())


DAMAGE = {"truncated": truncate, "random": scramble}


# ----------------------------------------------------------------- the file checker


@pytest.mark.parametrize("suffix", [".npz", ".json", ".png", ".svg", ".md", ".parquet"])
@pytest.mark.parametrize("kind", ["truncated", "random"])
def test_file_damage_detects(tmp_path: Path, suffix: str, kind: str) -> None:
    p = tmp_path / f"f{suffix}"
    if suffix == ".npz":
        write_npz(p, {"a": RNG.normal(size=(200, 7)), "b": np.arange(5)})
    elif suffix == ".json":
        write_json(p, {"a": list(range(100)), "b": {"c": 1.5}})
    elif suffix == ".png":
        from dualarm import plots

        fig = plots.plt.figure()
        fig.gca().plot([0, 1], [1, 0])
        plots.save(fig, tmp_path / "f", formats=("png",))
    elif suffix == ".svg":
        from dualarm import plots

        fig = plots.plt.figure()
        fig.gca().plot([0, 1], [1, 0])
        plots.save(fig, tmp_path / "f", formats=("svg",))
    elif suffix == ".md":
        p.write_text("| a | b |\n|---|---|\n| 1 | 2 |\n")
    else:
        pa = pytest.importorskip("pyarrow")
        import pyarrow.parquet as pq

        pq.write_table(pa.table({"x": RNG.normal(size=1000)}), p)
    assert file_damage(p) is None
    DAMAGE[kind](p)
    assert file_damage(p) is not None
    assert [q for q, _ in damaged_files(tmp_path)] == [p]


# ----------------------------------------------------------------- robot --out

ROBOT = """name = "damage"
duration = 0.4
rate_hz = 250.0
variants = ["symmetric", "asymmetric"]
"""


@pytest.fixture(scope="module")
def robot_ref(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("robot")
    cfg = d / "robot.toml"
    cfg.write_text(ROBOT)
    out = d / "ref"
    try:
        cli_main(["robot", str(cfg), "--out", str(out)])
    except SystemExit as e:
        assert not e.code
    return cfg, out


def _robot_again(capsys: pytest.CaptureFixture[str], cfg: Path, out: Path) -> str:
    code, stdout, err = run(capsys, "robot", str(cfg), "--out", str(out))
    assert code == 0, err
    assert_complete(out)
    return stdout


@pytest.mark.parametrize("kind", ["truncated", "random", "other-variant", "other-kind"])
def test_robot_npz(capsys: pytest.CaptureFixture[str], robot_ref: tuple[Path, Path],
                   tmp_path: Path, kind: str) -> None:
    from dualarm.experiments import robot as rx

    cfg, ref = robot_ref
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    target = out / "asymmetric.npz"
    if kind in DAMAGE:
        DAMAGE[kind](target)
        expected = "asymmetric: asymmetric.npz is damaged or unreadable; running it again"
    elif kind == "other-variant":  # a whole, valid run of another variant
        shutil.copy(out / "symmetric.npz", target)
        expected = "asymmetric: asymmetric.npz holds a run of another configuration"
    else:  # a valid npz that is not a run (dualarm simulate's trajectory)
        write_npz(target, {"t": np.linspace(0, 1, 11), "p1": np.zeros((11, 3))})
        expected = "asymmetric: asymmetric.npz is damaged or unreadable; running it again"
    stdout = _robot_again(capsys, cfg, out)
    assert expected in stdout
    assert "ran 1, resumed 1" in stdout
    a, b = rx.load_run(target), rx.load_run(ref / "asymmetric.npz")
    assert a is not None and b is not None and a[1] == b[1]
    np.testing.assert_array_equal(a[0].q, b[0].q)


@pytest.mark.parametrize("name", ["metrics.json", "robot.png", "robot.svg"])
@pytest.mark.parametrize("kind", ["truncated", "random"])
def test_robot_metrics_and_figure(capsys: pytest.CaptureFixture[str],
                                  robot_ref: tuple[Path, Path], tmp_path: Path, name: str,
                                  kind: str) -> None:
    cfg, ref = robot_ref
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    DAMAGE[kind](out / name)
    stdout = _robot_again(capsys, cfg, out)
    assert f"{out / name}: damaged (" in stdout and "computed again" in stdout
    assert "ran 0, resumed 2" in stdout
    if name == "metrics.json":
        got, want = (json.loads((d / name).read_text()) for d in (out, ref))
        assert got["variants"] == want["variants"]


# ----------------------------------------------------------------- simulate --out


@pytest.mark.parametrize("name", ["trajectory.npz", "metrics.json", "figure.png"])
def test_simulate_outputs(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                          name: str) -> None:
    scenario = str(ROOT / "examples" / "one_d_barrier.toml")
    out = tmp_path / "sim"
    assert run(capsys, "simulate", scenario, "--out", str(out))[0] == 0
    want = (out / "metrics.json").read_text()
    truncate(out / name)
    code, stdout, err = run(capsys, "simulate", scenario, "--out", str(out))
    assert code == 0, err
    assert f"{out / name}: damaged (" in stdout
    assert_complete(out)
    assert (out / "metrics.json").read_text() == want


# ----------------------------------------------------------------- paper --out


def test_paper_outputs(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """Damaged metrics.json and table.md are reported and rewritten (``--no-figures``)."""
    out = tmp_path / "paper"
    out.mkdir()
    (out / "metrics.json").write_text('{"one_d": {"symmetric": ')  # truncated JSON
    (out / "table.md").write_bytes(b"| experiment | law")  # cut mid-line
    code, stdout, err = run(capsys, "paper", "--out", str(out), "--no-figures")
    assert code == 0, err
    assert f"{out / 'metrics.json'}: damaged (unreadable (JSONDecodeError))" in stdout
    assert f"{out / 'table.md'}: damaged (truncated text)" in stdout
    assert set(json.loads((out / "metrics.json").read_text())) == {
        "one_d", "damping", "planar", "pose"}
    assert_complete(out)


# ----------------------------------------------------------------- sweep --out

def sweep_file(name: str, seed: int) -> str:
    """A 6-task x 2-law sweep (3 chunks of 2 tasks, 1 s runs) with a random target."""
    return sweep_toml(name=name, seed=seed, tasks=6, chunk_size=2, dt=1e-3, duration=1.0,
                      random=SWEEP_RANDOM_TARGET)


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """A sweep file, its complete output, and the output of another sweep."""
    pytest.importorskip("pyarrow")
    d = tmp_path_factory.mktemp("sweep")
    path = d / "a.toml"
    path.write_text(sweep_file("a", 1))
    other = d / "b.toml"
    other.write_text(sweep_file("b", 2))
    for f, out in ((path, d / "a"), (other, d / "b")):
        try:
            cli_main(["sweep", str(f), "--out", str(out), "--no-figure"])
        except SystemExit as e:
            assert not e.code
    return path, d / "a", d / "b"


def _rows(out: Path) -> list[dict[str, object]]:
    import pyarrow.parquet as pq

    def nan_safe(v: object) -> object:  # NaN != NaN: compare NaN as a marker
        return "NaN" if isinstance(v, float) and v != v else v

    rows = pq.read_table(out / "results.parquet").to_pylist()
    return [{k: nan_safe(v) for k, v in r.items()} for r in rows]


@pytest.mark.parametrize("kind", ["truncated", "random", "other-sweep"])
def test_sweep_chunk(capsys: pytest.CaptureFixture[str], sweeps: tuple[Path, Path, Path],
                     tmp_path: Path, kind: str) -> None:
    path, ref, other = sweeps
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    chunk = out / "chunks" / "chunk-000001.parquet"
    if kind in DAMAGE:
        DAMAGE[kind](chunk)
        expected = "chunk 1: unreadable"
    else:
        shutil.copy(other / "chunks" / "chunk-000001.parquet", chunk)
        expected = "chunk 1: from another sweep; recomputed"
    code, stdout, err = run(capsys, "sweep", str(path), "--out", str(out), "--no-figure")
    assert code == 0, err
    assert expected in stdout and "computed 1 chunks, resumed 2" in stdout
    assert _rows(out) == _rows(ref)
    assert_complete(out)


@pytest.mark.parametrize("kind", ["truncated", "random", "other-kind"])
def test_sweep_manifest(capsys: pytest.CaptureFixture[str], sweeps: tuple[Path, Path, Path],
                        tmp_path: Path, kind: str) -> None:
    path, ref, _ = sweeps
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    manifest = out / "sweep.json"
    if kind in DAMAGE:
        DAMAGE[kind](manifest)
    else:
        manifest.write_text('{"runs": 12}\n')  # valid JSON, not a manifest
    code, stdout, err = run(capsys, "sweep", str(path), "--out", str(out), "--no-figure")
    assert code == 0, err
    assert "sweep.json: damaged (" in stdout and "rewritten" in stdout
    assert "computed 0 chunks, resumed 3" in stdout
    assert json.loads(manifest.read_text()) == json.loads((ref / "sweep.json").read_text())
    assert _rows(out) == _rows(ref)


def test_sweep_damaged_manifest_beside_other_chunks(
        capsys: pytest.CaptureFixture[str], sweeps: tuple[Path, Path, Path],
        tmp_path: Path) -> None:
    """With the manifest unreadable and another sweep's chunks present: refused, untouched."""
    path, _, other = sweeps
    out = tmp_path / "out"
    shutil.copytree(other, out)
    truncate(out / "sweep.json")
    before = {p: p.read_bytes() for p in (out / "chunks").iterdir()}
    code, _, err = run(capsys, "sweep", str(path), "--out", str(out), "--no-figure")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "sweep.json is damaged" in err and "chunk files of another sweep" in err
    assert {p: p.read_bytes() for p in (out / "chunks").iterdir()} == before


def test_sweep_results_and_summary(capsys: pytest.CaptureFixture[str],
                                   sweeps: tuple[Path, Path, Path], tmp_path: Path) -> None:
    path, ref, _ = sweeps
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    truncate(out / "results.parquet")
    scramble(out / "summary.json")
    code, stdout, err = run(capsys, "sweep", str(path), "--out", str(out), "--no-figure")
    assert code == 0, err
    assert f"{out / 'results.parquet'}: damaged" in stdout
    assert f"{out / 'summary.json'}: damaged" in stdout
    assert _rows(out) == _rows(ref)
    assert_complete(out)


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX")
def test_stale_temporaries_removed(capsys: pytest.CaptureFixture[str],
                                   robot_ref: tuple[Path, Path], tmp_path: Path) -> None:
    """A temporary file left by a SIGKILL during a write is removed by the next run."""
    cfg, ref = robot_ref
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    (out / ".asymmetric.npz.k3j2h1.tmp").write_bytes(b"PK\x03\x04 half a file")
    _robot_again(capsys, cfg, out)
    assert not list(out.glob(".*.tmp"))
