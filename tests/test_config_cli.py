import copy
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dualarm.cli import main
from dualarm.config import load_scenario, parse_scenario
from dualarm.errors import DualArmError, ScenarioError
from dualarm.experiments import scenarios as S

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

BASE = {
    "plant": "frames",
    "initial": {"p1": [1, 0, -0.2], "p2": [0, 0.2, 0.25], "q1": [0.9, 0.261, 0, 0.348],
                "q2": [0.9, -0.195, -0.389, 0]},
    "target": {"p": [0, 0, 0], "q": [0.921, 0.275, 0, 0.275]},
    "law": {"translation": {"kind": "asymmetric"}, "rotation": {"kind": "barrier"}},
}


def _with(path, value):
    d = copy.deepcopy(BASE)
    cur = d
    for key in path[:-1]:
        cur = cur.setdefault(key, {})
    cur[path[-1]] = value
    return d


@pytest.mark.parametrize("path,value,needle", [
    (("initial", "p1"), [float("nan"), 0, 0], "initial.p1"),
    (("initial", "q1"), [0, 0, 0, 0], "non-zero quaternion"),
    (("gains", "kp"), 0.0, "kp must be > 0"),
    (("gains", "kw"), -1.0, "kw must be > 0"),
    (("law", "translation", "gamma"), 0.0, "law.translation.gamma"),
    (("law", "rotation", "k"), -0.5, "law.rotation.k"),
    (("law", "rotation", "alpha0"), 1.2, "(0, 1)"),
    (("law", "translation", "kind"), "master", "law.translation.kind"),
    (("law", "translation", "gama"), 1.0, "did you mean 'gamma'"),
    (("initial", "p2"), [0, 1], "initial.p2 must have 3 components"),
    (("duration",), 0.0, "duration"),
    (("duration",), -1.0, "greater than 0"),
    (("relative", "kind"), "spiral", "relative.kind"),
    (("integrator", "kind"), "euler", "integrator.kind"),
    (("targt",), {}, "did you mean 'target'"),
])
def test_bad_scenarios_name_the_field(path, value, needle):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(_with(path, value))
    assert needle in str(err.value)
    assert isinstance(err.value, ValueError)
    assert "\n" not in str(err.value)


def test_slightly_non_unit_quaternions_are_normalised():
    sc = parse_scenario(BASE)
    assert np.isclose(np.linalg.norm(sc.initial.q1), 1.0)
    np.testing.assert_allclose(sc.problem().q1, np.array(S.POSE_Q1) / np.linalg.norm(S.POSE_Q1))


@pytest.mark.parametrize("stem,builder", [
    ("one_d_symmetric", lambda: S.one_d("symmetric")),
    ("one_d_asymmetric", lambda: S.one_d("asymmetric")),
    ("one_d_barrier", lambda: S.one_d("barrier")),
    ("planar_constant", lambda: S.planar("constant")),
    ("planar_barrier", lambda: S.planar("barrier")),
    ("pose_symmetric", lambda: S.pose("symmetric")),
    ("pose_constant", lambda: S.pose("constant")),
    ("pose_asymmetric", lambda: S.pose("asymmetric")),
    ("pose_barrier", lambda: S.pose("barrier")),
    ("damping_asymmetric_k0", lambda: S.damping("asymmetric", 0.0)),
])
def test_example_files_are_the_papers_scenarios(stem, builder):
    got = load_scenario(EXAMPLES / f"{stem}.toml").problem()
    want = builder()
    for field in ("p1", "p2", "p_d", "kp", "kw", "q1", "q2", "q_d"):
        a, b = getattr(got, field), getattr(want, field)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_allclose(a, b, atol=1e-15)
    for a, b in ((got.law_p, want.law_p), (got.law_w, want.law_w)):
        assert (a.kind, a.alpha0) == (b.kind, b.alpha0)
        if a.adaptive:
            assert (a.gamma, a.k, a.use_abs) == (b.gamma, b.k, b.use_abs)
    assert got.duration == want.duration


def test_every_example_file_loads():
    from dualarm.experiments import robot as rx
    from dualarm.sweep import load_sweep

    kinds = {"robot_": rx.load_experiment, "sweep_": load_sweep, "study_": load_sweep}
    files = sorted(EXAMPLES.glob("*.toml"))
    assert len(files) >= 12
    for f in files:
        loader = next((fn for pre, fn in kinds.items() if f.name.startswith(pre)),
                      load_scenario)
        loader(f)


def test_cli_simulate_writes_outputs(tmp_path):
    main_out = tmp_path / "run"
    main(["simulate", str(EXAMPLES / "planar_barrier.toml"), "--out", str(main_out)])
    data = np.load(main_out / "trajectory.npz")
    assert {"t", "p1", "p2", "alpha_p", "error_p", "V"} <= set(data.files)
    metrics = json.loads((main_out / "metrics.json").read_text())
    assert metrics["iae"] < 0.61 and metrics["alpha_p_max"] < 1.0
    assert (main_out / "figure.png").stat().st_size > 10_000


def test_cli_bad_input_is_one_line_and_exit_code_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('plant = "points"\nduration = -1\n[initial]\np1=[0]\np2=[1]\n'
                   '[target]\np=[3]\n')
    for args in (["simulate", str(bad)], ["simulate", str(tmp_path / "missing.toml")],
                 ["simulate", "--bogus"], ["paper", "--out"], ["paper", "--out", str(bad)]):
        r = subprocess.run([sys.executable, "-m", "dualarm.cli", *args], capture_output=True,
                           text=True)
        assert r.returncode == 2, (args, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("dualarm: error:"), r.stderr
        assert "Traceback" not in r.stderr


def test_the_console_script_is_run_and_keeps_the_exit_codes(tmp_path):
    from importlib.metadata import entry_points

    from dualarm import cli

    (ep,) = [e for e in entry_points(group="console_scripts") if e.name == "dualarm"]
    assert ep.load() is cli.run  # main, then the frozen garbage collector at exit
    code = ("import sys; sys.argv = ['dualarm', *sys.argv[1:]]; "
            "from dualarm.cli import run; run()")
    ok = subprocess.run([sys.executable, "-c", code, "--help"], capture_output=True,
                        text=True)
    assert ok.returncode == 0 and "paper" in ok.stdout
    bad = subprocess.run([sys.executable, "-c", code, "simulate", str(tmp_path / "no.toml")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.startswith("dualarm: error:"), bad.stderr


def test_dualarm_error_is_a_value_error():
    assert issubclass(DualArmError, ValueError)


def test_an_output_path_that_cannot_be_created_is_exit_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(SystemExit) as exc:
        main(["simulate", str(EXAMPLES / "planar_barrier.toml"), "--out",
              str(blocker / "sub")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("dualarm: error:")


def test_version_and_public_names(capsys):
    import dualarm

    try:
        main(["--version"])
    except SystemExit as exc:  # an exit code of 0 may be raised or returned
        assert exc.code in (0, None)
    assert capsys.readouterr().out.strip() == f"dualarm {dualarm.__version__}"
    names = dir(dualarm)
    assert {"simulate", "simulate_batch", "TaskSpaceProblem", "law2"} <= set(names)
    assert not {"Any", "TYPE_CHECKING", "import_module"} & set(names)
    assert all(hasattr(dualarm, n) for n in names)
