"""The lane kernel's call-free ``exp(-x)`` and ``log(1 + u)`` against the C library's."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualarm.core.elementary import exp_neg, log1p_unit


def _ulps(got: float, want: float) -> float:
    """``|got - want|`` in units of the spacing of floats at ``want`` (subnormal included)."""
    return abs(got - want) / float(np.spacing(want))


def test_exp_neg_within_two_ulp_over_its_whole_range() -> None:
    rng = np.random.default_rng(7)
    xs = np.concatenate([
        rng.uniform(0.0, 1.0, 3000), rng.uniform(0.0, 40.0, 3000),
        rng.uniform(700.0, 708.39, 500),  # results near the smallest normal number
        [0.0, 1e-300, 5e-324, 0.5 * math.log(2.0), math.log(2.0), 1.0, 36.7, 708.3964],
    ])
    worst = max(_ulps(exp_neg(float(x)), math.exp(-float(x))) for x in xs)
    assert worst <= 2.0, worst
    # the bits of n: every 2^-n of the range, n = 0 ... 1022 (x = n ln 2 exactly rounded)
    for n in range(0, 1023, 7):
        x = n * math.log(2.0)
        assert _ulps(exp_neg(x), math.exp(-x)) <= 2.0, n


def test_exp_neg_subnormal_results_underflow_and_specials() -> None:
    for x in (709.0, 720.0, 740.0, 745.0):  # subnormal results: within 2 of their spacing
        assert abs(exp_neg(x) - math.exp(-x)) <= 2.0 * 5e-324, x
    assert exp_neg(744.79) == 0.0 and exp_neg(744.78) > 0.0  # the docstring's threshold
    assert exp_neg(745.2) == 0.0
    assert exp_neg(746.0) == 0.0
    assert exp_neg(1e308) == 0.0
    assert exp_neg(math.inf) == 0.0
    assert math.isnan(exp_neg(math.nan))
    assert exp_neg(0.0) == 1.0


@pytest.mark.parametrize("lo,hi", [(-0.5, 0.0), (0.0, 1.0), (-1e-8, 1e-8)])
def test_log1p_unit_within_five_ulp(lo: float, hi: float) -> None:
    us = np.random.default_rng(3).uniform(lo, hi, 4000)
    worst = max(_ulps(log1p_unit(float(u)), math.log1p(float(u))) for u in us if u != 0.0)
    assert worst <= 5.0, worst
    assert log1p_unit(0.0) == 0.0
