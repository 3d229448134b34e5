"""The compiled dense solvers of the joint-velocity QP (dualarm.control.linalg)."""

from __future__ import annotations

import numpy as np

from dualarm.control.linalg import cholesky, cholesky_solve, equality_solve


def _spd(rng: np.random.Generator, n: int) -> np.ndarray:
    a = rng.standard_normal((n + 2, n))
    return a.T @ a + 1e-3 * np.eye(n)


def test_cholesky_modes_and_in_place() -> None:
    rng = np.random.default_rng(1)
    H = _spd(rng, 7)
    L = np.zeros((9, 9))  # only the leading 7 x 7 block is used
    assert cholesky(H, L, 7, 0.0)
    np.testing.assert_allclose(np.tril(L[:7, :7]), np.linalg.cholesky(H), rtol=1e-12,
                               atol=1e-12)
    assert not L[7:].any() and not L[:, 7:].any()
    S = H.copy()
    assert cholesky(S, S, 7, 1e-12)  # in place: the same numbers, bit for bit
    assert np.array_equal(np.tril(S), np.tril(L[:7, :7]))
    # a pivot of 1e-14: above the absolute 1e-300, below the relative 1e-12 (1 + H_jj)
    D = np.diag([1.0, 1e-14])
    assert cholesky(D, np.zeros((2, 2)), 2, 0.0)
    assert not cholesky(D, np.zeros((2, 2)), 2, 1e-12)
    assert not cholesky(np.diag([1.0, np.nan]), np.zeros((2, 2)), 2, 0.0)
    assert not cholesky(np.diag([1.0, -1.0]), np.zeros((2, 2)), 2, 1e-12)


def test_solvers_match_the_kkt_system() -> None:
    rng = np.random.default_rng(2)
    n, m = 8, 3
    H, c = _spd(rng, n), rng.standard_normal(n)
    E = np.zeros((5, n))  # rows beyond m are ignored
    E[:m] = rng.standard_normal((m, n))
    xp = rng.standard_normal(n)
    box = np.full(n, 1e9)
    L, Y, S, x = np.zeros((n, n)), np.zeros((5, n)), np.zeros((5, 5)), np.zeros(n)
    assert cholesky_solve(H, c, -box, box, L, x)
    np.testing.assert_allclose(x, np.linalg.solve(H, -c), rtol=1e-9, atol=1e-12)
    assert equality_solve(H, c, E, m, -box, box, xp, L, Y, S, x)
    kkt = np.block([[H, E[:m].T], [E[:m], np.zeros((m, m))]])
    ref = np.linalg.solve(kkt, np.concatenate([-c, E[:m] @ xp]))[:n]
    np.testing.assert_allclose(x, ref, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(E[:m] @ x, E[:m] @ xp, rtol=1e-9, atol=1e-10)
    # a box that cuts the solution off, and dependent rows (the Schur complement's pivot)
    assert not equality_solve(H, c, E, m, -box, np.minimum(box, x - 1e-3), xp, L, Y, S, x)
    E[2] = 2.0 * E[0]
    assert not equality_solve(H, c, E, m, -box, box, xp, L, Y, S, x)
