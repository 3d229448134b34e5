import numpy as np
from scipy.integrate import solve_ivp

from dualarm.plants import FramePair, PointPair

from .conftest import random_quat


def test_frame_step_is_the_exact_flow_of_the_derivative(rng):
    plant = FramePair()
    p1, p2 = rng.normal(size=3), rng.normal(size=3)
    q1, q2 = random_quat(rng), random_quat(rng)
    v1, v2 = rng.normal(size=6), rng.normal(size=6)

    def f(t, x):
        return np.concatenate(plant.derivative(x[6:10], x[10:14], v1, v2))

    x0 = np.concatenate([p1, p2, q1, q2])
    sol = solve_ivp(f, (0, 0.7), x0, rtol=1e-12, atol=1e-13)
    a1, b1, a2, b2 = plant.step(p1, q1, p2, q2, v1, v2, 0.7)
    np.testing.assert_allclose(np.concatenate([a1, a2, b1, b2]), sol.y[:, -1], atol=1e-9)
    assert abs(np.linalg.norm(b1) - 1.0) < 1e-15 and abs(np.linalg.norm(b2) - 1.0) < 1e-15


def test_point_step():
    a, b = PointPair().step([0.0, 1.0], [2.0, 3.0], [1.0, 0.0], [0.0, -1.0], 0.5)
    np.testing.assert_allclose(a, [0.5, 1.0])
    np.testing.assert_allclose(b, [2.0, 2.5])

