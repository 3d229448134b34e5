"""A catalogue of bad input, everywhere a user can give it (API, TOML files, the CLI).

Each class of bad input raises a specific subclass of :class:`dualarm.errors.DualArmError`
(itself a ``ValueError``) whose message names the bad value or field and what would be
valid; on the command line it is one ``dualarm: error:`` line on stderr and exit code 2.
An unreachable Dask scheduler is covered (slowly) in ``tests/test_sweep.py``.

Numbered classes (``CLASSES`` below lists them; a test checks that there are at least 25).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import dualarm as da
from dualarm.cli import main
from dualarm.config import parse_scenario
from dualarm.control import config as ik
from dualarm.control.limits import JointAccelerationLimit
from dualarm.control.tasks import FrameTask
from dualarm.errors import DualArmError, InvalidInputError, ModelError, ScenarioError
from dualarm.problem import TaskSpaceProblem
from dualarm.sim import initial_couplings

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
NAN, INF = math.nan, math.inf

#: Every class of bad input this file covers (each has at least one test below).
CLASSES = (
    "NaN in a vector", "inf in a vector", "non-finite TOML number", "zero quaternion",
    "wrong-length quaternion", "non-finite quaternion", "non-positive absolute gain kp/kw",
    "non-positive relative gain kr", "gamma <= 0", "k < 0", "barrier alpha0 outside (0, 1)",
    "dt <= 0 or non-finite", "dt > duration", "duration <= 0", "control rate <= 0",
    "rate not a whole number of physics steps", "unknown law kind", "unknown plant",
    "unknown model", "unknown TOML key", "unknown robot variant", "wrong vector length",
    "missing model file", "invalid MJCF/URDF", "site not in the model",
    "joint not in the model", "inconsistent joint limits", "non-finite joint limits",
    "uncreatable --out", "incompatible sweep table", "robot TOML to dualarm simulate",
    "task-space TOML to dualarm robot", "sweep TOML to dualarm simulate",
    "FrameTask arm not 1 or 2", "unknown QP solver", "collision_detection <= margin",
    "negative acceleration limit", "sweep distribution combination", "uniform lo > hi",
    "unknown [random] path", "unknown distribution key", "simulate_batch errors mode",
    "unknown integrator", "missing or malformed TOML file",
)


def test_the_catalogue_has_at_least_25_distinct_classes():
    assert len(set(CLASSES)) == len(CLASSES) >= 25


# ------------------------------------------------------------------------------ helpers
def cli_error(capsys: pytest.CaptureFixture[str], args: list[str]) -> str:
    """Run ``dualarm ARGS``: exit code 2 and one ``dualarm: error:`` line; return it."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2, args
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dualarm: error:"), err
    assert "Traceback" not in err
    return lines[0]


POINTS: dict[str, Any] = {"plant": "points", "duration": 1.0,
                          "initial": {"p1": [0.0, 0.0], "p2": [1.0, 0.0]},
                          "target": {"p": [0.0, 0.0]}}
FRAMES: dict[str, Any] = {"plant": "frames", "duration": 1.0,
                          "initial": {"p1": [0.0, 0.0, 0.0], "p2": [1.0, 0.0, 0.0]},
                          "target": {"p": [0.0, 0.0, 0.0]}}


def scenario(base: dict[str, Any], **fields: Any) -> dict[str, Any]:
    """``base`` with dotted fields (``law__translation__gamma``) set."""
    d = copy.deepcopy(base)
    for key, value in fields.items():
        *head, last = key.split("__")
        cur = d
        for h in head:
            cur = cur.setdefault(h, {})
        cur[last] = value
    return d


def points(**kw: Any) -> TaskSpaceProblem:
    args: dict[str, Any] = {"plant": "points", "p1": [0.0, 0.0], "p2": [1.0, 0.0],
                            "p_d": [0.0, 0.0], "duration": 1.0}
    args.update(kw)
    return TaskSpaceProblem(**args)


def frames(**kw: Any) -> TaskSpaceProblem:
    args: dict[str, Any] = {"plant": "frames", "p1": [0.0, 0.0, 0.0], "p2": [1.0, 0.0, 0.0],
                            "p_d": [0.0, 0.0, 0.0], "duration": 1.0}
    args.update(kw)
    return TaskSpaceProblem(**args)


# ------------------------------------------------------------------- the Python API
API_CASES = [
    # (id, call, error type, message pattern: the value/field and what is valid)
    ("nan-vector", lambda: points(p1=[NAN, 0.0]), InvalidInputError,
     r"p1 must be 2 finite numbers, got \[nan, 0\.0\]"),
    ("inf-vector", lambda: frames(p_d=[0.0, INF, 0.0]), InvalidInputError,
     r"p_d must be finite numbers, got \[0\.0, inf, 0\.0\]"),
    ("kp-flag", lambda: points(kp=True), InvalidInputError, r"kp must be numbers, got True"),
    ("p1-flags", lambda: points(p1=[True, False]), InvalidInputError,
     r"p1 must be numbers, got \[True, False\]"),
    ("q1-bool-array", lambda: frames(q1=np.array([True, False, False, False])),
     InvalidInputError, r"q1 must be numbers"),
    ("duration-flag", lambda: points(duration=True), InvalidInputError,
     r"duration must be > 0 s, got True"),
    ("gamma-flag", lambda: da.law1(gamma=True), InvalidInputError,
     r"gamma must be a finite number > 0, got True"),
    ("gamma-string", lambda: da.law1(gamma="3"), InvalidInputError,
     r"gamma must be a finite number > 0, got '3'"),
    ("rate-for-rk4", lambda: da.simulate(points(), "rk4", rate_hz=100.0), InvalidInputError,
     r"integrator 'rk4' takes the options dt, output_dt; got rate_hz"),
    ("rtol-above-one", lambda: da.simulate(points(), "adaptive", rtol=5.0), InvalidInputError,
     r"rtol must be in \(0, 1\), got 5\.0"),
    ("atol-negative", lambda: da.simulate(points(), "adaptive", atol=-1e-9), InvalidInputError,
     r"atol must be a finite number > 0, got -1e-09"),
    ("zero-quaternion", lambda: frames(q1=[0, 0, 0, 0]), InvalidInputError,
     r"q1 must be a finite, non-zero quaternion \(w, x, y, z\); got \[0, 0, 0, 0\]"),
    ("short-quaternion", lambda: frames(q2=[1.0, 0.0, 0.0]), InvalidInputError,
     r"q2 must be a quaternion of 4 components \(w, x, y, z\); got 3: \[1\.0, 0\.0, 0\.0\]"),
    ("nan-quaternion", lambda: frames(q_d=[NAN, 0.0, 0.0, 0.0]), InvalidInputError,
     r"q_d must be finite numbers, got \[nan"),
    ("kp-zero", lambda: points(kp=0.0), InvalidInputError,
     r"kp must be 2 positive numbers, got 0\.0"),
    ("kw-negative", lambda: frames(kw=-1.0), InvalidInputError,
     r"kw must be 3 positive numbers, got -1\.0"),
    ("kr-zero", lambda: da.RelativeFeedback(0.0), InvalidInputError,
     r"kr must be > 0.*got 0\.0"),
    ("kr-inf", lambda: da.RelativeFeedback(INF), InvalidInputError,
     r"relative gain kr must be a finite number or vector, got inf$"),
    ("amplitude-nan", lambda: da.PeriodicRelative(NAN), InvalidInputError,
     r"amplitude must be a finite number or vector, got nan$"),
    ("gamma-zero", lambda: da.law1(gamma=0.0), InvalidInputError,
     r"gamma must be a finite number > 0, got 0\.0"),
    ("gamma-negative", lambda: da.make_law("asymmetric", gamma=-5.0), InvalidInputError,
     r"gamma must be a finite number > 0, got -5\.0"),
    ("k-negative", lambda: da.law2(k=-1.0), InvalidInputError,
     r"k must be a finite number >= 0, got -1\.0"),
    ("barrier-alpha0-0", lambda: da.make_law("barrier", alpha0=0.0), InvalidInputError,
     r"alpha0 strictly inside \(0, 1\), got 0\.0"),
    ("barrier-alpha0-1", lambda: da.Barrier(alpha0=1.0), InvalidInputError,
     r"alpha0 strictly inside \(0, 1\), got 1\.0"),
    ("unknown-law", lambda: da.make_law("asymetric"), InvalidInputError,
     r"law kind must be one of .*'barrier'.*got 'asymetric' \(did you mean 'asymmetric'\?\)"),
    ("unknown-plant", lambda: points(plant="frame"), InvalidInputError,
     r"plant must be 'points' or 'frames', got 'frame' \(did you mean 'frames'\?\)"),
    ("wrong-length", lambda: points(p2=[1.0, 0.0, 0.0]), InvalidInputError,
     r"p2 must be 2 finite numbers, got \[1\.0, 0\.0, 0\.0\]"),
    ("duration-zero", lambda: points(duration=0.0), InvalidInputError,
     r"duration must be > 0 s, got 0\.0"),
    ("dt-zero", lambda: da.simulate(points(), "rk4", dt=0.0), InvalidInputError,
     r"dt must be a finite number > 0 s, got 0\.0"),
    ("dt-negative", lambda: da.simulate(points(), "rk4", dt=-1e-3), InvalidInputError,
     r"dt must be a finite number > 0 s, got -0\.001"),
    ("dt-nan", lambda: da.simulate(points(), "rk4", dt=NAN), InvalidInputError,
     r"dt must be a finite number > 0 s, got nan"),
    ("output-dt-nan", lambda: da.simulate(points(), "rk4", output_dt=NAN), InvalidInputError,
     r"output_dt must be a finite number > 0 s, got nan"),
    ("dt-above-duration", lambda: da.simulate(points(), "rk4", dt=2.0, output_dt=2.0),
     InvalidInputError, r"dt = 2\.0 s must not exceed the duration 1\.0 s"),
    ("rate-zero", lambda: da.simulate(points(), "discrete", rate_hz=0.0), InvalidInputError,
     r"control rate must be > 0 Hz, got 0\.0"),
    ("unknown-integrator", lambda: da.simulate(points(), "rk5"), InvalidInputError,
     r"integrator must be one of \('rk4', 'adaptive', 'discrete', 'discrete-frozen'\), "
     r"got 'rk5'"),
    ("batch-unknown-integrator", lambda: da.simulate_batch([points()], integrator="euler"),
     InvalidInputError, r"integrator must be one of .*'rk4'.*got 'euler'"),
    ("batch-errors-bogus", lambda: da.simulate_batch([points()], errors="bogus"),
     InvalidInputError, r"errors must be 'raise' or 'flag', got 'bogus'"),
    ("batch-one-problem", lambda: da.simulate_batch(points()), InvalidInputError,
     r"problems must be a sequence of TaskSpaceProblem \(a list, even of one\), got a "
     r"value of type TaskSpaceProblem"),
    ("couplings-not-a-list", lambda: initial_couplings(3), InvalidInputError,
     r"problems must be a sequence of TaskSpaceProblem .*got a value of type int"),
]


@pytest.mark.parametrize(("call", "error", "pattern"), [c[1:] for c in API_CASES],
                         ids=[c[0] for c in API_CASES])
def test_api_bad_input(call, error, pattern):
    with pytest.raises(error, match=pattern) as exc:
        call()
    assert isinstance(exc.value, DualArmError) and isinstance(exc.value, ValueError)


# ------------------------------------------------------------------- TOML scenarios
TOML_CASES = [
    ("nan", scenario(POINTS, initial__p1=[NAN, 0.0]),
     r"invalid 'initial\.p1\.0': Input should be a finite number \(got nan\)"),
    ("inf-quaternion", scenario(FRAMES, target__q=[INF, 0.0, 0.0, 0.0]),
     r"invalid 'target\.q\.0': Input should be a finite number \(got inf\)"),
    ("zero-quaternion", scenario(FRAMES, initial__q1=[0.0, 0.0, 0.0, 0.0]),
     r"invalid 'initial': q1 must be a non-zero quaternion \(w, x, y, z\), got \[0\.0"),
    ("short-quaternion", scenario(FRAMES, target__q=[1.0, 0.0, 0.0]),
     r"invalid 'target': q must have 4 components \(w, x, y, z\), got 3"),
    ("kp-zero", scenario(POINTS, gains__kp=0.0),
     r"invalid 'gains': kp must be > 0 \(scalar or one per axis\), got 0\.0"),
    ("kw-negative", scenario(FRAMES, gains__kw=[1.0, -1.0, 1.0]),
     r"invalid 'gains': kw must be > 0 .*got \[1\.0, -1\.0, 1\.0\]"),
    ("kr-negative", scenario(POINTS, relative__kr=-1.0),
     r"invalid 'relative': kr must be > 0 \(a scalar or one per component\), got -1\.0"),
    ("kr-vector-zero", scenario(FRAMES, relative__kr=[1.0, 1.0, 0.0, 1.0, 1.0, 1.0]),
     r"invalid 'relative': kr must be > 0 .*got \[1\.0, 1\.0, 0\.0, 1\.0, 1\.0, 1\.0\]"),
    ("gamma-zero", scenario(POINTS, law__translation__gamma=0.0),
     r"invalid 'law\.translation\.gamma': Input should be greater than 0 \(got 0\.0\)"),
    ("k-negative", scenario(POINTS, law__translation__k=-0.5),
     r"invalid 'law\.translation\.k': Input should be greater than or equal to 0 "
     r"\(got -0\.5\)"),
    ("barrier-alpha0", scenario(POINTS, law__translation__kind="barrier",
                                law__translation__alpha0=1.5),
     r"invalid 'law\.translation': alpha0 of a barrier law must be in \(0, 1\), got 1\.5"),
    ("duration-zero", scenario(POINTS, duration=0.0),
     r"invalid 'duration': Input should be greater than 0 \(got 0\.0\)"),
    ("dt-zero", scenario(POINTS, integrator__dt=0.0),
     r"invalid 'integrator\.dt': Input should be greater than 0 \(got 0\.0\)"),
    ("rate-negative", scenario(POINTS, integrator__kind="discrete", integrator__rate_hz=-1.0),
     r"invalid 'integrator\.rate_hz': Input should be greater than 0 \(got -1\.0\)"),
    ("unknown-law", scenario(POINTS, law__translation__kind="asymetric"),
     r"invalid 'law\.translation\.kind': .*'asymmetric' or 'barrier' \(got 'asymetric'\); "
     r"did you mean 'asymmetric'\?"),
    ("unknown-plant", scenario(POINTS, plant="point"),
     r"invalid 'plant': Input should be 'points' or 'frames' \(got 'point'\); "
     r"did you mean 'points'\?"),
    ("unknown-key", scenario(POINTS, duraton=2.0),
     r"unknown key 'duraton'; did you mean 'duration'\? \(valid keys here: .*duration"),
    ("unknown-nested-key", scenario(POINTS, law__translation__gama=1.0),
     r"unknown key 'law\.translation\.gama'; did you mean 'gamma'\? "
     r"\(valid keys here: kind, gamma, k, alpha0\)"),
    ("wrong-length", scenario(POINTS, target__p=[0.0, 0.0, 0.0]),
     r"target\.p must have 2 components for plant 'points', got 3"),
    ("kp-bool", scenario(POINTS, gains__kp=True),
     r"invalid 'gains\.kp.*': Input should be a valid (number|list) \(got True\)"),
    ("duration-string", scenario(POINTS, duration="10"),
     r"invalid 'duration': Input should be a valid number \(got '10'\)"),
    ("flag-string", scenario(FRAMES, exact_rotation="no"),
     r"invalid 'exact_rotation': Input should be a valid boolean \(got 'no'\)"),
    ("flag-number", scenario(FRAMES, relative__feedforward=1),
     r"invalid 'relative\.feedforward': Input should be a valid boolean \(got 1\)"),
    ("rtol-above-one", scenario(POINTS, integrator__kind="adaptive", integrator__rtol=5.0),
     r"invalid 'integrator\.rtol': Input should be less than 1 \(got 5\.0\)"),
]


@pytest.mark.parametrize(("data", "pattern"), [c[1:] for c in TOML_CASES],
                         ids=[c[0] for c in TOML_CASES])
def test_toml_scenario_bad_input(data, pattern):
    with pytest.raises(ScenarioError, match=pattern):
        parse_scenario(data)


def test_dt_above_the_duration_from_a_toml_scenario():
    sc = parse_scenario(scenario(POINTS, integrator__dt=5.0, integrator__output_dt=5.0))
    with pytest.raises(InvalidInputError, match=r"dt = 5\.0 s must not exceed the duration"):
        da.simulate(sc.problem(), sc.integrator.kind, **sc.integrator_options())


# ------------------------------------------------------------------- robot experiments
def test_robot_experiment_bad_input():
    from dualarm.experiments.robot import parse_experiment

    with pytest.raises(ScenarioError, match=r"1/rate_hz = 0\.00333333 s must be a whole "
                                            r"number of physics steps of 0\.001 s"):
        parse_experiment({"mode": "dynamic", "rate_hz": 300.0, "physics_dt": 0.001})
    with pytest.raises(ScenarioError, match=r"unknown model 'yumii'; did you mean 'yumi'\? "
                                            r"valid names: default, panda_pair, yumi"):
        parse_experiment({"model": {"name": "yumii"}})
    with pytest.raises(ScenarioError, match=r"invalid 'variants\.0': .*'barrier'.*"
                                            r"\(got 'asymetric'\); did you mean 'asymmetric'\?"):
        parse_experiment({"variants": ["asymetric"]})
    with pytest.raises(ScenarioError, match=r"unknown key 'rate'; did you mean 'rate_hz'\?"):
        parse_experiment({"rate": 100.0})
    with pytest.raises(ScenarioError, match=r"invalid \[ik\]: unknown or unavailable QP "
                                            r"solver 'nope' \(installed: .*daqp"):
        parse_experiment({"ik": {"solver": "nope"}}).ik.build()
    # a flag or a string where a number goes (and a number where a flag goes) is refused,
    # not converted (the schemas are strict)
    with pytest.raises(ScenarioError, match=r"invalid 'duration': Input should be a valid "
                                            r"number \(got True\)"):
        parse_experiment({"duration": True})
    with pytest.raises(ScenarioError, match=r"invalid 'rate_hz': Input should be a valid "
                                            r"number \(got '500'\)"):
        parse_experiment({"rate_hz": "500"})
    assert parse_experiment({"rate_hz": 500}).rate_hz == 500.0  # an integer is a number


# ------------------------------------------------------------------- robot API
def _joints() -> tuple[tuple[str, ...], tuple[str, ...]]:
    return (tuple(f"left_joint{i}" for i in range(1, 8)),
            tuple(f"right_joint{i}" for i in range(1, 8)))


def test_unknown_model_name_suggests_the_nearest():
    from dualarm.robot.model import load_model

    with pytest.raises(ModelError, match=r"unknown model 'pand_pair'; did you mean "
                                         r"'panda_pair'\? valid names are: default, "
                                         r"panda_pair, yumi"):
        load_model("pand_pair")


def test_missing_model_file(tmp_path):
    from dualarm.robot.model import from_file

    missing = tmp_path / "nope.xml"
    with pytest.raises(ModelError, match=rf"model file '{missing}' does not exist"):
        from_file(missing, ("a", "b"), (["j1"], ["j2"]))


@pytest.mark.parametrize(("name", "text", "pattern"), [
    ("bad.xml", "<mujoco><worldbody><bodyx/></worldbody></mujoco>", r"unrecognized element"),
    ("bad.urdf", "<robot name='x'><link name='a'/><joint/></robot>", r"missing element"),
])
def test_invalid_model_file(tmp_path, name, text, pattern):
    from dualarm.robot.model import from_file

    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ModelError, match=rf"MuJoCo could not compile '{path}': .*{pattern}"):
        from_file(path, ("a", "b"), (["j1"], ["j2"]))


def test_site_not_in_the_model():
    from dualarm.robot.model import DEFAULT_MODEL_FILE, from_file

    with pytest.raises(ModelError, match=r"site 'left_tcpp' \(arm 1\) not found in model "
                                         r"'two_panda\.xml'; its sites are: .*left_tcp"):
        from_file(DEFAULT_MODEL_FILE, ("left_tcpp", "right_tcp"), _joints())


def test_joint_not_in_the_model():
    from dualarm.robot.model import DEFAULT_MODEL_FILE, from_file

    left, right = _joints()
    with pytest.raises(ModelError, match=r"joint 'left_joint8' \(arm 1\) not found in model "
                                         r"'two_panda\.xml'; its joints are: left_joint1"):
        from_file(DEFAULT_MODEL_FILE, ("left_tcp", "right_tcp"),
                  (left[:-1] + ("left_joint8",), right))


ROBOT_CASES = [
    ("limits-inconsistent", lambda: ik.make_limits([0.0, 1.0], [0.0, 2.0], [1.0, 1.0]),
     r"q_min must be < q_max; violated at joints \[0\] \(q_min \[0\.0\], q_max \[0\.0\]\)"),
    ("limits-nan", lambda: ik.make_limits([0.0, NAN], [1.0, 2.0], [1.0, 1.0]),
     r"joint limits must be finite, got q_min=\[0\.0, nan\]"),
    ("frame-task-arm", lambda: FrameTask(arm=3, position=(0.0, 0.0, 0.0)),
     r"FrameTask\.arm must be 1 or 2, got 3"),
    ("ik-solver", lambda: ik.IKConfig(solver="nope"),
     r"unknown or unavailable QP solver 'nope' \(installed: .*daqp"),
    ("ik-collision-band", lambda: ik.IKConfig(collision_detection=0.01, collision_margin=0.02),
     r"collision_detection \(0\.01 m\) must exceed collision_margin \(0\.02 m\)"),
    ("ik-collision-equal", lambda: ik.IKConfig(collision_detection=0.02, collision_margin=0.02),
     r"collision_detection \(0\.02 m\) must exceed collision_margin \(0\.02 m\)"),
    ("acceleration-limit", lambda: JointAccelerationLimit(a_max=-1),
     r"a_max must be finite and > 0 rad/s\^2, got -1"),
]


@pytest.mark.parametrize(("call", "pattern"), [c[1:] for c in ROBOT_CASES],
                         ids=[c[0] for c in ROBOT_CASES])
def test_robot_controller_pieces(call, pattern):
    with pytest.raises(InvalidInputError, match=pattern):
        call()


# ------------------------------------------------------------------- the command line
def test_cli_robot_toml_given_to_simulate(capsys, tmp_path):
    line = cli_error(capsys, ["simulate", str(EXAMPLES / "robot_mating.toml"),
                              "--out", str(tmp_path / "o")])
    assert "robot_mating.toml looks like a robot experiment file" in line
    assert "run it with `dualarm robot`" in line


def test_cli_sweep_toml_given_to_simulate(capsys, tmp_path):
    line = cli_error(capsys, ["simulate", str(EXAMPLES / "sweep_quick.toml"),
                              "--out", str(tmp_path / "o")])
    assert "looks like a sweep file" in line and "run it with `dualarm sweep`" in line


def test_cli_taskspace_toml_given_to_robot(capsys, tmp_path):
    line = cli_error(capsys, ["robot", str(EXAMPLES / "pose_asymmetric.toml"),
                              "--out", str(tmp_path / "o")])
    assert "pose_asymmetric.toml is a task-space scenario (it has 'plant')" in line
    assert "run it with `dualarm simulate`" in line


@pytest.mark.parametrize("command", ["simulate", "robot"])
def test_cli_out_under_a_regular_file(capsys, tmp_path, command):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    example = "planar_barrier.toml" if command == "simulate" else "robot_mating.toml"
    line = cli_error(capsys, [command, str(EXAMPLES / example), "--out",
                              str(blocker / "sub")])
    assert f"--out '{blocker / 'sub'}' cannot be created: '{blocker}' is a file" in line
    assert "give a directory" in line


def test_cli_bad_robot_toml(capsys, tmp_path):
    bad = tmp_path / "dyn.toml"
    bad.write_text('mode = "dynamic"\nrate_hz = 300.0\nphysics_dt = 0.001\n')
    line = cli_error(capsys, ["robot", str(bad), "--out", str(tmp_path / "o")])
    assert "must be a whole number of physics steps of 0.001 s" in line


@pytest.mark.parametrize(("text", "needle"), [
    ('plant = "points"\n[initial]\np1 = [0.0]\np2 = [1.0]\n[target]\np = [0.0]\n'
     '[law.translation]\nkind = "barier"\n', "did you mean 'barrier'?"),
    ('plant = "points"\nduraton = 1.0\n[initial]\np1 = [0.0]\np2 = [1.0]\n[target]\n'
     'p = [0.0]\n', "unknown key 'duraton'; did you mean 'duration'?"),
    ('plant = "points"\n[initial\n', "not valid TOML"),
])
def test_cli_bad_scenario_file(capsys, tmp_path, text, needle):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    assert needle in cli_error(capsys, ["simulate", str(bad), "--out", str(tmp_path / "o")])


def test_cli_missing_scenario_file(capsys, tmp_path):
    missing = tmp_path / "missing.toml"
    line = cli_error(capsys, ["simulate", str(missing)])
    assert f"scenario file not found: {missing}" in line


# ------------------------------------------------------------------- sweep files
SWEEP_BASE = """
[base]
plant = "points"
duration = 0.05
[base.initial]
p1 = [1.0, 0.0]
p2 = [0.0, 0.2]
[base.target]
p = [0.0, 0.0]
"""


def sweep_file(tmp_path: Path, random: str, tasks: int = 2) -> Path:
    path = tmp_path / f"sweep{tasks}.toml"
    path.write_text(f'name = "t"\ntasks = {tasks}\nchunk_size = 1\ndt = 1e-3\n[grid]\n'
                    f'law = ["symmetric"]\n[random]\n{random}\n' + SWEEP_BASE)
    return path


@pytest.mark.parametrize(("random", "needle"), [
    ('"initial.p1" = {uniform = [0.0, 1.0], normal = [0.0, 1.0]}',
     "invalid 'random.initial.p1': a distribution needs exactly one of uniform = [lo, hi], "
     "normal = [mean, std], choice = [...], rotation = max_angle; got ['uniform', 'normal']"),
    ('"relative.kr" = {uniform = [2.0, 1.0]}',
     "invalid 'random.relative.kr': uniform needs lo <= hi, got [2.0, 1.0]"),
    ('"relative.kr" = {uniform = [0.5, inf]}',
     "invalid 'random.relative.kr': uniform needs finite numbers with a finite range hi - lo, "
     "got [0.5, inf]"),
    ('"initial.p1" = {normal = [[1.0, nan], [0.1, 0.1]]}',
     "invalid 'random.initial.p1': normal needs finite numbers, got [[1.0, nan], [0.1, 0.1]]"),
    ('"relative.kr" = {unifrom = [1.0, 2.0]}',
     "unknown key 'random.relative.kr.unifrom'; did you mean 'uniform'? (valid keys here: "
     "uniform, normal, choice, rotation)"),
])
def test_cli_bad_sweep_file(capsys, tmp_path, random, needle):
    path = sweep_file(tmp_path, random)
    assert needle in cli_error(capsys, ["sweep", str(path), "--out", str(tmp_path / "o")])


def test_cli_unknown_random_path(capsys, tmp_path):
    pytest.importorskip("pyarrow")
    path = sweep_file(tmp_path, '"relative.krr" = {uniform = [1.0, 2.0]}')
    line = cli_error(capsys, ["sweep", str(path), "--out", str(tmp_path / "o")])
    assert "unknown key 'relative.krr'; did you mean 'kr'?" in line
    assert not (tmp_path / "o" / "sweep.json").exists()  # refused before any work


def test_cli_changed_sweep_in_an_existing_out(capsys, tmp_path):
    pytest.importorskip("pyarrow")
    random = '"initial.p1" = {uniform = [[0.7, -0.3], [1.3, 0.3]]}'
    out = tmp_path / "o"
    main(["sweep", str(sweep_file(tmp_path, random, tasks=2)), "--out", str(out),
          "--no-figure"])
    line = cli_error(capsys, ["sweep", str(sweep_file(tmp_path, random, tasks=3)),
                              "--out", str(out), "--no-figure"])
    assert f"'{out}' holds a different sweep (the sweep file or an option such as --tasks " \
        "changed)" in line
    assert "use a new --out or pass --fresh" in line


def test_numpy_arrays_are_accepted_where_lists_are():
    """The checks above reject bad values, not numpy input (a guard against over-checking)."""
    pb = points(p1=np.array([0.0, 0.0]), p2=np.array([1.0, 0.0]))
    assert pb.dim == 2


@pytest.mark.parametrize("stored", ["sweep-0", None])
def test_cli_sweep_of_another_version_in_an_existing_out(capsys, tmp_path, stored):
    """A folder another version of dualarm wrote (another sweep format, or a manifest from
    before the format was recorded) is not blamed on a changed sweep file."""
    pytest.importorskip("pyarrow")
    import json

    random = '"initial.p1" = {uniform = [[0.7, -0.3], [1.3, 0.3]]}'
    out = tmp_path / "o"
    path = sweep_file(tmp_path, random, tasks=2)
    main(["sweep", str(path), "--out", str(out), "--no-figure"])
    manifest = json.loads((out / "sweep.json").read_text())
    assert manifest["format"].startswith("sweep-")
    manifest["hash"] = "0" * 64  # as the hash of another format would differ
    if stored is None:
        del manifest["format"]
    else:
        manifest["format"] = stored
    (out / "sweep.json").write_text(json.dumps(manifest))
    line = cli_error(capsys, ["sweep", str(path), "--out", str(out), "--no-figure"])
    if stored is None:
        assert ("(the sweep file or an option such as --tasks changed, or an earlier version "
                "of dualarm wrote it)") in line
    else:
        assert "(written in sweep format sweep-0; this version of dualarm writes sweep-" in line
    assert "use a new --out or pass --fresh" in line


def test_huge_quaternions_are_normalised_not_zeroed():
    """Components whose squares overflow are scaled first: the direction is kept (it was
    stored as a zero quaternion by the API, refused with the zeroed value by a file)."""
    pb = frames(q1=[1e300, 1e300, 0.0, 0.0])
    np.testing.assert_allclose(pb.q1, [2 ** -0.5, 2 ** -0.5, 0.0, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(da.RelativeFeedback(q_rd=(1e300, 1e300, 0.0, 0.0)).q_rd,
                               [2 ** -0.5, 2 ** -0.5, 0.0, 0.0], rtol=0, atol=1e-15)
    from dualarm.validation import check_quaternion
    np.testing.assert_allclose(check_quaternion("q", [0.0, -1e200, 0.0, 1e200]),
                               [0.0, -(2 ** -0.5), 0.0, 2 ** -0.5], rtol=0, atol=1e-15)


def test_per_component_relative_gain_from_a_scenario_file():
    """``kr`` per component in a file, as RelativeFeedback takes it (the docs say so; the
    file's schema took a scalar only)."""
    pb = parse_scenario(scenario(FRAMES, relative__kr=[1.0, 2.0, 3.0, 0.5, 0.5, 0.5])).problem()
    np.testing.assert_array_equal(pb.relative.kr, [1.0, 2.0, 3.0, 0.5, 0.5, 0.5])
    with pytest.raises(ScenarioError, match=r"relative\.kr must be a scalar or 6 numbers for "
                                            r"plant 'frames', got 2"):
        parse_scenario(scenario(FRAMES, relative__kr=[1.0, 2.0]))


def test_python_values_in_a_scenario_dict_are_accepted():
    """Tuples, numpy arrays and numpy flags from Python code still validate (only flags and
    strings where numbers go, and numbers or strings where flags go, are refused)."""
    data = scenario(FRAMES, initial__p1=(0.0, 0.0, 0.0), initial__p2=np.array([1.0, 0.0, 0.0]),
                    exact_rotation=np.True_, gains__kp=np.float64(2.0), duration=3)
    sc = parse_scenario(data)
    assert sc.exact_rotation is True and sc.duration == 3.0 and sc.gains.kp == 2.0
    from dualarm.experiments.robot import parse_experiment

    exp = parse_experiment({"start": {"q0": np.zeros(14)}, "ik": {"hierarchical": np.False_}})
    assert exp.ik.hierarchical is False and len(exp.start.q0) == 14
