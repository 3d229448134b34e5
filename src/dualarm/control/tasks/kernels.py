"""Small compiled helpers shared by the tasks and limits (in-place row and bound writes)."""

from __future__ import annotations

from numba import njit


@njit(cache=True, nogil=True)
def copy_rows(J, src, v, vsrc, n):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``J[:, :n] = src``, ``J[:, n:] = 0``, ``v = vsrc`` (a task's rows from a buffer)."""
    for i in range(J.shape[0]):
        for j in range(n):
            J[i, j] = src[i, j]
        for j in range(n, J.shape[1]):
            J[i, j] = 0.0
        v[i] = vsrc[i]


@njit(cache=True, nogil=True)
def position_box(q, q_min, q_max, k, lower, upper):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``lower = max(lower, k (q_min - q))``, ``upper = min(upper, k (q_max - q))``."""
    for j in range(q.shape[0]):
        lower[j] = max(lower[j], k * (q_min[j] - q[j]))
        upper[j] = min(upper[j], k * (q_max[j] - q[j]))


@njit(cache=True, nogil=True)
def symmetric_box(v_max, lower, upper):  # type: ignore[no-untyped-def]  # pragma: no cover
    """``lower = max(lower, -v_max)``, ``upper = min(upper, v_max)``."""
    for j in range(v_max.shape[0]):
        lower[j] = max(lower[j], -v_max[j])
        upper[j] = min(upper[j], v_max[j])
