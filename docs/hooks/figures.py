"""MkDocs hook: the figures of the guide, generated from the code at every build.

Each figure is made by running the package as a user would (the CLI, then a frame of the
robot video through :class:`dualarm.render.grid_video.GridVideo`) into
``out/docs-figures/`` (git-ignored) and added to the site as ``figures/NAME.png``. A figure
is made again only when the package's sources or the example files it uses changed since it
was made (a digest stored beside it), so ``mkdocs serve`` stays quick after the first build;
``DUALARM_DOCS_REUSE_FIGURES=1`` keeps existing figures even when the code changed.
Nothing is fetched: the robot model is the one shipped in the package.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
CACHE = ROOT / "out" / "docs-figures"
#: name in the site -> what makes it
FIGURES = ("pose.png", "robot.png", "robot_frame.png", "sweep_summary.png", "tracking.png",
           "parts_peg.png", "parts_box.png")


def _digest() -> str:
    """Digest of everything the figures depend on: the package and the example files."""
    h = hashlib.sha256()
    files = sorted((ROOT / "src" / "dualarm").rglob("*.py"))
    files += [ROOT / "src" / "dualarm" / "robot" / "assets" / "two_panda.xml", Path(__file__)]
    files += sorted((ROOT / "examples").glob("*.toml"))  # sweep_quick.toml and its base file
    for f in files:
        h.update(str(f.relative_to(ROOT)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _cli(*args: str) -> None:
    env = dict(os.environ, COLUMNS="120")
    subprocess.run([sys.executable, "-m", "dualarm.cli", *args], check=True, cwd=ROOT,
                   env=env, stdout=subprocess.DEVNULL)


def _robot_frame(run_dir: Path, path: Path, t: float = 1.5) -> None:
    """One frame (all six panels) of the robot demo's video at time ``t`` (s)."""
    import imageio.v3 as iio

    from dualarm.experiments import robot as rx
    from dualarm.experiments.robot.runs import load_run
    from dualarm.render.grid_video import GridVideo

    setup = rx.build(rx.builtin_experiment())
    records = {}
    for variant in rx.VARIANTS:
        loaded = load_run(run_dir / f"{variant}.npz")
        if loaded is None:
            raise RuntimeError(f"the robot demo left no readable {variant}.npz")
        records[variant] = loaded[0]
    with GridVideo(setup, records, None, 30.0, 1280, 720, False, True) as gv:
        i = min(gv.count - 1, round(t * 30.0))
        iio.imwrite(path, gv.frame(i))


def _reuse(done: Path, work: Path) -> None:
    """Copy the robot runs (npz) of an earlier ``dualarm robot`` into ``work``.

    The experiment resumes a variant whose stored configuration hash matches (the hash
    covers the code, the model and the experiment), so a run made by README command 1 or by
    CI's examples step is not made again; any other is run afresh.
    """
    if not done.is_dir():
        return
    work.mkdir(parents=True, exist_ok=True)
    for npz in done.glob("*.npz"):
        shutil.copy(npz, work / npz.name)


def _parts_frame(example: str, run_dir: Path, path: Path, t: float,
                 variant: str = "asymmetric") -> None:
    """One frame of a held-parts example's video (one variant) at time ``t`` (s)."""
    import imageio.v3 as iio

    from dualarm.experiments import robot as rx
    from dualarm.render.grid_video import GridVideo

    cfg = rx.load_experiment(ROOT / "examples" / example)
    cfg = rx.parse_experiment({**cfg.model_dump(), "variants": [variant]})
    res = rx.run_experiment(cfg, run_dir, figure=False)
    with GridVideo(res.setup, res.records, None, 30.0, 960, 720, False, True) as gv:
        iio.imwrite(path, gv.frame(min(gv.count - 1, round(t * 30.0))))


def make_figures() -> Path:
    """Make the figures in :data:`CACHE` unless they are up to date; return the folder."""
    digest = _digest()
    stamp = CACHE / "digest.json"
    have = all((CACHE / f).is_file() for f in FIGURES)
    if have and os.environ.get("DUALARM_DOCS_REUSE_FIGURES") == "1":
        return CACHE  # while editing the docs: keep the figures even if the code changed
    if have and stamp.is_file() and json.loads(stamp.read_text()).get("digest") == digest:
        return CACHE
    work = CACHE / "runs"
    shutil.rmtree(work, ignore_errors=True)
    CACHE.mkdir(parents=True, exist_ok=True)
    _cli("paper", "--out", str(work / "paper"))
    shutil.copy(work / "paper" / "fig_pose.png", CACHE / "pose.png")
    _reuse(ROOT / "out" / "robot", work / "robot")  # README command 1's demo
    _cli("robot", "--out", str(work / "robot"))
    shutil.copy(work / "robot" / "robot.png", CACHE / "robot.png")
    _robot_frame(work / "robot", CACHE / "robot_frame.png")
    quick = ROOT / "out" / "examples" / "sweep_quick"  # CI's examples step made it: resumed
    if quick.is_dir():
        shutil.copytree(quick, work / "sweep", dirs_exist_ok=True)
    _cli("sweep", "examples/sweep_quick.toml", "--out", str(work / "sweep"))
    shutil.copy(work / "sweep" / "sweep.png", CACHE / "sweep_summary.png")
    _reuse(ROOT / "out" / "examples" / "robot_track", work / "track")
    _cli("robot", "examples/robot_track.toml", "--out", str(work / "track"))
    shutil.copy(work / "track" / "robot.png", CACHE / "tracking.png")
    _reuse(ROOT / "out" / "examples" / "robot_peg_in_hole", work / "peg")
    _parts_frame("robot_peg_in_hole.toml", work / "peg", CACHE / "parts_peg.png", 4.1)
    _reuse(ROOT / "out" / "examples" / "robot_carry_box", work / "box")
    _parts_frame("robot_carry_box.toml", work / "box", CACHE / "parts_box.png", 2.0)
    stamp.write_text(json.dumps({"digest": digest}))
    return CACHE


def on_files(files: Any, config: Any) -> Any:
    """Add the generated figures to the site as ``figures/NAME.png``."""
    from mkdocs.structure.files import File

    folder = make_figures()
    for name in FIGURES:
        files.append(File.generated(config, f"figures/{name}", abs_src_path=str(folder / name)))
    return files
