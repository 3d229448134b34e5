"""Many random pose tasks in one compiled call: how often do the adaptive laws beat Symmetric?

Each task: two frames 0.2-0.6 m apart, a goal within 0.3 m and 45 deg, the paper's relative
feedback; the same task under Symmetric, laws 1 + 3 and laws 2 + 4. ``simulate_batch`` runs
all of them together (metrics only, two threads) and returns them in input order.
"""

from __future__ import annotations

import math

import numpy as np

from dualarm import RelativeFeedback, TaskSpaceProblem, simulate_batch
from dualarm import laws as L


def rotation(rng: np.random.Generator, max_angle: float) -> tuple[float, ...]:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    a = rng.uniform(0.0, max_angle)
    return (math.cos(a / 2), *(math.sin(a / 2) * axis))


def main(n: int = 200, seed: int = 7) -> None:
    rng = np.random.default_rng(seed)
    variants = {"symmetric": (L.symmetric(), L.symmetric()),
                "asymmetric": (L.law1(), L.law3()), "barrier": (L.law2(), L.law4())}
    problems = []
    for _ in range(n):
        p1 = rng.uniform(-0.3, 0.3, 3)
        p2 = p1 + rng.uniform(0.2, 0.6) * np.eye(3)[rng.integers(3)]
        base = dict(p1=p1, p2=p2, p_d=0.5 * (p1 + p2) + rng.uniform(-0.3, 0.3, 3),
                    q1=rotation(rng, math.pi / 4), q2=rotation(rng, math.pi / 4),
                    q_d=rotation(rng, math.pi / 4), relative=RelativeFeedback(1.0),
                    duration=5.0)
        problems += [TaskSpaceProblem("frames", law_p=lp, law_w=lw, **base)
                     for lp, lw in variants.values()]
    runs = simulate_batch(problems, dt=1e-3, threads=2)
    iae = np.array([r.metrics["position"]["iae"] for r in runs]).reshape(n, len(variants))
    print(f"{n} random tasks x {len(variants)} laws, T = 5 s, RK4 at 1 ms")
    for j, name in enumerate(variants):
        ratio = iae[:, j] / iae[:, 0]
        print(f"  {name:10s} position IAE / symmetric: median {np.median(ratio):.3f}, "
              f"better in {np.mean(ratio < 1.0):5.1%} of tasks")
    worst = max(r.V_max_increase for r in runs)
    print(f"  largest step-to-step increase of V over all runs: {worst:.1e}")
    if worst > 1e-12:  # the Lyapunov function never increases (laws with a proof)
        raise SystemExit("V increased")


if __name__ == "__main__":
    main()
