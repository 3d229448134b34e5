"""`dualarm sweep`: determinism, resumption after a kill, refusal of a changed sweep,
damaged chunks, Dask equals local, engine errors and bad sweep files."""

from __future__ import annotations

import math
import os
import re
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")
pytest.importorskip("distributed")

from dualarm.errors import ScenarioError  # noqa: E402
from dualarm.sweep import SweepError, compute_chunk, load_sweep, run_sweep  # noqa: E402
from dualarm.sweep.store import chunk_path  # noqa: E402
from tests.conftest import run_cli  # noqa: E402
from tests.conftest import sweep_toml as sweep_text  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def same(a: pa.Table, b: pa.Table) -> bool:
    """``a.equals(b)``, but NaN equals NaN (bitwise comparison of the float columns).

    ``pyarrow.Table.equals`` compares floats with NaN != NaN, so a table with a NaN (a
    settling time that never happened) is not equal to itself.
    """
    def bits(t: pa.Table) -> pa.Table:
        return pa.table({n: (c.combine_chunks().view(pa.int64())
                             if pa.types.is_float64(c.type) else c)
                         for n, c in zip(t.column_names, t.columns, strict=True)})

    return bool(a.schema.equals(b.schema) and bits(a).equals(bits(b)))


def table_of(out: Path) -> pa.Table:
    return pq.read_table(out / "results.parquet").replace_schema_metadata(None)


def main(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """:func:`tests.conftest.run_cli`, stdout's whitespace joined (rich wraps long lines)."""
    return run_cli(capsys, *args, joined=True)


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("dualarm: error: "), err
    return lines[0]


def check_chunks(out: Path) -> list[Path]:
    """Every chunk file opens completely; no temporary file is left."""
    files = sorted((out / "chunks").iterdir())
    assert not [p for p in files if p.name.endswith(".tmp")], files
    for p in files:
        pq.read_table(p)
    return files


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, pa.Table]:
    """A 12-task x 2-law sweep file (3 chunks) and its table (one local run)."""
    d = tmp_path_factory.mktemp("small")
    path = write(d / "small.toml", sweep_text())
    spec, base = load_sweep(path)
    res = run_sweep(spec, base, d / "ref")
    return path, res.table


# ------------------------------------------------------------------ determinism


def test_table_shape(small: tuple[Path, pa.Table]) -> None:
    _, table = small
    assert table.num_rows == 24
    assert table.column("run_id").to_pylist() == list(range(24))
    assert table.column("task_id").to_pylist() == [i // 2 for i in range(24)]
    assert table.column("law").to_pylist() == ["symmetric", "barrier"] * 12
    for col in ("initial.p1[2]", "initial.q2[3]", "target.p[0]", "relative.kr", "c_p0",
                "position_iae", "orientation_iae", "alpha_p_min", "diverged"):
        assert col in table.column_names, col
    assert not any(table.column("diverged").to_pylist())
    # both laws of a task share its samples
    p1 = table.column("initial.p1[0]").to_pylist()
    assert p1[0::2] == p1[1::2] and len(set(p1[0::2])) == 12


def test_files_get_the_usual_mode(small: tuple[Path, pa.Table]) -> None:
    path, _ = small
    umask = os.umask(0)
    os.umask(umask)
    out = path.parent / "ref"
    for p in [out / "results.parquet", out / "sweep.json", *(out / "chunks").iterdir()]:
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask, p


def test_deterministic_and_fresh(small: tuple[Path, pa.Table], tmp_path: Path) -> None:
    path, ref = small
    spec, base = load_sweep(path)
    again = run_sweep(spec, base, tmp_path / "a")
    assert same(again.table, ref) and same(table_of(tmp_path / "a"), ref)
    assert sorted(again.computed) == [0, 1, 2] and again.resumed == []
    fresh = run_sweep(spec, base, tmp_path / "a", fresh=True)
    assert fresh.computed and not fresh.resumed and same(fresh.table, ref)
    resumed = run_sweep(spec, base, tmp_path / "a")
    assert resumed.computed == [] and resumed.resumed == [0, 1, 2]
    assert same(resumed.table, ref)


def test_chunks_are_independent(small: tuple[Path, pa.Table], tmp_path: Path) -> None:
    path, ref = small
    spec, base = load_sweep(path)
    # one chunk on its own is the same rows as in the whole sweep
    alone = compute_chunk(spec.model_dump_json(), base, 1)
    assert same(alone, ref.slice(8, 8))
    # more tasks append chunks; the full chunks already there do not change
    more = write(tmp_path / "more.toml", sweep_text(tasks=18))
    spec2, base2 = load_sweep(more)
    big = run_sweep(spec2, base2, tmp_path / "more").table
    assert big.num_rows == 36
    assert same(big.slice(0, 24), ref)
    # the seed does matter
    other = write(tmp_path / "seed.toml", sweep_text(seed=2))
    spec3, base3 = load_sweep(other)
    t3 = run_sweep(spec3, base3, tmp_path / "seed").table
    assert t3.column("initial.p1[0]").to_pylist() != ref.column("initial.p1[0]").to_pylist()


# ------------------------------------------------------------------ resumption after a kill

#: 20 chunks of 4 tasks x 2 laws x 10,000 steps (~0.15 s a chunk).
KILL = dict(tasks=80, chunk_size=4, duration=5.0, dt=5e-4, seed=3)


@pytest.fixture(scope="module")
def kill_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, pa.Table]:
    d = tmp_path_factory.mktemp("kill")
    path = write(d / "kill.toml", sweep_text(**KILL))  # type: ignore[arg-type]
    spec, base = load_sweep(path)
    assert spec.n_chunks == 20
    return path, run_sweep(spec, base, d / "ref").table


def _cmd(path: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "dualarm.cli", "sweep", str(path), "--out", str(out),
            "--no-figure"]


def _start_and_signal(path: Path, out: Path, sig: int) -> subprocess.Popen[str]:
    proc = subprocess.Popen(_cmd(path, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    chunks = out / "chunks"
    deadline = time.monotonic() + 60
    while not (chunks.exists() and any(chunks.glob("chunk-*.parquet"))):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no chunk file within 60 s"
        time.sleep(0.005)
    assert proc.poll() is None, "the sweep finished before it could be interrupted"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    proc.stderr_text = err  # type: ignore[attr-defined]
    return proc


def _resume(path: Path, out: Path, ref: pa.Table) -> None:
    done = subprocess.run(_cmd(path, out), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    text = " ".join(done.stdout.split())  # rich wraps long lines
    found = re.search(r"computed (\d+) chunks, resumed (\d+),", text)
    assert found, text
    computed, resumed = int(found[1]), int(found[2])
    assert resumed > 0 and computed < 20 and computed + resumed == 20, text
    assert same(table_of(out), ref)
    assert len(check_chunks(out)) == 20


def test_resume_after_sigkill(kill_sweep: tuple[Path, pa.Table], tmp_path: Path) -> None:
    path, ref = kill_sweep
    out = tmp_path / "out"
    proc = _start_and_signal(path, out, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "results.parquet").exists()
    for p in (out / "chunks").glob("chunk-*.parquet"):  # a kill leaves no partial chunk file
        pq.read_table(p)
    _resume(path, out, ref)


def test_resume_after_sigint(kill_sweep: tuple[Path, pa.Table], tmp_path: Path) -> None:
    path, ref = kill_sweep
    out = tmp_path / "out"
    proc = _start_and_signal(path, out, signal.SIGINT)
    # Ctrl-C: one line, exit code 130, and nothing on disk corrupted
    assert proc.returncode == 130, proc.stderr_text  # type: ignore[attr-defined]
    assert proc.stderr_text.strip().splitlines()[-1] == "dualarm: interrupted"  # type: ignore[attr-defined]
    assert not (out / "results.parquet").exists()
    assert 0 < len(check_chunks(out)) < 20, proc.returncode
    _resume(path, out, ref)


def test_sigterm_exits_143_and_resumes(kill_sweep: tuple[Path, pa.Table],
                                       tmp_path: Path) -> None:
    path, ref = kill_sweep
    out = tmp_path / "out"
    proc = _start_and_signal(path, out, signal.SIGTERM)
    assert proc.returncode == 143, proc.stderr_text  # type: ignore[attr-defined]
    assert proc.stderr_text.strip().splitlines()[-1] == "dualarm: terminated"  # type: ignore[attr-defined]
    assert not list((out / "chunks").glob("*.tmp"))
    _resume(path, out, ref)


# ------------------------------------------------------------------ changed sweep, damage


def test_changed_sweep_refused_then_fresh(capsys: pytest.CaptureFixture[str],
                                          tmp_path: Path) -> None:
    path = write(tmp_path / "s.toml", sweep_text(tasks=4))
    out = str(tmp_path / "out")
    assert main(capsys, "sweep", str(path), "--out", out, "--no-figure")[0] == 0
    # the name is not part of the sweep's identity
    write(path, sweep_text(tasks=4, name="renamed"))
    code, stdout, _ = main(capsys, "sweep", str(path), "--out", out, "--no-figure")
    assert code == 0 and "resumed 1" in stdout
    write(path, sweep_text(tasks=4, seed=9))
    code, _, err = main(capsys, "sweep", str(path), "--out", out, "--no-figure")
    assert code == 2
    assert "--fresh" in one_line(err) and "different sweep" in err
    code, stdout, err = main(capsys, "sweep", str(path), "--out", out, "--no-figure", "--fresh")
    assert code == 0, err
    assert "computed 1 chunks, resumed 0" in stdout
    spec, base = load_sweep(path)
    assert same(table_of(tmp_path / "out"), run_sweep(spec, base, tmp_path / "new").table)


def test_damaged_chunks_recomputed(small: tuple[Path, pa.Table],
                                   capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path, ref = small
    out = tmp_path / "out"
    assert main(capsys, "sweep", str(path), "--out", str(out), "--no-figure")[0] == 0
    c0, c1, c2 = (chunk_path(out, c) for c in range(3))
    data = c1.read_bytes()
    c1.write_bytes(data[: len(data) // 2])  # truncated
    c0.write_bytes(c2.read_bytes())  # a whole, valid file of another chunk
    (out / "results.parquet").unlink()
    code, stdout, err = main(capsys, "sweep", str(path), "--out", str(out), "--no-figure")
    assert code == 0, err
    assert "chunk 0: holds another chunk; recomputed" in stdout
    assert "chunk 1: unreadable" in stdout and "; recomputed" in stdout
    assert "computed 2 chunks, resumed 1" in stdout
    assert same(table_of(out), ref)
    c2.write_bytes(b"not a parquet file at all")  # garbage
    spec, base = load_sweep(path)
    res = run_sweep(spec, base, out)
    assert res.damaged == [(2, "unreadable (ArrowInvalid)")]
    assert res.computed == [2] and res.resumed == [0, 1]
    assert same(res.table, ref) and same(table_of(out), ref)
    check_chunks(out)


# ------------------------------------------------------------------ engines


def test_dask_equals_local(small: tuple[Path, pa.Table], tmp_path: Path) -> None:
    path, ref = small
    spec, base = load_sweep(path)
    t0 = time.perf_counter()
    res = run_sweep(spec, base, tmp_path / "dask", workers=2)
    print(f"dask sweep with 2 workers: {time.perf_counter() - t0:.1f} s")
    assert res.dashboard
    assert sorted(res.computed) == [0, 1, 2]
    assert same(res.table, ref.sort_by("run_id"))
    assert same(table_of(tmp_path / "dask"), ref)


def test_local_cluster_housekeeping(monkeypatch: pytest.MonkeyPatch) -> None:
    """The engine's cluster runs with its quieter housekeeping (scheduler, nanny, worker);
    a setting the user made wins: one changed by dask.config.set, and one a Dask file or
    DASK_ variable names even at its current value."""
    import dask.config
    from dask.utils import parse_timedelta
    from distributed import Client

    from dualarm.sweep.engine import HOUSEKEEPING, housekeeping, local_cluster

    tick = "distributed.admin.tick.interval"
    mem = "distributed.worker.memory.monitor-interval"
    profile = "distributed.worker.profile.enabled"
    monitor = "distributed.admin.system-monitor.interval"
    defaults = dask.config.merge(*dask.config.defaults)
    mem_now = dask.config.get(mem)
    # this machine's own Dask files are left out: the user's files name only `mem`
    monkeypatch.setattr(dask.config, "collect", lambda *a, **k: {
        "distributed": {"worker": {"memory": {"monitor-interval": mem_now}}}})
    at_default = {k: dask.config.get(k, config=defaults) for k in (profile, monitor)}
    before = dask.config.get(profile)
    with dask.config.set({tick: "30ms", **at_default}):
        ours = housekeeping()
        assert ours == {profile: False, monitor: "2s"}
        cluster = local_cluster(1)
    try:
        assert dask.config.get(profile) == before  # this process's own setting is untouched
        scheduler = {k: pc.callback_time for k, pc in cluster.scheduler.periodic_callbacks.items()}
        (nanny,) = cluster.workers.values()
        nanny_pcs = {k: pc.callback_time for k, pc in nanny.periodic_callbacks.items()}
        with Client(cluster) as client:
            got = client.run(lambda: {k: dask.config.get(k) for k in HOUSEKEEPING})
            callbacks = client.run(lambda dask_worker: sorted(dask_worker.periodic_callbacks))
    finally:
        cluster.close()
    assert list(got.values()) == [{profile: False, monitor: "2s", tick: "30ms", mem: mem_now}]
    assert scheduler["tick"] == 30 and scheduler["monitor"] == 2000
    if "memory_monitor" in nanny_pcs:  # absent when the machine's config ends no worker
        assert nanny_pcs["memory_monitor"] == parse_timedelta(mem_now) * 1000
    (names,) = callbacks.values()
    assert "heartbeat" in names and "profile" not in names, names


def test_unreachable_scheduler(small: tuple[Path, pa.Table], tmp_path: Path) -> None:
    path, _ = small
    t0 = time.perf_counter()
    done = subprocess.run(_cmd(path, tmp_path / "out") + ["--scheduler", "tcp://127.0.0.1:9"],
                          capture_output=True, text=True, timeout=60)
    seconds = time.perf_counter() - t0
    assert done.returncode == 2, done.stderr
    line = one_line(done.stderr)
    assert "tcp://127.0.0.1:9" in line and "scheduler" in line
    # the 5 s connect timeout plus interpreter start and imports (several seconds on a
    # loaded machine or beside another pytest-xdist worker); a hang, or Dask's own 30 s
    # connect timeout, would exceed this
    assert seconds < 20, seconds


def test_engine_options(small: tuple[Path, pa.Table], capsys: pytest.CaptureFixture[str],
                        tmp_path: Path) -> None:
    path, _ = small
    out = str(tmp_path / "out")
    code, _, err = main(capsys, "sweep", str(path), "--out", out, "--workers", "0")
    assert code == 2 and "workers must be an integer >= 1" in one_line(err)
    code, _, err = main(capsys, "sweep", str(path), "--out", out, "--workers", "2",
                        "--scheduler", "tcp://127.0.0.1:9")
    assert code == 2 and "not both" in one_line(err)
    spec, base = load_sweep(path)
    with pytest.raises(SweepError, match="workers"):
        run_sweep(spec, base, tmp_path / "api", workers=0)


# ------------------------------------------------------------------ bad sweep files


def _bad(capsys: pytest.CaptureFixture[str], tmp_path: Path, text: str,
         *extra: str) -> str:
    path = write(tmp_path / "bad.toml", text)
    t0 = time.perf_counter()
    code, _, err = main(capsys, "sweep", str(path), "--out", str(tmp_path / "out"), *extra)
    assert code == 2, err
    assert time.perf_counter() - t0 < 5, "a bad sweep file must fail before any work"
    return one_line(err)


def test_unknown_sweep_key(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    text = sweep_text().replace("chunk_size", "chunksize")
    line = _bad(capsys, tmp_path, text)
    assert "'chunksize'" in line and "did you mean 'chunk_size'" in line


def test_bad_distribution(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rnd = '\n[random]\n"relative.kr" = {uniform = [0.5, 2.0], choice = [1.0, 2.0]}\n'
    line = _bad(capsys, tmp_path, sweep_text(random=rnd))
    assert "random.relative.kr" in line and "exactly one of" in line
    assert "'uniform', 'choice'" in line
    rnd = '\n[random]\n"relative.kr" = {uniform = [2.0, 0.5]}\n'
    assert "lo <= hi" in _bad(capsys, tmp_path, sweep_text(random=rnd))


@pytest.mark.parametrize("workers", [None, "2"])
def test_random_key_not_in_schema(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                  workers: str | None) -> None:
    rnd = '\n[random]\n"initial.p3" = {uniform = [[0, 0, 0], [1, 1, 1]]}\n'
    extra = ("--workers", workers) if workers else ()
    line = _bad(capsys, tmp_path, sweep_text(random=rnd), *extra)
    assert "'initial.p3'" in line and "p1, p2, q1, q2" in line
    # it failed before the manifest: the corrected file is not refused as a different sweep
    assert not (tmp_path / "out" / "sweep.json").exists()


def test_bad_grid_value(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    line = _bad(capsys, tmp_path, sweep_text(laws='["symmetric", "nonsense"]'))
    assert "nonsense" in line and "law" in line


def test_taskspace_kind_with_robot_base(capsys: pytest.CaptureFixture[str],
                                        tmp_path: Path) -> None:
    robot = ROOT / "examples" / "robot_mating.toml"
    text = f'name = "r"\nkind = "taskspace"\ntasks = 2\nbase_file = "{robot}"\n'
    line = _bad(capsys, tmp_path, text)
    assert 'kind = "robot"' in line


def test_api_errors(tmp_path: Path) -> None:
    from dualarm.sweep import parse_sweep

    with pytest.raises(ScenarioError, match="exactly one of"):
        parse_sweep({"tasks": 2})
    with pytest.raises(ScenarioError, match="both"):
        parse_sweep({"base_file": "x.toml", "grid": {"law": ["barrier"]},
                     "random": {"law": {"choice": ["symmetric"]}}})


def test_refused_runs_recorded_and_the_others_batched(tmp_path: Path) -> None:
    """A chunk in which RK4 refuses some runs (gamma too large for dt) records the refusal in
    those rows and gives the other runs the metrics they have in a chunk without them."""
    def table(laws: str, name: str) -> list[dict[str, object]]:
        f = tmp_path / f"{name}.toml"
        f.write_text(sweep_text(tasks=6, chunk_size=6, duration=0.5, laws=laws, name=name))
        spec, base = load_sweep(f)
        return run_sweep(spec, base, tmp_path / name).table.to_pylist()

    bad = '["symmetric", {kind = "barrier", gamma = 1e7, name = "stiff"}]'
    mixed = table(bad, "mixed")
    good = table('["symmetric"]', "good")
    stiff = [r for r in mixed if r["law"] == "stiff"]
    assert len(stiff) == 6 and all("too large for RK4" in r["error"] for r in stiff)
    assert all(r["position_iae"] != r["position_iae"] for r in stiff)
    sym = [r for r in mixed if r["law"] == "symmetric"]
    assert [r["position_iae"] for r in sym] == [r["position_iae"] for r in good]
    assert all(r["error"] == "" for r in sym)


def test_uniform_draws_are_numpys() -> None:
    """The sampler's cheap uniform path draws exactly what ``Generator.uniform`` draws (so
    a sweep's table does not depend on which path ran), and hands odd bounds to numpy."""
    import numpy as np

    from dualarm.sweep.sample import draw
    from dualarm.sweep.spec import Distribution

    cases = [Distribution(uniform=[[0.7, -0.3, -0.5], [1.3, 0.3, 0.1]]),
             Distribution(uniform=[0.25, 4]), Distribution(uniform=[-2, -1]),
             Distribution(uniform=[[-1e10, 3], [1e10, 3.4000001]])]
    for seed in range(20):
        ours, ref = np.random.default_rng([seed, 1]), np.random.default_rng([seed, 1])
        for k in range(200):
            lo, hi = cases[k % len(cases)].uniform  # type: ignore[misc]
            v = ref.uniform(np.asarray(lo, float), np.asarray(hi, float))
            want = v.tolist() if isinstance(lo, list) else float(v)
            assert draw(ours, cases[k % len(cases)], None) == want
    from pydantic import ValidationError

    from dualarm.sweep.sample import _uniform

    for lo, hi in ((0.0, math.inf), (-1e308, 1e308), ([0.0, -1e308], [1.0, 1e308])):
        assert _uniform(np.random.default_rng(0), lo, hi) is None  # left to numpy's checks
        with pytest.raises(ValidationError, match="finite range"):  # refused in the file
            Distribution(uniform=[lo, hi])


def test_drawer_draws_what_draw_draws() -> None:
    """The chunk's per-key drawers (checks done once) give draw's numbers for every kind of
    distribution, and the rotation's axis is normalised with numpy's own norm."""
    import numpy as np

    from dualarm.sweep.sample import draw, drawer, random_rotation
    from dualarm.sweep.spec import Distribution

    cases = [(Distribution(uniform=[[0.7, -0.3, -0.5], [1.3, 0.3, 0.1]]), None),
             (Distribution(uniform=[0.25, 4]), None),
             (Distribution(rotation=1.0), None),
             (Distribution(rotation=0.3), [0.0, 2.0, 0.0, 0.0]),  # a base scaled by 2
             (Distribution(choice=[0.5, {"kind": "barrier"}, 2.0]), None),
             (Distribution(normal=[[0.0, 1.0], [0.1, 0.2]]), None)]
    for seed in range(5):
        ours, ref = np.random.default_rng([seed, 3]), np.random.default_rng([seed, 3])
        fs = [drawer(d, b) for d, b in cases]
        for k in range(300):
            d, b = cases[k % len(cases)]
            assert fs[k % len(cases)](ours) == draw(ref, d, b)
    def numpy_rotation(rng: np.random.Generator, m: float) -> list[float]:
        """random_rotation as written before (numpy's norm and array arithmetic)."""
        u = float(rng.random()) * (m - math.sin(m))
        t = min(m, (6.0 * u) ** (1.0 / 3.0))
        for _ in range(50):
            f, dd = t - math.sin(t) - u, 1.0 - math.cos(t)
            if dd <= 1e-300:
                break
            step = f / dd
            t = min(max(t - step, 0.0), m)
            if abs(step) < 1e-15:
                break
        axis = rng.normal(size=3)
        axis /= max(float(np.linalg.norm(axis)), 1e-300)
        s = math.sin(t / 2.0)
        return [math.cos(t / 2.0), float(axis[0] * s), float(axis[1] * s), float(axis[2] * s)]

    rng, ref = np.random.default_rng(11), np.random.default_rng(11)
    for m in (1e-3, 0.5, 1.0, math.pi) * 200:
        assert random_rotation(rng, m) == numpy_rotation(ref, m)


def test_cli_says_why_there_is_no_summary_table(tmp_path, capsys):
    """A sweep whose law grid has no 'symmetric' gets no table, and the console says why
    (it printed nothing and wrote an empty summary)."""
    path = tmp_path / "s.toml"
    path.write_text(sweep_text(tasks=2, chunk_size=2, laws='["asymmetric", "barrier"]'))
    code, out, _ = run_cli(capsys, "sweep", str(path), "--out", str(tmp_path / "o"),
                           "--no-figure", joined=True)
    assert code == 0
    assert ("no summary table: it compares each law with 'symmetric' on the same tasks, and "
            "its 'law' grid has no 'symmetric' entry") in out
