import numpy as np

from dualarm import feedback as C
from dualarm import rotations as R

from .conftest import random_quat


def test_erratum1_orientation_error_propagation(rng):
    """Q_e = Q_d Q_a^-1 follows -1/2 Q_e [0, w], not the printed propagation."""
    for _ in range(10):
        qd, qa = random_quat(rng), random_quat(rng)
        w = rng.normal(size=3)
        h = 1e-6

        def qe(t, qd=qd, qa=qa, w=w):
            return R.quat_mul(qd, R.quat_conj(R.quat_mul(R.quat_from_rotvec(t * w), qa)))

        fd = (qe(h) - qe(-h)) / (2 * h)
        q0 = qe(0.0)
        np.testing.assert_allclose(C.orientation_error_rate(q0, w), fd, atol=1e-8)
        printed = C.orientation_error_rate_printed(q0, w)
        assert np.linalg.norm(printed - fd) > 1e-2 * np.linalg.norm(fd)
        # and its scalar part has the opposite sign of the true one
        np.testing.assert_allclose(printed[0], -fd[0], atol=1e-8)


def test_vw_derivative_is_minus_eps_dot_omega(rng):
    """V_w = 2 (1 - eta_e), so V_w' = -eps_e . omega_a: the proofs' key step (by FD)."""
    for _ in range(10):
        qd, qa = random_quat(rng), random_quat(rng)
        w = rng.normal(size=3)
        h = 1e-6

        def v_w(t, qd=qd, qa=qa, w=w):
            qe = C.orientation_error(qd, R.quat_mul(R.quat_from_rotvec(t * w), qa))
            # the paper's form: (eta_d - eta_a)^2 + |eps_d - eps_a|^2 with the sign of Q_a
            # chosen so that eta_e >= 0, which equals 2 (1 - eta_e)
            return 2.0 * (1.0 - qe[0])

        q0 = C.orientation_error(qd, qa)
        np.testing.assert_allclose((v_w(h) - v_w(-h)) / (2 * h), -(q0[1:] @ w), atol=1e-7)


def test_shortest_path_error_and_angle():
    qd = np.array([1.0, 0.0, 0.0, 0.0])
    qa = R.quat_from_rotvec([0.0, 0.0, 0.4])
    e1 = C.orientation_error(qd, qa)
    e2 = C.orientation_error(qd, -qa)
    np.testing.assert_allclose(e1, e2)
    assert e1[0] >= 0
    np.testing.assert_allclose(C.orientation_angle(e1), 0.4)


def test_compensated_command():
    v = C.absolute_command([1.0, 2.0], 2.0, alpha=0.8, v_rd=[1.0, 1.0], compensate=True)
    np.testing.assert_allclose(v, [2.0 - 0.3, 4.0 - 0.3])
