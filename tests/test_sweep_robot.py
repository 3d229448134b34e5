"""Robot sweeps: columns, finite metrics, reproducible rows, the mink baseline, the summary."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("pyarrow")

from dualarm.errors import InvalidInputError, ScenarioError  # noqa: E402
from dualarm.frames import absolute_frame  # noqa: E402
from dualarm.rotations import quat_conj, quat_from_rotvec, quat_mul, quat_rotate  # noqa: E402
from dualarm.sweep import compute_chunk, parse_sweep, run_sweep  # noqa: E402
from dualarm.sweep.robot import check_config, run_one  # noqa: E402
from dualarm.sweep.sample import chunk_runs  # noqa: E402
from dualarm.sweep.summary import summarise  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

METRICS = ("position_iae", "position_settling", "position_final", "orientation_iae",
           "orientation_settling", "orientation_final", "relative_position_final",
           "relative_rotation_final", "alpha_p_min", "alpha_p_max", "alpha_p_final",
           "alpha_w_min", "alpha_w_max", "alpha_w_final", "c_p0", "c_w0", "V_monotone",
           "V_max_increase", "position_limit_fraction", "velocity_limit_fraction",
           "limit_hit", "closest_limit_rad", "clearance_min", "fallbacks", "diverged",
           "reached", "collision_free")
#: Must be finite in every run (settling may be NaN in a short run; alpha is NaN for mink).
FINITE = ("position_iae", "position_final", "orientation_iae", "orientation_final",
          "relative_position_final", "relative_rotation_final", "c_p0", "c_w0",
          "V_max_increase", "position_limit_fraction", "velocity_limit_fraction",
          "closest_limit_rad", "clearance_min")


def _sweep(laws: list[str], tasks: int = 2, duration: float = 1.5) -> tuple[Any, Any]:
    data = {
        "name": "robot_test", "kind": "robot", "tasks": tasks, "seed": 3, "chunk_size": 2,
        "base_file": "robot_mating.toml",
        "grid": {"law": laws},
        "random": {
            "duration": {"choice": [duration]},
            "goal.position": {"uniform": [[-0.1, -0.25, -0.1], [0.1, -0.05, 0.1]]},
            "goal.rotation": {"uniform": [[-0.3, -0.3, 0.0], [0.3, 0.3, 0.6]]},
            "mating.gap": {"uniform": [0.2, 0.3]},
            "start.spread": {"uniform": [0.1, 0.4]},
            "start.wrist_twist": {"uniform": [0.2, 0.8]},
        },
    }
    return parse_sweep(data, EXAMPLES)


def _rows(table: Any) -> list[dict[str, Any]]:
    return list(table.to_pylist())


def _same(a: Any, b: Any) -> bool:
    """Tables equal value for value (NaN equal to NaN, e.g. a run that never settles)."""
    ra, rb = _rows(a), _rows(b)
    return a.column_names == b.column_names and len(ra) == len(rb) and all(
        x[k] == y[k] or (isinstance(x[k], float) and math.isnan(x[k]) and math.isnan(y[k]))
        for x, y in zip(ra, rb, strict=True) for k in x)


def _check_rows(rows: list[dict[str, Any]]) -> None:
    for r in rows:
        for k in METRICS:
            assert k in r, k
        for k in FINITE:
            assert math.isfinite(r[k]), (r["law"], k, r[k])
        assert r["diverged"] is False
        assert r["fallbacks"] == 0
        assert r["collision_free"], (r["law"], r["clearance_min"])
        assert r["position_final"] < r["position_initial"]
        assert r["orientation_final"] < r["orientation_initial"]


def test_robot_sweep_columns_finite_and_reproducible(tmp_path: Path) -> None:
    spec, base = _sweep(["symmetric", "asymmetric"])
    a = run_sweep(spec, base, tmp_path / "a")
    b = run_sweep(spec, base, tmp_path / "b")
    assert a.table.num_rows == spec.n_runs == 4
    names = a.table.column_names
    for k in ("run_id", "task_id", "law", "variant", "goal.position[0]", "goal.rotation[2]",
              "mating.gap", "start.spread", "start.wrist_twist", *METRICS):
        assert k in names, k
    rows = _rows(a.table)
    _check_rows(rows)
    assert [r["law"] for r in rows] == ["symmetric", "asymmetric"] * 2
    sym = [r for r in rows if r["law"] == "symmetric"]
    assert all(r["alpha_p_min"] == r["alpha_p_max"] == 0.5 for r in sym)
    # the same task: the same start, goal and couplings for both laws
    assert rows[0]["c_p0"] == rows[1]["c_p0"] and rows[2]["c_w0"] == rows[3]["c_w0"]
    assert _same(a.table, b.table)
    # resumed: read back unchanged
    c = run_sweep(spec, base, tmp_path / "a")
    assert c.computed == [] and _same(c.table, a.table)


def test_run_needs_one_variant() -> None:
    spec, base = _sweep(["symmetric"])
    cfg = dict(chunk_runs(spec, base, 0)[0].config)
    assert check_config(cfg) == "symmetric"
    cfg["variants"] = ["symmetric", "barrier"]
    with pytest.raises(ScenarioError, match="one variant"):
        check_config(cfg)
    bad = dict(cfg, variants=["symmetric"], start={"spread": "wide"})
    with pytest.raises(ScenarioError, match="start.spread"):
        check_config(bad)


def test_missing_mink_is_one_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    from dualarm.sweep import mink_baseline

    monkeypatch.setitem(sys.modules, "mink", None)
    with pytest.raises(InvalidInputError, match=r"pip install 'dualarm\[bench\]'"):
        mink_baseline.require_mink()


def test_tool_goals_realise_absolute_goal_and_mating() -> None:
    from dualarm.sweep.mink_baseline import tool_goals

    p_d = np.array([0.4, -0.1, 0.5])
    q_d = quat_from_rotvec([0.2, -0.3, 0.9])
    o = np.array([0.02, 0.21, -0.03])
    q_rd = quat_from_rotvec([0.1, 0.4, -2.5])
    p1, q1, p2, q2 = tool_goals(p_d, q_d, o, q_rd)
    p_a, q_a = absolute_frame(p1, q1, p2, q2)
    np.testing.assert_allclose(p_a, p_d, atol=1e-12)
    np.testing.assert_allclose(abs(float(np.dot(q_a, q_d))), 1.0, atol=1e-12)
    np.testing.assert_allclose(quat_rotate(quat_conj(q1), p2 - p1), o, atol=1e-12)
    np.testing.assert_allclose(abs(float(np.dot(quat_mul(quat_conj(q1), q2), q_rd))), 1.0,
                               atol=1e-12)


def test_mink_baseline_and_summary() -> None:
    pytest.importorskip("mink")
    spec, base = _sweep(["symmetric", "asymmetric", "mink"], duration=2.0)
    runs = chunk_runs(spec, base, 0)
    assert check_config(runs[2].config) == "mink"
    table = compute_chunk(spec.model_dump_json(), base, 0)
    rows = _rows(table)
    _check_rows(rows)
    mink_rows = [r for r in rows if r["law"] == "mink"]
    assert len(mink_rows) == 2
    for r in mink_rows:
        assert math.isnan(r["alpha_p_min"]) and r["variant"] == "mink"
    # mink solves the same task: same start (same coupling), comparable IAE
    for i in range(0, len(rows), 3):
        sym, mink = rows[i], rows[i + 2]
        assert sym["task_id"] == mink["task_id"] and sym["c_p0"] == mink["c_p0"]
        assert 0.5 < mink["position_iae"] / sym["position_iae"] < 2.0
        assert 0.5 < mink["orientation_iae"] / sym["orientation_iae"] < 2.0
    # its absolute error decreases along the run
    _, _, rec = run_one(runs[2].config)
    e = rec.error_p
    assert np.all(np.isfinite(e)) and e[-1] < 0.3 * e[0]
    k = len(e) // 4
    assert e[k] < e[0] and e[2 * k] < e[k] and e[-1] < e[2 * k]
    assert rec.angle[-1] < 0.3 * rec.angle[0]
    summ = summarise(table, ["law"])
    laws = {s["law"]: s for s in summ}
    assert set(laws) == {"asymmetric", "mink"}
    for s in summ:
        assert s["tasks"] == 2 and s["diverged"] == 0
        assert math.isfinite(s["position_ratio_median"])
        assert math.isfinite(s["orientation_ratio_median"])
    assert math.isnan(laws["mink"]["alpha_p_min"])


def test_example_sweep_is_valid() -> None:
    from dualarm.sweep import load_sweep

    spec, base = load_sweep(EXAMPLES / "sweep_robot.toml")
    assert spec.kind == "robot" and spec.n_runs == 20
    for r in chunk_runs(spec, base, 0)[: spec.grid_size]:
        check_config(r.config)


def test_mink_costs_weigh_as_our_weights() -> None:
    """mink's QP term of a task is cost^2 |J qdot - v|^2: cost sqrt(w) is our weight w."""
    mink = pytest.importorskip("mink")
    from dualarm.robot.model import load_default
    from dualarm.sweep.mink_baseline import mink_cost
    from tests.fused_qp import task_objective

    dm = load_default()
    conf = mink.Configuration(dm.model, q=np.array(dm.qpos_home))
    s1, s2 = dm.site_names
    for w in (1.0, 1e3):
        task = mink.RelativeFrameTask(s2, "site", s1, "site", position_cost=mink_cost(w),
                                      orientation_cost=mink_cost(w), gain=0.5)
        task.set_target(mink.SE3.identity())
        jac = task.compute_jacobian(conf)
        ours = task_objective(jac, -0.5 * task.compute_error(conf), w)  # v = -gain e
        theirs = task.compute_qp_objective(conf)
        np.testing.assert_allclose(theirs.H, ours.H, rtol=1e-12, atol=1e-9 * w)
        np.testing.assert_allclose(theirs.c, ours.c, rtol=1e-12, atol=1e-9 * w)
        assert np.abs(ours.c).max() > 1e-3 * w  # a real error, not a zero target


def test_mink_reaches_the_goal_as_our_symmetric_split_does() -> None:
    """With our weights (relative 1e3 : absolute 1) mink ends as close to the goal as ours.

    With mink's cost set to the weight itself (1e6 : 1 in its QP) the absolute position
    stopped 1-5 mm short of the goal while ours converged (the mink baseline of the robot
    studies until 2026-12-15).
    """
    pytest.importorskip("mink")
    spec, base = _sweep(["symmetric", "mink"], duration=5.0)
    rows = _rows(compute_chunk(spec.model_dump_json(), base, 0))
    for i in range(0, len(rows), 2):
        sym, mk = rows[i], rows[i + 1]
        assert (sym["law"], mk["law"]) == ("symmetric", "mink")
        assert mk["reached"], mk
        assert mk["position_final"] < 1.5 * sym["position_final"], (mk, sym)
        assert 0.8 < mk["position_iae"] / sym["position_iae"] < 1.25
