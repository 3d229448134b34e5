"""The robot experiment (dualarm.experiments.robot) and the `dualarm robot` command."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dualarm.cli import main
from dualarm.errors import DualArmError, ScenarioError
from dualarm.experiments import robot as rx
from dualarm.experiments.robot import runs as rx_runs
from dualarm.render.panels import video_indices

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
VARIANT_KEYS = {"position", "orientation", "relative", "alpha", "lyapunov", "limits",
                "fallbacks", "coupling0", "clearance", "qp", "tracking"}
CHANNEL_KEYS = {"settling_time", "iae", "final_error", "initial_error"}
LIMIT_KEYS = {"active_fraction", "max_joints_at_bound", "position_bound_fraction",
              "velocity_bound_fraction", "closest_rad", "closest_joint", "max_violation_rad"}


def _short(cfg: rx.RobotExperiment, **changes: object) -> rx.RobotExperiment:
    return rx.parse_experiment({**cfg.model_dump(), **changes})


@pytest.fixture(scope="module")
def nominal(tmp_path_factory: pytest.TempPathFactory) -> rx.ExperimentResult:
    """The full built-in demo (6 s, 500 Hz, four variants, figure)."""
    return rx.run_experiment(rx.builtin_experiment(), tmp_path_factory.mktemp("nominal"))


@pytest.fixture(scope="module")
def far(tmp_path_factory: pytest.TempPathFactory) -> rx.ExperimentResult:
    return rx.run_experiment(rx.far_goal_experiment(), tmp_path_factory.mktemp("far"),
                             figure=False)


def test_demo_writes_documented_outputs(nominal: rx.ExperimentResult) -> None:
    out = nominal.files[0].parent
    names = {p.name for p in out.iterdir()}
    assert {"metrics.json", "robot.png", "robot.svg"} <= names
    assert {f"{v}.npz" for v in rx.VARIANTS} <= names
    assert not [n for n in names if n.endswith(".tmp")]
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["variants"]) == set(rx.VARIANTS)
    for v in rx.VARIANTS:
        mv = m["variants"][v]
        assert set(mv) == VARIANT_KEYS
        assert set(mv["position"]) == CHANNEL_KEYS and set(mv["orientation"]) == CHANNEL_KEYS
        assert set(mv["limits"]) == LIMIT_KEYS
        assert mv["fallbacks"] == 0
    assert set(m["comparison"]) == {"position_iae_change", "orientation_iae_change"}
    # the design: both couplings start far from zero and negative
    c0 = m["variants"]["symmetric"]["coupling0"]
    assert c0["c_p"] < -0.05 and c0["c_w"] < -0.05


def test_adaptive_laws_beat_symmetric_in_nominal_scenario(nominal: rx.ExperimentResult) -> None:
    v = nominal.metrics["variants"]
    sym_p, sym_w = v["symmetric"]["position"], v["symmetric"]["orientation"]
    # measured: asymmetric -58 % (position) / -31 % (orientation), barrier -46 % / -28 %
    assert v["asymmetric"]["position"]["iae"] < 0.75 * sym_p["iae"]
    assert v["barrier"]["position"]["iae"] < 0.85 * sym_p["iae"]
    for law in ("asymmetric", "barrier"):
        assert v[law]["orientation"]["iae"] < 0.8 * sym_w["iae"]
        assert v[law]["position"]["settling_time"] < sym_p["settling_time"]
        assert v[law]["lyapunov"]["monotone"]
        assert v[law]["relative"]["rotation_final"] < 1e-3
        # no position limit binds in the nominal run; the fast start of the mating (the hands
        # 0.56 m apart, Kr = 3) touches a velocity limit on a few ticks at most
        assert v[law]["limits"]["position_bound_fraction"] == 0.0
        assert v[law]["limits"]["active_fraction"] <= 0.01
    assert v["symmetric"]["lyapunov"]["monotone"]
    # exact relative motion (the mating feeds forward tool 1's turning): every variant ends
    # with the hands within 1e-6 m of their mating pose (measured 1.2e-7 - 6.1e-7 m), and
    # no monitored pair closer than the collision margin
    for name, mv in v.items():
        assert mv["relative"]["position_final"] <= 1e-6, name
        assert mv["clearance"]["min_distance"] >= 0.0099, name
    # alpha moves toward 0 (arm 1 does the mating) and returns to 1/2
    a = v["asymmetric"]["alpha"]
    assert a["alpha_p_min"] < 0.2 and a["alpha_w_min"] < 0.2
    assert abs(a["alpha_p_final"] - 0.5) < 1e-3 and abs(a["alpha_w_final"] - 0.5) < 1e-3


def test_master_slave_is_worse_than_symmetric(nominal: rx.ExperimentResult) -> None:
    v = nominal.metrics["variants"]
    # measured: +90 % (position), +100 % (orientation); V is not monotone
    assert v["constant"]["position"]["iae"] > 1.5 * v["symmetric"]["position"]["iae"]
    assert v["constant"]["orientation"]["iae"] > 1.5 * v["symmetric"]["orientation"]["iae"]
    assert not v["constant"]["lyapunov"]["monotone"]
    # ... and the table says why: a fixed asymmetric split has no promise of V
    assert v["constant"]["lyapunov"]["rise_reason"] == "fixed split"


def test_v_column_holds_or_says_why(nominal: rx.ExperimentResult,
                                    far: rx.ExperimentResult) -> None:
    """Robot tick with the V-safe step: V never rises unless something the step's prediction
    leaves out (a joint bound, a collision row, a residual, a fixed split) acts in that tick."""
    for res in (nominal, far):
        for name, mv in res.metrics["variants"].items():
            ly = mv["lyapunov"]
            assert ly["rise_reasons"]["unexplained"] == 0, (name, ly)
            if name != "constant":
                assert ly["monotone"], (name, ly)
    rows = rx.table_rows(nominal.metrics)
    cells = {r[0]: r[-2] for r in rows}
    assert cells["asymmetric"] == "yes" and cells["constant"].endswith("fixed split")


def test_collision_rows_explain_the_rise_of_v(tmp_path: Path) -> None:
    cfg = rx.load_experiment(EXAMPLES / "robot_collision.toml")
    res = rx.run_experiment(_short(cfg, duration=2.0, variants=["asymmetric"]), tmp_path,
                            figure=False)
    ly = res.metrics["variants"]["asymmetric"]["lyapunov"]
    # measured: V rises (by up to 3e-5 a tick) only on ticks with a collision row in the QP
    assert not ly["monotone"]
    assert ly["rise_reasons"]["collision"] == ly["rises"] > 0


def test_joint_limits_never_exceeded(nominal: rx.ExperimentResult,
                                     far: rx.ExperimentResult) -> None:
    for res in (nominal, far):
        dm = res.setup.dm
        for v, rec in res.records.items():
            q = np.vstack([rec.q, rec.q_final])
            assert np.all(q >= dm.q_min - 1e-6) and np.all(q <= dm.q_max + 1e-6), v
            assert np.all(np.abs(rec.qdot) <= dm.v_max + 1e-9), v
            assert res.metrics["variants"][v]["limits"]["max_violation_rad"] <= 1e-6


def test_far_goal_limits_take_over(far: rx.ExperimentResult) -> None:
    v = far.metrics["variants"]
    for law in rx.VARIANTS:
        lim = v[law]["limits"]
        assert lim["position_bound_fraction"] > 0.5  # measured 0.67-0.73
        assert lim["closest_rad"] < 1e-3
        assert v[law]["position"]["settling_time"] is None  # the goal is out of reach
        assert v[law]["position"]["final_error"] > 0.02  # measured 0.030 m for all four
    change = far.metrics["comparison"]["position_iae_change"]
    # measured -3.5 % / -2.9 % (vs -41 % / -31 % in the nominal run): the gain nearly vanishes
    assert -0.10 < change["asymmetric"] < 0.0 and -0.10 < change["barrier"] < 0.0
    finals = [v[law]["position"]["final_error"] for law in rx.VARIANTS]
    assert max(finals) - min(finals) < 2e-3


def test_resumable_and_config_sensitive(tmp_path: Path) -> None:
    cfg = _short(rx.builtin_experiment(), duration=1.0, variants=["symmetric", "asymmetric"])
    first = rx.run_experiment(cfg, tmp_path, figure=False)
    assert first.ran == ["symmetric", "asymmetric"] and first.skipped == []
    before = (tmp_path / "metrics.json").read_text()
    second = rx.run_experiment(cfg, tmp_path, figure=False)
    assert second.ran == [] and second.skipped == ["symmetric", "asymmetric"]
    assert (tmp_path / "metrics.json").read_text() == before
    np.testing.assert_array_equal(second.records["asymmetric"].q, first.records["asymmetric"].q)
    # a renamed experiment is the same run; a changed gain is not
    renamed = _short(cfg, name="other")
    assert rx.run_experiment(renamed, tmp_path, figure=False).ran == []
    changed = _short(cfg, gains={"kp": 1.5, "kw": 2.0})
    third = rx.run_experiment(changed, tmp_path, figure=False)
    assert third.ran == ["symmetric", "asymmetric"]
    assert rx.run_experiment(changed, tmp_path, figure=False, fresh=True).ran == third.ran
    (tmp_path / "symmetric.npz").write_bytes(b"not an npz")  # a damaged file is re-run
    assert rx.run_experiment(changed, tmp_path, figure=False).ran == ["symmetric"]


def test_examples_match_builtins() -> None:
    pairs = [("robot_mating.toml", rx.builtin_experiment()),
             ("robot_yumi.toml", rx.builtin_experiment("yumi")),
             ("robot_far_goal.toml", rx.far_goal_experiment())]
    for name, cfg in pairs:
        loaded = rx.load_experiment(EXAMPLES / name)
        assert all(rx.config_hash(loaded, v) == rx.config_hash(cfg, v) for v in rx.VARIANTS)


def test_bad_config_key_suggests(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"unknown key 'mating.krr'; did you mean 'kr'"):
        rx.parse_experiment({"mating": {"krr": 3.0}})
    with pytest.raises(ScenarioError, match=r"did you mean 'duration'"):
        rx.parse_experiment({"duraton": 3.0})
    with pytest.raises(ScenarioError, match=r"invalid 'gains.kp'"):
        rx.parse_experiment({"gains": {"kp": -1.0}})
    with pytest.raises(ScenarioError, match=r"unknown model 'nope'"):
        rx.parse_experiment({"model": {"name": "nope"}})
    with pytest.raises(ScenarioError, match=r"left_joint7 = 3.4"):
        rx.build(rx.parse_experiment({"start": {"wrist_twist": 3.0}}))
    with pytest.raises(ScenarioError, match=r"14 controlled joints"):
        rx.build(rx.parse_experiment({"start": {"offset": [0.0] * 3}}))
    bad = tmp_path / "bad.toml"
    bad.write_text("[goal]\npositon = [0.0, 0.0, 0.0]\n")
    with pytest.raises(DualArmError, match=r"did you mean 'position'"):
        rx.load_experiment(bad)


@pytest.mark.parametrize("args, needle", [
    (["robot", "BAD", "--out", "OUT"], "did you mean 'duration'"),
    (["robot", "--out", "OUT", "--model", "nope"], "no built-in experiment for model 'nope'"),
    (["robot", "--out", "OUT", "--video", "v.mp4", "--video-variant", "x"], "--video-variant"),
    (["robot", "missing.toml", "--out", "OUT"], "experiment file not found"),
])
def test_cli_bad_input_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       args: list[str], needle: str) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("duraton = 2.0\n")
    argv = [str(bad) if a == "BAD" else str(tmp_path / "o") if a == "OUT" else a for a in args]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("dualarm: error:") and needle in err
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_yumi_smoke(tmp_path: Path) -> None:
    if importlib.util.find_spec("robosuite_models") is None:
        pytest.skip("robosuite-models is not installed (pip install robosuite-models)")
    cfg = _short(rx.builtin_experiment("yumi"), duration=3.0,
                 variants=["symmetric", "asymmetric"])
    res = rx.run_experiment(cfg, tmp_path, figure=False)
    v = res.metrics["variants"]
    assert res.metrics["model"] == "yumi"
    assert v["asymmetric"]["position"]["iae"] < 0.5 * v["symmetric"]["position"]["iae"]
    for rec in res.records.values():
        assert np.all(np.isfinite(rec.q)) and rec.fallbacks == 0
        assert np.all(rec.q >= res.setup.dm.q_min - 1e-6)
        assert np.all(rec.q <= res.setup.dm.q_max + 1e-6)


def test_dynamic_mode_smoke(tmp_path: Path) -> None:
    cfg = _short(rx.builtin_experiment(), duration=2.0, mode="dynamic", rate_hz=250.0,
                 variants=["symmetric", "asymmetric"])
    res = rx.run_experiment(cfg, tmp_path, figure=False)
    v = res.metrics["variants"]
    assert res.records["asymmetric"].mode == "dynamic"
    assert v["asymmetric"]["position"]["iae"] < 0.8 * v["symmetric"]["position"]["iae"]


def test_cli_video_decodes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from dualarm.errors import RenderError
    from dualarm.render import offscreen as rr

    try:
        rr.gl_backend()
    except RenderError as exc:
        pytest.skip(f"no offscreen OpenGL backend (try MUJOCO_GL=egl): {exc}")
    import imageio.v2 as imageio

    toml = tmp_path / "short.toml"
    toml.write_text('duration = 1.0\nvariants = ["symmetric", "asymmetric"]\n')
    video = tmp_path / "v" / "run.mp4"
    try:
        main(["robot", str(toml), "--out", str(tmp_path / "o"), "--video", str(video),
              "--no-figure"])
    except SystemExit as exc:  # pragma: no cover - only on failure
        assert exc.code in (0, None)
    stored = rx.load_run(tmp_path / "o" / "asymmetric.npz")
    assert stored is not None
    expected = len(video_indices(stored[0]))
    assert expected == 31  # 1 s at 30 fps, both ends included
    reader = imageio.get_reader(video)
    frames = [f for f in reader]
    reader.close()
    assert len(frames) == expected and frames[0].shape == (720, 1280, 3)  # the 1280x720 grid
    assert f"{expected} frames" in capsys.readouterr().out


def test_config_hash_follows_the_model_content(monkeypatch) -> None:
    cfg = rx.builtin_experiment()
    h = rx.config_hash(cfg, "symmetric")
    assert rx.model_digest(cfg.model) is not None  # the shipped file is hashed
    monkeypatch.setattr(rx_runs, "model_digest", lambda spec: "edited model file")
    assert rx.config_hash(cfg, "symmetric") != h


def test_reading_a_robot_toml_does_not_load_the_integrators() -> None:
    code = (
        "import sys\n"
        "from dualarm.experiments import robot as rx\n"
        f"rx.load_experiment({str(EXAMPLES / 'robot_mating.toml')!r})\n"
        "heavy = ['dualarm.sim', 'dualarm.problem', 'dualarm.core.loop', 'dualarm.control',\n"
        "         'dualarm.config']\n"
        "print(' '.join(m for m in heavy if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == ""


def test_package_reexports_every_public_name() -> None:
    import importlib

    defined = {}
    for module in ("schema", "setup", "runs", "metrics", "figure", "held"):
        mod = importlib.import_module(f"dualarm.experiments.robot.{module}")
        assert set(mod.__all__) <= set(rx.__all__), module
        defined.update({name: getattr(mod, name) for name in mod.__all__})
    for name in rx.__all__:  # the very objects of the modules, not stand-ins
        assert name in defined and getattr(rx, name) is defined[name], name


def test_damaged_npz_in_out_is_recomputed(tmp_path: Path) -> None:
    cfg = _short(rx.builtin_experiment(), duration=0.2, variants=["symmetric", "asymmetric"])
    first = rx.run_experiment(cfg, tmp_path, figure=False)
    good = (tmp_path / "asymmetric.npz").read_bytes()
    (tmp_path / "asymmetric.npz").write_bytes(good[: len(good) // 2])  # truncated
    (tmp_path / "symmetric.npz").write_bytes(b"not a zip file")  # corrupt
    lines: list[str] = []
    again = rx.run_experiment(cfg, tmp_path, figure=False, progress=lines.append)
    assert sorted(again.ran) == ["asymmetric", "symmetric"] and not again.skipped
    assert sum("damaged or unreadable" in line for line in lines) == 2
    for v in ("symmetric", "asymmetric"):
        np.testing.assert_array_equal(again.records[v].q, first.records[v].q)
    stored = rx.load_run(tmp_path / "asymmetric.npz")  # rewritten complete, same content
    assert stored is not None
    np.testing.assert_array_equal(stored[0].q, first.records["asymmetric"].q)
    assert stored[1] == rx.config_hash(cfg, "asymmetric")
