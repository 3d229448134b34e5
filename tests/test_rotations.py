import numpy as np
import pytest

from dualarm import rotations as R
from dualarm.errors import DualArmError, InvalidInputError

from .conftest import random_quat


def test_mul_matches_matrix_product(rng):
    a, b = random_quat(rng, 20), random_quat(rng, 20)
    lhs = R.quat_to_matrix(R.quat_mul(a, b))
    rhs = R.quat_to_matrix(a) @ R.quat_to_matrix(b)
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)


def test_matrix_roundtrip_and_rotate(rng):
    q = R.quat_positive(random_quat(rng, 50))
    np.testing.assert_allclose(R.matrix_to_quat(R.quat_to_matrix(q)), q, atol=1e-12)
    v = rng.normal(size=(50, 3))
    np.testing.assert_allclose(R.quat_rotate(q, v),
                               np.einsum("nij,nj->ni", R.quat_to_matrix(q), v), atol=1e-12)


@pytest.mark.parametrize("scale", [1e-9, 1e-5, 1e-3, 0.5, 2.0, 3.1])
def test_exp_log_roundtrip(rng, scale):
    axis = rng.normal(size=(30, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    phi = scale * axis
    back = R.quat_to_rotvec(R.quat_from_rotvec(phi))
    np.testing.assert_allclose(back, phi, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(R.quat_from_rotvec(phi), axis=-1), 1.0,
                               atol=1e-15)


def test_log_is_shortest_path_and_flip_boundary():
    # q and -q: same rotation, same (shortest) log
    q = R.quat_from_rotvec([0.0, 0.0, 2.5])
    np.testing.assert_allclose(R.quat_to_rotvec(-q), R.quat_to_rotvec(q), atol=1e-14)
    # a rotation by more than pi comes back as the shorter one the other way
    q = np.array([np.cos(3.5 / 2), 0.0, 0.0, np.sin(3.5 / 2)])
    np.testing.assert_allclose(R.quat_to_rotvec(q), [0, 0, 3.5 - 2 * np.pi], atol=1e-12)
    # exactly at w = 0 the quaternion is kept: angle pi about +z
    np.testing.assert_allclose(R.quat_to_rotvec([0.0, 0.0, 0.0, 1.0]), [0, 0, np.pi])
    # just either side of the boundary the angle stays <= pi
    for w in (1e-12, -1e-12):
        ang = np.linalg.norm(R.quat_to_rotvec([w, 0.0, 0.0, 1.0]))
        assert ang <= np.pi + 1e-12


def test_pow_half_squares_back(rng):
    q = random_quat(rng, 20)
    h = R.quat_pow(q, 0.5)
    np.testing.assert_allclose(R.quat_mul(h, h), R.quat_positive(q), atol=1e-12)


@pytest.mark.parametrize("scale", [1e-6, 0.3, 2.0, 3.0])
def test_left_right_jacobians_by_finite_differences(rng, scale):
    for _ in range(5):
        phi = rng.normal(size=3)
        phi *= scale / np.linalg.norm(phi)
        dphi = rng.normal(size=3)
        h = 1e-6
        rp = R.so3_exp(phi + h * dphi)
        rm = R.so3_exp(phi - h * dphi)
        r0 = R.so3_exp(phi)
        # world (left) rate: Rdot R^T = S(J_l dphi); body (right) rate: R^T Rdot = S(J_r dphi)
        w_left = R.so3_log(rp @ r0.T) / (2 * h) + R.so3_log(r0 @ rm.T) / (2 * h)
        w_right = R.so3_log(r0.T @ rp) / (2 * h) + R.so3_log(rm.T @ r0) / (2 * h)
        np.testing.assert_allclose(w_left, R.left_jacobian(phi) @ dphi, atol=1e-7)
        np.testing.assert_allclose(w_right, R.right_jacobian(phi) @ dphi, atol=1e-7)
        np.testing.assert_allclose(R.left_jacobian_inv(phi) @ R.left_jacobian(phi), np.eye(3),
                                   atol=1e-10)
        np.testing.assert_allclose(R.right_jacobian_inv(phi) @ R.right_jacobian(phi),
                                   np.eye(3), atol=1e-10)


def test_bad_quaternions_raise_specific_errors():
    with pytest.raises(InvalidInputError, match="non-zero"):
        R.quat_normalize([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match="finite"):
        R.quat_normalize([np.nan, 0.0, 0.0, 1.0])
    with pytest.raises(InvalidInputError, match="length 4"):
        R.quat_mul([1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
    assert issubclass(InvalidInputError, DualArmError) and issubclass(DualArmError, ValueError)
