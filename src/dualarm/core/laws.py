"""Compiled cooperation-law primitives: rate, Lyapunov term and discrete step of each kind.

A law is given by its kind and parameters as plain scalars (the same numbers that
:class:`dualarm.core.types.LAW` records and :mod:`dualarm.laws` objects hold):

* ``FIXED``: ``alpha`` constant (symmetric 1/2, master-slave 1 or 0, any constant); state
  ``z = alpha``;
* ``ASYMMETRIC`` (laws 1, 3): ``alpha_dot = gamma s``, ``s = c - (alpha - 1/2) d``; ``z = alpha``;
  Lyapunov term ``(alpha - 1/2)^2 / (2 gamma)``;
* ``BARRIER`` (laws 2, 4): ``alpha_dot = gamma alpha (1 - alpha) s`` integrated in
  ``z = logit(alpha)``, where it is exactly ``z_dot = gamma s`` and ``alpha = sigmoid(z)`` is in
  ``(0, 1)`` for any step; term ``-log(4 alpha (1 - alpha)) / (2 gamma)``, evaluated from ``z``
  overflow-free.

``d = k + |c|`` for the translation laws (``use_abs``), ``d = k`` for the rotation laws;
``c = e_p . p_rd`` or ``eps_e . omega_rd``.

Discrete step (zero-order hold, ``c`` frozen over ``dt``): the exact exponential solution for
the asymmetric kind, one backward-Euler step in ``z`` (safeguarded Newton: bracketed, with
bisection when Newton leaves the bracket; unconditionally stable and monotone) for the
barrier kind. Explicit Euler is never used: it diverges once
``gamma d dt > 2``.
"""

from __future__ import annotations

import math

from dualarm.core.elementary import exp_neg, log1p_unit
from dualarm.core.jit import jit

FIXED, ASYMMETRIC, BARRIER = 0, 1, 2


@jit(inline="always")
def sigmoid(z):  # type: ignore[no-untyped-def]
    """``1 / (1 + exp(-z))`` without overflow."""
    if z >= 0.0:
        return 1.0 / (1.0 + math.exp(-z))
    e = math.exp(z)
    return e / (1.0 + e)


@jit(inline="always")
def sigmoid_callfree(z):  # type: ignore[no-untyped-def]
    """:func:`sigmoid` without library calls (:func:`~dualarm.core.elementary.exp_neg`).

    For the vectorised lane kernel (:mod:`dualarm.core.lanes`); within 2 ulp of
    :func:`sigmoid`, which stays the one-scenario kernel's (the C library's ``exp`` is
    faster one value at a time).
    """
    e = exp_neg(abs(z))
    # the numerator chosen first: one division per lane, not one per branch
    return (1.0 if z >= 0.0 else e) / (1.0 + e)


@jit
def logit(a):  # type: ignore[no-untyped-def]
    """``log(a / (1 - a))`` for ``a`` in ``(0, 1)``."""
    return math.log(a) - math.log1p(-a)


@jit(inline="always")
def alpha_of(kind, z, callfree=False):  # type: ignore[no-untyped-def]
    """Cooperation parameter from the law state ``z`` (``callfree``: the lane kernel's form)."""
    if kind == BARRIER:
        return sigmoid_callfree(z) if callfree else sigmoid(z)
    return z


@jit
def state_of(kind, alpha):  # type: ignore[no-untyped-def]
    """Law state ``z`` of a cooperation parameter (``logit`` for the barrier kind)."""
    return logit(alpha) if kind == BARRIER else alpha


@jit(inline="always")
def damping(k, use_abs, c):  # type: ignore[no-untyped-def]
    """``d = k + |c|`` (translation laws) or ``k`` (rotation laws)."""
    return k + abs(c) if use_abs else k


@jit(inline="always")
def z_rate_at(kind, gamma, k, use_abs, alpha, c):  # type: ignore[no-untyped-def]
    """``z_dot`` (1/s) at the cooperation parameter ``alpha``: ``gamma (c - (alpha - 1/2) d)``.

    (0 for fixed laws.) The integrators pass the ``alpha`` they already evaluated.
    """
    if kind == FIXED:
        return 0.0
    return gamma * (c - (alpha - 0.5) * damping(k, use_abs, c))


@jit
def z_rate(kind, gamma, k, use_abs, z, c):  # type: ignore[no-untyped-def]
    """``z_dot`` (1/s) at the law state ``z``."""
    return z_rate_at(kind, gamma, k, use_abs, alpha_of(kind, z), c)


@jit
def alpha_rate(kind, gamma, k, use_abs, z, c):  # type: ignore[no-untyped-def]
    """``alpha_dot`` of the paper's law (1/s)."""
    r = z_rate(kind, gamma, k, use_abs, z, c)
    if kind == BARRIER:
        a = sigmoid(z)
        return a * (1.0 - a) * r
    return r


@jit(inline="always")
def lyapunov(kind, gamma, z, callfree=False):  # type: ignore[no-untyped-def]
    """The law's Lyapunov term, divided by gamma (0 for fixed laws).

    Barrier: ``1/2 (softplus(z) + softplus(-z)) - log 2 = |z|/2 + log((1 + exp(-|z|)) / 2)``,
    which is 0 at ``z = 0`` with an error of order ``eps |z|`` (``log1p``/``expm1``: no
    cancellation against ``log 2``); rounding below 0 is clipped (``V >= 0``). ``callfree``:
    the same without library calls, for the lane kernel.
    """
    if kind == ASYMMETRIC:
        return 0.5 * (z - 0.5) ** 2 / gamma
    if kind == BARRIER:
        az = abs(z)
        if callfree:
            t = log1p_unit(0.5 * (exp_neg(az) - 1.0))
        else:
            t = math.log1p(0.5 * math.expm1(-az))
        return max(0.5 * az + t, 0.0) / gamma
    return 0.0


@jit
def lyapunov_rate_expected(kind, k, use_abs, z, c):  # type: ignore[no-untyped-def]
    """The law's part of ``V_dot`` in the proofs: ``-d (alpha - 1/2)^2`` (0 if fixed)."""
    if kind == FIXED:
        return 0.0
    a = alpha_of(kind, z)
    return -damping(k, use_abs, c) * (a - 0.5) ** 2


@jit
def step(kind, gamma, k, use_abs, z, c, dt):  # type: ignore[no-untyped-def]
    """Advance ``z`` by ``dt`` (s) holding ``c`` (zero-order hold)."""
    if kind == FIXED:
        return z
    d = damping(k, use_abs, c)
    if kind == ASYMMETRIC:
        # exact solution of alpha' = gamma (c - (alpha - 1/2) d) for frozen c
        gd = gamma * d * dt
        gain = -math.expm1(-gd) / d if gd > 1e-12 else gamma * dt
        return 0.5 + (z - 0.5) * math.exp(-gd) + c * gain
    # barrier: the root y of g(y) = y - z - h (c - (sigmoid(y) - 1/2) d), h = gamma dt.
    # g is strictly increasing with g(lo) <= 0 <= g(hi): safeguarded Newton, the bracket
    # shrunk at every iterate and a bisection whenever Newton leaves it (plain Newton
    # cycles once h d is large, e.g. h d = 16 from logit(1/4)).
    h = gamma * dt
    lo = z + h * (c - 0.5 * d)
    hi = z + h * (c + 0.5 * d)
    y = min(max(z + h * (c - (sigmoid(z) - 0.5) * d), lo), hi)
    for _ in range(200):
        a = sigmoid(y)
        g = y - z - h * (c - (a - 0.5) * d)
        newton = g / (1.0 + h * d * a * (1.0 - a))
        if abs(newton) <= 1e-13 * (1.0 + abs(y)):  # converged: a last Newton step
            return y - newton
        if g > 0.0:
            hi = y
        else:
            lo = y
        y_new = y - newton
        y = y_new if lo < y_new < hi else 0.5 * (lo + hi)
    return y
