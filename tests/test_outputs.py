"""Output paths checked before any work, and no empty folders left (issue 9, item 3).

Unwritable places that also stop root: a path under a regular file, under ``/proc`` and
under ``/sys`` (a read-only mount in containers). A ``chmod`` read-only folder is tried only
when not root (root writes through permission bits).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from dualarm.io import OutputError, check_writable, output_dir
from tests.conftest import run_cli as run

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = str(ROOT / "examples" / "one_d_barrier.toml")
SHORT_ROBOT = 'name = "o"\nduration = 0.2\nrate_hz = 250.0\nvariants = ["symmetric"]\n'


def _sys_unwritable() -> Path:
    probe = Path("/sys/dualarm-test-probe")
    try:
        probe.mkdir()
    except OSError:
        return probe / "out"
    probe.rmdir()
    pytest.skip("/sys is writable here")


def _under_file(tmp_path: Path) -> Path:
    f = tmp_path / "file"
    f.write_text("a regular file")
    return f / "sub"


UNWRITABLE = {
    "under-a-file": _under_file,
    "under-proc": lambda tmp_path: Path("/proc/dualarm-test/out"),
    "under-sys": lambda tmp_path: _sys_unwritable(),
}


@pytest.fixture
def robot_toml(tmp_path: Path) -> Path:
    p = tmp_path / "robot.toml"
    p.write_text(SHORT_ROBOT)
    return p


def _commands(robot_toml: Path) -> dict[str, list[str]]:
    sweep = str(ROOT / "examples" / "sweep_quick.toml")
    return {"paper": ["paper"], "simulate": ["simulate", SCENARIO],
            "robot": ["robot", str(robot_toml)], "sweep": ["sweep", sweep]}


@pytest.mark.parametrize("where", list(UNWRITABLE))
@pytest.mark.parametrize("command", ["paper", "simulate", "robot", "sweep"])
def test_unwritable_out_refused_first(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                      robot_toml: Path, where: str, command: str) -> None:
    out = UNWRITABLE[where](tmp_path)
    code, stdout, err = run(capsys, *_commands(robot_toml)[command], "--out", str(out))
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and err.startswith("dualarm: error: --out"), err
    assert str(out) in err or str(out.parent) in err
    assert stdout == ""  # nothing ran: no progress, no table
    assert not out.exists()


@pytest.mark.parametrize("where", list(UNWRITABLE))
def test_unwritable_video_refused_before_runs(capsys: pytest.CaptureFixture[str],
                                              tmp_path: Path, robot_toml: Path,
                                              where: str) -> None:
    video = UNWRITABLE[where](tmp_path) / "demo.mp4"
    out = tmp_path / "new" / "robot"
    code, stdout, err = run(capsys, "robot", str(robot_toml), "--out", str(out), "--video",
                            str(video))
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "--video" in err, err
    assert stdout == ""
    assert not (tmp_path / "new").exists()  # the --out made for this call is removed again


def test_read_only_folder(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    if os.geteuid() == 0:
        pytest.skip("root writes into a chmod 0555 folder: permission bits do not stop it")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        code, stdout, err = run(capsys, "simulate", SCENARIO, "--out", str(ro / "out"))
        assert code == 2 and "not writable" in err and stdout == ""
        code, _, err = run(capsys, "simulate", SCENARIO, "--out", str(ro))
        assert code == 2 and "not writable" in err
    finally:
        ro.chmod(stat.S_IRWXU)


# --------------------------------------------------------------------- no empty folders


def test_model_error_leaves_no_folder(capsys: pytest.CaptureFixture[str],
                                      tmp_path: Path) -> None:
    cfg = tmp_path / "bad_model.toml"
    cfg.write_text(SHORT_ROBOT + '\n[model]\npath = "no_such_model.xml"\n')
    out = tmp_path / "a" / "b" / "out"
    code, _, err = run(capsys, "robot", str(cfg), "--out", str(out))
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "a").exists()


@pytest.mark.parametrize("command", ["simulate", "robot", "sweep"])
def test_bad_input_leaves_no_folder(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                    command: str) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nthis is not toml [\n')
    out = tmp_path / "new" / "out"
    code, _, err = run(capsys, command, str(bad), "--out", str(out))
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "new").exists()


def test_interrupt_before_writing_leaves_no_folder(capsys: pytest.CaptureFixture[str],
                                                   tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    import dualarm.sim

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(dualarm.sim, "simulate", interrupted)
    out = tmp_path / "new" / "out"
    code, _, err = run(capsys, "simulate", SCENARIO, "--out", str(out))
    assert code == 130 and err.strip() == "dualarm: interrupted"
    assert not (tmp_path / "new").exists()


def test_existing_folder_and_its_files_kept(capsys: pytest.CaptureFixture[str],
                                            tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("a user's file")
    empty = tmp_path / "empty"
    empty.mkdir()
    bad = tmp_path / "bad.toml"
    bad.write_text("plant = 3\n")
    for d in (out, empty):
        assert run(capsys, "simulate", str(bad), "--out", str(d))[0] == 2
    assert (out / "keep.txt").read_text() == "a user's file"
    assert empty.is_dir()  # it was there before: not ours to remove


# --------------------------------------------------------------------- the helpers


def test_check_writable_api(tmp_path: Path) -> None:
    made = check_writable(tmp_path / "x" / "y")
    assert made == [tmp_path / "x" / "y", tmp_path / "x"]
    assert (tmp_path / "x" / "y").is_dir() and not list((tmp_path / "x" / "y").iterdir())
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputError, match="is a file, not a directory"):
        check_writable(tmp_path / "f")
    with pytest.raises(OutputError, match="not writable") as info:
        check_writable(tmp_path / "f" / "sub", option="--video")
    assert str(info.value).startswith("--video") and isinstance(info.value, ValueError)


def test_output_dir_keeps_complete_files(tmp_path: Path) -> None:
    out = tmp_path / "new" / "out"
    with pytest.raises(RuntimeError), output_dir(out):
        (out / "done.json").write_text("{}")
        (out / ".half.npz.abc123.tmp").write_bytes(b"PK")
        raise RuntimeError("a failure after one complete file")
    assert sorted(p.name for p in out.iterdir()) == ["done.json"]
    with pytest.raises(KeyboardInterrupt), output_dir(tmp_path / "other"):
        raise KeyboardInterrupt
    assert not (tmp_path / "other").exists()
