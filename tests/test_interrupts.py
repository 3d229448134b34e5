"""Ctrl-C and SIGTERM at several points of every command (issue 9, item 1).

Each case runs the real CLI in a subprocess, waits for a point (a time, a line it printed, a
file it wrote), signals it and checks: one line on stderr (``dualarm: interrupted`` / ``...
terminated``), exit 130 / 143, no traceback, an exit within ``EXIT_S`` s, no process left
behind (figure pool, Dask workers, ffmpeg), and an output folder that holds only complete
files (or none at all if nothing was written yet). SIGINT goes to the process group, as
Ctrl-C does; SIGTERM to the process alone, as ``kill PID`` does, so the command itself must
end its workers.
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import pytest

from tests.conftest import SWEEP_RANDOM_TARGET, sweep_toml
from tests.interrupt_tools import (
    Point,
    after,
    assert_complete,
    assert_one_line,
    cli,
    exists,
    printed,
    signal_cli,
)

INT, TERM = signal.SIGINT, signal.SIGTERM
pytestmark = [pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals"),
              # one pytest-xdist worker runs all of them, one at a time (--dist loadgroup)
              pytest.mark.xdist_group("signals")]

#: A task-space scenario whose RK4 integration takes seconds (4 million steps).
LONG_SCENARIO = Path(__file__).resolve().parents[1] / "examples" / "pose_barrier.toml"

#: A short robot experiment: three variants of 2 s at 250 Hz.
ROBOT = """name = "interrupt"
duration = 2.0
rate_hz = 250.0
variants = ["symmetric", "asymmetric", "barrier"]
"""


def _check(args: list[str], out: Path, point: Point, sig: int) -> None:
    res = signal_cli(args, point, sig, group=sig == INT)
    assert_one_line(res, sig)
    assert_complete(out)
    print(f"signal at {res.at_s:.2f} s, exit after {res.exit_s:.2f} s, {res.children} children")


@pytest.fixture
def long_scenario(tmp_path: Path) -> Path:
    text = LONG_SCENARIO.read_text().replace("duration = 10.0", "duration = 400.0")
    path = tmp_path / "long.toml"
    path.write_text(text + "\n[integrator]\ndt = 1e-4\noutput_dt = 0.1\n")
    return path


# --------------------------------------------------------------------------- paper

PAPER_POINTS = {
    "compile-integrate": lambda out: after(1.0),
    "figure-pool": lambda out: exists(out / "metrics.json"),
    "figures-written": lambda out: exists(out, "fig_*.png"),
}


@pytest.mark.parametrize(("where", "sig"), [("compile-integrate", INT), ("figure-pool", INT),
                                            ("figures-written", INT), ("figure-pool", TERM),
                                            ("figures-written", TERM)])
def test_paper(tmp_path: Path, where: str, sig: int) -> None:
    out = tmp_path / "paper"
    _check(cli("paper", "--out", str(out)), out, PAPER_POINTS[where](out), sig)


# --------------------------------------------------------------------------- simulate

@pytest.mark.parametrize(("when", "sig"), [(0.8, INT), (2.5, INT), (2.5, TERM)])
def test_simulate_integrating(tmp_path: Path, long_scenario: Path, when: float,
                              sig: int) -> None:
    out = tmp_path / "sim"
    _check(cli("simulate", str(long_scenario), "--out", str(out)), out, after(when), sig)
    assert not out.exists()  # nothing was written: no empty folder either


@pytest.mark.parametrize("sig", [INT, TERM])
def test_simulate_writing(tmp_path: Path, long_scenario: Path, sig: int) -> None:
    out = tmp_path / "sim"
    _check(cli("simulate", str(long_scenario), "--out", str(out)), out,
           exists(out / "trajectory.npz"), sig)


# --------------------------------------------------------------------------- robot

@pytest.fixture
def robot_toml(tmp_path: Path) -> Path:
    path = tmp_path / "robot.toml"
    path.write_text(ROBOT)
    return path


@pytest.mark.parametrize(("where", "sig"), [("start", INT), ("runs", INT), ("runs", TERM),
                                            ("figure", INT), ("figure", TERM)])
def test_robot(tmp_path: Path, robot_toml: Path, where: str, sig: int) -> None:
    out = tmp_path / "robot"
    point = {"start": after(1.0), "runs": printed("symmetric:"),
             "figure": exists(out / "metrics.json")}[where]
    _check(cli("robot", str(robot_toml), "--out", str(out)), out, point, sig)


@pytest.mark.parametrize("sig", [INT, TERM])
def test_robot_video(tmp_path: Path, robot_toml: Path, sig: int) -> None:
    from dualarm.errors import RenderError
    from dualarm.render.offscreen import gl_backend

    try:
        gl_backend()
    except RenderError as exc:
        pytest.skip(f"no offscreen OpenGL: {exc}")
    out = tmp_path / "robot"
    video = out / "video" / "demo.mp4"
    # the video is written to a temporary file beside it while frames are rendered
    _check(cli("robot", str(robot_toml), "--out", str(out), "--video", str(video)), out,
           exists(video.parent, ".demo.mp4.*"), sig)
    assert not video.exists()


# --------------------------------------------------------------------------- sweep

#: 40 tasks x 2 laws, 20 chunks of 2 tasks, 5 s runs at dt = 0.5 ms (the target random).
SWEEP = sweep_toml(name="interrupt", tasks=40, seed=3, chunk_size=2, dt=5e-4, duration=5.0,
                   random=SWEEP_RANDOM_TARGET)


@pytest.mark.parametrize(("workers", "sig"), [(None, INT), (2, INT), (2, TERM)])
def test_sweep(tmp_path: Path, workers: int | None, sig: int) -> None:
    pytest.importorskip("pyarrow")
    if workers is not None:
        pytest.importorskip("distributed")
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP)
    out = tmp_path / "sweep"
    args = cli("sweep", str(path), "--out", str(out), "--no-figure")
    if workers is not None:
        args += ["--workers", str(workers)]
    _check(args, out, exists(out / "chunks", "chunk-*.parquet"), sig)
    assert not (out / "results.parquet").exists()


# --------------------------------------------------------------------------- many points

#: ``DUALARM_INTERRUPT_POINTS=N`` (opt-in, slow): N evenly spaced signal times over a clean
#: run of each command, alternating SIGINT (group) and SIGTERM (process).
N_POINTS = int(os.environ.get("DUALARM_INTERRUPT_POINTS", "0"))
#: How each command's output ends when it completed.
FINAL = {"paper": "table.md, 5 figures", "simulate": "metrics.json, figure.png",
         "robot": "\ntotal ", "robot-video": "\ntotal ", "sweep-dask": "results.parquet ("}


@pytest.mark.skipif(N_POINTS < 1, reason="opt-in: set DUALARM_INTERRUPT_POINTS=N")
@pytest.mark.parametrize("command", ["paper", "simulate", "robot", "robot-video",
                                     "sweep-dask"])
def test_many_points(tmp_path: Path, long_scenario: Path, robot_toml: Path,
                     command: str) -> None:
    import subprocess
    import time

    from tests.interrupt_tools import env

    sweep = tmp_path / "sweep.toml"
    sweep.write_text(SWEEP)

    def args(out: Path) -> list[str]:
        return {"paper": cli("paper", "--out", str(out)),
                "simulate": cli("simulate", str(long_scenario), "--out", str(out)),
                "robot": cli("robot", str(robot_toml), "--out", str(out)),
                "robot-video": cli("robot", str(robot_toml), "--out", str(out), "--video",
                                   str(out / "demo.mp4")),
                "sweep-dask": cli("sweep", str(sweep), "--out", str(out), "--no-figure",
                                  "--workers", "2")}[command]

    for clean in ("clean1", "clean2"):  # the second with warm caches
        t0 = time.monotonic()
        subprocess.run(args(tmp_path / clean), check=True, capture_output=True, env=env())
        total = time.monotonic() - t0
    exits, late = [], 0
    for i in range(N_POINTS):
        sig = INT if i % 2 == 0 else TERM
        out = tmp_path / f"p{i}"
        when = 0.05 + (i + 0.5) * total / N_POINTS
        try:
            res = signal_cli(args(out), after(when), sig, group=sig == INT)
        except AssertionError as exc:
            if "finished before" not in str(exc):
                raise
            late += 1
            continue
        assert_complete(out)
        if FINAL[command] in res.stdout and res.returncode in (0, -sig):
            late += 1  # after main() returned (interpreter shutdown): the work is complete
            continue
        assert_one_line(res, sig)
        exits.append(res.exit_s)
    print(f"\n{command}: clean run {total:.1f} s, {len(exits)} of {N_POINTS} points before "
          f"the end ({late} after), exit after signal: median "
          f"{sorted(exits)[len(exits) // 2]:.2f} s, max {max(exits):.2f} s")


# --------------------------------------------------------------------------- in process


def test_critical_defers_then_raises() -> None:
    import time

    from dualarm import interrupts as I

    previous = I.install_handlers()
    try:
        inside = []
        with pytest.raises(KeyboardInterrupt):
            with I.critical():
                os.kill(os.getpid(), INT)
                for _ in range(20):  # several SIGALRM retries pass: still deferred
                    time.sleep(0.01)
                inside.append("survived")
        assert inside == ["survived"]
    finally:
        I.restore_handlers(previous)


def test_interrupt_wrapped_by_a_library_is_one_line(
        capsys: pytest.CaptureFixture[str], tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """ctypes turns a KeyboardInterrupt into ``ArgumentError: argument 1: KeyboardInterrupt``
    and the video writer wraps that in a RenderError: still the one line and exit 130."""
    import ctypes

    import dualarm.sim
    from dualarm.cli import main
    from dualarm.errors import RenderError

    class Converter:
        @classmethod
        def from_param(cls, value: object) -> object:
            raise KeyboardInterrupt

    callback = ctypes.CFUNCTYPE(None, ctypes.c_int)(lambda x: None)
    callback.argtypes = [Converter]

    def wrapped(*args: object, **kwargs: object) -> None:
        try:
            callback(1)
        except ctypes.ArgumentError as exc:
            raise RenderError(f"could not write video 'x.mp4': {exc}") from exc

    monkeypatch.setattr(dualarm.sim, "simulate", wrapped)
    scenario = Path(__file__).resolve().parents[1] / "examples" / "one_d_barrier.toml"
    with pytest.raises(SystemExit) as info:
        main(["simulate", str(scenario), "--out", str(tmp_path / "o")])
    assert info.value.code == 130
    assert capsys.readouterr().err == "dualarm: interrupted\n"
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["robot", "sweep", "json", "version"])
def test_a_closed_output_pipe_loses_nothing(tmp_path: Path, robot_toml: Path, command: str) -> None:
    """``dualarm ... | head -1``: the reader closes the pipe after a line; the command goes on
    silently and writes every file (rich's own reaction was to exit with code 1 at the next
    line, before the remaining runs, ``metrics.json`` or a sweep's summary)."""
    import subprocess

    from tests.interrupt_tools import env

    out = tmp_path / command
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(sweep_toml(tasks=6))
    one_d = Path(__file__).resolve().parents[1] / "examples" / "one_d_symmetric.toml"
    args = {"robot": cli("robot", str(robot_toml), "--out", str(out)),
            "sweep": cli("sweep", str(sweep), "--out", str(out)),
            "json": cli("simulate", str(one_d), "--json", "--out", str(out)),  # plain prints
            "version": cli("--version")}
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the first line
    try:
        proc = subprocess.run(args[command], stdout=write, stderr=subprocess.PIPE, env=env(),
                              timeout=600)
    finally:
        os.close(write)
    assert proc.returncode == 0, proc.stderr.decode()
    assert proc.stderr == b""
    want = {"robot": ["symmetric.npz", "asymmetric.npz", "barrier.npz", "metrics.json",
                      "robot.png"],
            "sweep": ["results.parquet", "summary.json", "sweep.png"],
            "json": ["metrics.json", "trajectory.npz"], "version": []}[command]
    if want:
        assert all((out / n).is_file() for n in want), sorted(p.name for p in out.iterdir())
        assert_complete(out)
