"""NullSpacePostureTask on arms of unequal length, against a numpy reference projector."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from dualarm.control.tasks import NullSpacePostureTask


def _ctx(na: int, nb: int, rng: np.random.Generator, rank_a: int = 6) -> Any:
    """A tick context stub: arms ``0:na`` and ``na:na+nb``, a random relative Jacobian."""
    n = na + nb
    J_r = rng.standard_normal((6, n))
    if rank_a < 6:  # arm 1 singular: its 6 x na block of rank rank_a
        J_r[:, :na] = rng.standard_normal((6, rank_a)) @ rng.standard_normal((rank_a, na))
    dm = SimpleNamespace(q_home=rng.standard_normal(n),
                         arm_slices=(slice(0, na), slice(na, n)))
    return SimpleNamespace(dm=dm, n=n, J_r=J_r, q=rng.standard_normal(n))


def _reference(ctx: Any, mu: float) -> np.ndarray:
    """``diag(N_1, N_2)``, ``N_i = I - J_i^T (J_i J_i^T + mu I)^-1 J_i`` (module docstring)."""
    N = np.zeros((ctx.n, ctx.n))
    for sl in ctx.dm.arm_slices:
        J = ctx.J_r[:, sl]
        N[sl, sl] = np.eye(J.shape[1]) - J.T @ np.linalg.solve(J @ J.T + mu * np.eye(6), J)
        # the docstring's second form, mu (J^T J + mu I)^-1
        alt = mu * np.linalg.inv(J.T @ J + mu * np.eye(J.shape[1]))
        np.testing.assert_allclose(N[sl, sl], alt, rtol=0, atol=1e-8)
    return N


@pytest.mark.parametrize("na, nb, rank_a", [(6, 7, 6), (7, 6, 6), (6, 7, 4), (7, 7, 6),
                                            (3, 9, 3)])
def test_projector_and_target_match_numpy(na: int, nb: int, rank_a: int) -> None:
    rng = np.random.default_rng(100 * na + 10 * nb + rank_a)
    ctx = _ctx(na, nb, rng, rank_a)
    task = NullSpacePostureTask(gain=2.0, weight=3e-3, damping=1e-3)
    N = _reference(ctx, task.damping)
    v_ref = task.gain * N @ (ctx.dm.q_home - ctx.q)
    n_var = ctx.n + 2  # two cooperation variables: their columns stay zero
    J, v = np.full((ctx.n, n_var), 9.0), np.full(ctx.n, 9.0)
    task.fill(ctx, J, v)
    np.testing.assert_allclose(J[:, :ctx.n], N, rtol=0, atol=1e-10)
    assert not J[:, ctx.n:].any()
    assert not J[:na, na:ctx.n].any() and not J[na:, :na].any()  # block diagonal
    np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-10)
    # the weighted QP: H += w N, c -= w N k (q_t - q)
    H0, c0 = rng.standard_normal((n_var, n_var)), rng.standard_normal(n_var)
    H, c = H0.copy(), c0.copy()
    task.add_weighted(ctx, J, v, H, c)
    np.testing.assert_allclose(H[:ctx.n, :ctx.n] - H0[:ctx.n, :ctx.n], task.weight * N,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(c[:ctx.n] - c0[:ctx.n], -task.weight * v_ref, rtol=0,
                               atol=1e-12)
    assert np.array_equal(H[ctx.n:], H0[ctx.n:]) and np.array_equal(c[ctx.n:], c0[ctx.n:])
    # the default target is the model's home; an explicit one is used as given
    qt = tuple(rng.standard_normal(ctx.n))
    other = NullSpacePostureTask(gain=2.0, weight=3e-3, damping=1e-3, target_q=qt)
    other.fill(ctx, J, v)
    np.testing.assert_allclose(v, task.gain * N @ (np.array(qt) - ctx.q), rtol=0, atol=1e-10)


@pytest.mark.parametrize("arm", [0, 1])
def test_non_finite_jacobian_gives_zero_rows(arm: int) -> None:
    ctx = _ctx(6, 7, np.random.default_rng(5))
    ctx.J_r[2, 3 if arm == 0 else 9] = np.nan
    J, v = np.full((13, 13), 9.0), np.full(13, 9.0)
    H, c = np.eye(13), np.ones(13)
    NullSpacePostureTask().add_weighted(ctx, J, v, H, c)
    assert not J.any() and not v.any()
    assert np.array_equal(H, np.eye(13)) and np.array_equal(c, np.ones(13))
