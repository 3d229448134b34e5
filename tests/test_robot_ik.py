"""The former fused joint-velocity QP (tests/fused_qp.py, a test oracle) and IKConfig."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from dualarm.control.config import IKConfig, make_limits
from dualarm.errors import InvalidInputError, SolverError
from dualarm.robot.kinematics import Kinematics, cooperative_state
from dualarm.robot.model import load_default
from tests.fused_qp import (
    IKProblem,
    IKWorkspace,
    build_problem,
    damping_objective,
    posture_objective,
    solve_problem,
    solve_velocity,
    task_objective,
    velocity_box,
)

N = 14


def _random(seed, scale=0.05):
    rng = np.random.default_rng(seed)
    j_r = rng.standard_normal((6, N)) * 0.5
    j_a = rng.standard_normal((6, N)) * 0.5
    v_rd = rng.standard_normal(6) * scale
    v_a = rng.standard_normal(6) * scale
    lim = make_limits(-np.full(N, 2.0), np.full(N, 2.0), np.full(N, 1.0))
    q = rng.uniform(-1.9, 1.9, N)
    return j_r, v_rd, j_a, v_a, q, lim


@pytest.mark.parametrize("seed", range(6))
def test_assembly_equals_sum_of_objectives_and_box(seed):
    j_r, v_rd, j_a, v_a, q, lim = _random(seed)
    q_home = np.zeros(N)
    cfg = IKConfig(posture_weight=1e-3, posture_gain=2.0, limit_gain=0.5)
    p = build_problem(j_r, v_rd, j_a, v_a, q, lim, 0.01, cfg, q_home)
    ref = (task_objective(j_r, v_rd, cfg.relative_weight)
           + task_objective(j_a, v_a, cfg.absolute_weight)
           + damping_objective(N, cfg.damping)
           + posture_objective(q, q_home, cfg.posture_gain, cfg.posture_weight))
    np.testing.assert_allclose(p.H, ref.H, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(p.c, ref.c, rtol=1e-13, atol=1e-14)
    box = velocity_box(q, lim, 0.01, 0.5)
    np.testing.assert_array_equal(p.lower, box.lower)
    np.testing.assert_array_equal(p.upper, box.upper)


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("scale", [0.01, 3.0])  # no bound active / many bounds active
@pytest.mark.parametrize("hard", [False, True])
def test_solution_matches_quadprog(seed, scale, hard):
    j_r, v_rd, j_a, v_a, q, lim = _random(seed, scale)
    cfg = IKConfig(hard_relative=hard)
    p = build_problem(j_r, v_rd, j_a, v_a, q, lim, 0.01, cfg)
    ref = qpsolvers.solve_problem(p.to_qpsolvers(), solver="quadprog")
    if not ref.found:
        with pytest.raises(SolverError):
            solve_problem(p)
        return
    sol = solve_problem(p)
    np.testing.assert_allclose(sol.qdot, ref.x, atol=1e-7)
    assert np.all(sol.qdot >= p.lower) and np.all(sol.qdot <= p.upper)
    # the unconstrained shortcut gives the same optimum as DAQP; H has a 2-D near-null space
    # (eigenvalue = damping 1e-6, condition ~1e9), so agreement is ~1e-8, not 1e-15
    sol2 = solve_problem(p, unconstrained=False)
    np.testing.assert_allclose(sol.qdot, sol2.qdot, atol=1e-7)


def test_inputs_not_mutated_and_workspace_stateless():
    j_r, v_rd, j_a, v_a, q, lim = _random(3, 0.5)
    args = [a.copy() for a in (j_r, v_rd, j_a, v_a, q)]
    ws = IKWorkspace(N)
    s1 = solve_velocity(j_r, v_rd, j_a, v_a, q, lim, 0.01, workspace=ws)
    solve_velocity(*_random(4, 2.0)[:5], lim, 0.01, workspace=ws)  # dirty the workspace
    s2 = solve_velocity(j_r, v_rd, j_a, v_a, q, lim, 0.01, workspace=ws)
    np.testing.assert_array_equal(s1.qdot, s2.qdot)
    for a, b in zip(args, (j_r, v_rd, j_a, v_a, q), strict=True):
        np.testing.assert_array_equal(a, b)


def test_box_keeps_next_configuration_inside_limits():
    rng = np.random.default_rng(11)
    lim = make_limits(-np.ones(N), np.ones(N), np.full(N, 3.0))
    for _ in range(200):
        q = rng.uniform(-1.0, 1.0, N)
        q[rng.integers(N)] = rng.choice([-1.0, 1.0])  # exactly at a limit
        dt = float(rng.choice([1e-3, 1e-2, 0.1]))
        box = velocity_box(q, lim, dt, 1.0)
        for qd in (box.lower, box.upper):
            q_next = q + qd * dt
            assert np.all(q_next >= lim.q_min - 1e-15) and np.all(q_next <= lim.q_max + 1e-15)
        assert np.all(box.lower <= box.upper)


def test_failures_raise_solver_error_with_problem():
    j_r, v_rd, j_a, v_a, q, lim = _random(0)
    p = build_problem(j_r, v_rd, j_a, v_a, q, lim, 0.01)
    bad = IKProblem(p.H, p.c, p.upper + 1.0, p.lower - 1.0, p.A, p.b)  # lower > upper
    with pytest.raises(SolverError) as exc:
        solve_problem(bad)
    assert isinstance(exc.value.problem, IKProblem)
    np.testing.assert_array_equal(exc.value.problem.lower, bad.lower)
    nan_h = p.H.copy()
    nan_h[0, 0] = np.nan
    with pytest.raises(SolverError, match="non-finite"):
        solve_problem(IKProblem(nan_h, p.c, p.lower, p.upper, p.A, p.b))
    tiny = make_limits(lim.q_min, lim.q_max, np.full(N, 1e-6))
    with pytest.raises(SolverError, match="infeasible") as exc:
        solve_velocity(j_r, v_rd, j_a, v_a, q, tiny, 0.01, IKConfig(hard_relative=True))
    assert exc.value.problem.A.shape == (6, N)


def test_validation():
    with pytest.raises(InvalidInputError, match="q_min must be < q_max"):
        make_limits(np.ones(3), np.zeros(3), np.ones(3))
    with pytest.raises(InvalidInputError, match="v_max"):
        make_limits(np.zeros(3), np.ones(3), np.zeros(3))
    with pytest.raises(InvalidInputError, match="limit_gain"):
        IKConfig(limit_gain=1.5)
    with pytest.raises(InvalidInputError, match="damping"):
        IKConfig(damping=-1.0)
    j_r, v_rd, j_a, v_a, q, lim = _random(0)
    with pytest.raises(InvalidInputError, match="dt"):
        solve_velocity(j_r, v_rd, j_a, v_a, q, lim, 0.0)
    with pytest.raises(InvalidInputError, match="q_home"):
        solve_velocity(j_r, v_rd, j_a, v_a, q, lim, 0.01, IKConfig(posture_weight=1.0))


def test_soft_relative_task_residual_on_robot():
    """The numbers behind the soft-task choice, on the default model at random states."""
    dm = load_default()
    kin = Kinematics(dm)
    lim = make_limits(dm.q_min, dm.q_max, dm.v_max)
    rng = np.random.default_rng(5)
    worst_r = worst_a = 0.0
    for _ in range(50):
        q = np.clip(dm.q_home + rng.uniform(-0.5, 0.5, N), dm.q_min + 0.1, dm.q_max - 0.1)
        cs = cooperative_state(kin.update(q))
        v_rd = rng.standard_normal(6) * 0.05
        v_a = rng.standard_normal(6) * 0.05
        sol = solve_velocity(cs.J_r, v_rd, cs.J_a, v_a, q, lim, 0.002)
        if sol.n_at_bound:
            continue
        worst_r = max(worst_r, np.linalg.norm(cs.J_r @ sol.qdot - v_rd) / np.linalg.norm(v_rd))
        worst_a = max(worst_a, np.linalg.norm(cs.J_a @ sol.qdot - v_a) / np.linalg.norm(v_a))
    # both tasks met to ~1e-4 relative (damping 1e-6 / (w sigma_min^2)); relative better
    assert worst_r < 1e-4 and worst_a < 1e-3, (worst_r, worst_a)
