"""Quick API tour: the paper's pose experiment with laws 1 and 3, then a shears-like
periodic relative task under a 500 Hz discrete controller with the barrier laws 2 and 4.

Run: ``python examples/quickstart.py``
"""

from dualarm import laws
from dualarm.experiments import scenarios
from dualarm.relative import PeriodicRelative
from dualarm.sim import TaskSpaceProblem, simulate

# 1. the paper's dual-arm pose case, compiled RK4
adaptive = simulate(scenarios.pose("asymmetric"))
symmetric = simulate(scenarios.pose("symmetric"))
sym_iae = symmetric.metrics["position"]["iae"]
ada_iae = adaptive.metrics["position"]["iae"]
print(f"position IAE  symmetric {sym_iae:.3f}  adaptive {ada_iae:.3f}")
a_lo, a_hi = adaptive.metrics["alpha_w_min"], adaptive.metrics["alpha_w_max"]
print(f"alpha_w range {a_lo:.3f} .. {a_hi:.3f} (law 3 may leave [0, 1])")

# 2. your own scenario: shears opening/closing while the pair moves, barrier laws, 500 Hz
problem = TaskSpaceProblem(
    plant="frames",
    p1=[0.3, -0.1, 0.0], p2=[0.3, 0.1, 0.0], p_d=[0.5, 0.1, 0.2],
    q1=(1, 0, 0, 0), q2=(1, 0, 0, 0), q_d=(0.966, 0.0, 0.259, 0.0),
    law_p=laws.law2(gamma=100, k=0.25), law_w=laws.law4(gamma=100, k=0.25),
    relative=PeriodicRelative(amplitude=(0, 0.05, 0, 0.3, 0, 0), frequency=0.5),
    duration=10.0,
)
run = simulate(problem, "discrete", rate_hz=500.0)
print(f"shears: final |e_p| {run.error_p[-1]:.2e} m, alpha_p in "
      f"[{run.alpha_p.min():.3f}, {run.alpha_p.max():.3f}], V {run.V[0]:.3g} -> {run.V[-1]:.3g}")
assert 0.0 < run.alpha_p.min() and run.alpha_p.max() < 1.0
