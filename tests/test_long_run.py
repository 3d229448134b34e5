"""One simulated hour at 1 kHz (3.6e6 ticks) of the task-space pose loop with a periodic task.

The digital controller (``"discrete"``, compiled, metrics at every tick, one sample per
second) on the paper's pose scenario with a periodic relative motion (shears); the same as
``benchmarks/bench_long.py``, which also runs RK4 and prints the figures
(docs/guide/reliability.md).
About 2 s (law 1 + law 3) and 5 s (law 2 + law 4) on the CI machine.
"""

from __future__ import annotations

import numpy as np
import pytest

from dualarm import laws as L
from dualarm.core.types import ZOH
from dualarm.experiments import scenarios as S
from dualarm.relative import PeriodicRelative
from dualarm.sim import TaskSpaceProblem, run_records

HOUR, RATE = 3600.0, 1000.0


@pytest.mark.parametrize("pair", ["law1+law3", "law2+law4"])
def test_one_hour_at_1khz_stays_unit_and_bounded(pair: str) -> None:
    lp, lw = {"law1+law3": (L.law1(), L.law3()), "law2+law4": (L.law2(), L.law4())}[pair]
    pb = TaskSpaceProblem("frames", [1.0, 0.0, -0.2], [0.0, 0.2, 0.25], [0.0, 0.0, 0.0],
                          law_p=lp, law_w=lw,
                          relative=PeriodicRelative((0.05, 0.0, 0.02, 0.0, 0.1, 0.0), 0.5),
                          q1=S.POSE_Q1, q2=S.POSE_Q2, q_d=S.POSE_QD, duration=HOUR)
    steps = int(HOUR * RATE)
    met, tr = run_records(np.array([pb.record()]), pb.initial_vector()[None, :], 1.0 / RATE,
                          steps, ZOH, int(RATE), steps // int(RATE) + 1)
    m = met[0]
    s = tr[0][: int(m["samples"])]
    assert int(m["steps"]) == steps and not m["diverged"] and s.size == 3601
    for q in ("q1", "q2"):
        assert np.max(np.abs(np.linalg.norm(s[q], axis=1) - 1.0)) < 1e-12
    assert np.all(np.isfinite(s["V"])) and np.all(np.isfinite(s["p1"]))
    assert s["V"].max() <= s["V"][0] + 1e-12
    # the relative motion is periodic (2 s): |p2 - p1| at whole periods is the same all hour
    d = np.linalg.norm(s["p2"] - s["p1"], axis=1)[::2]
    assert np.ptp(d) < 1e-9
    # no secular growth: V at the same phase, every 600 s, never increases
    assert np.all(np.diff(s["V"][::600]) <= 1e-12)
    for a in (s["alpha_p"], s["alpha_w"]):
        assert np.all(np.isfinite(a)) and np.all(np.abs(a - 0.5) < 0.5)
    if pair == "law2+law4":
        assert np.all((s["alpha_p"] > 0) & (s["alpha_p"] < 1))
