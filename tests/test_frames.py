"""Cooperative frames and twist maps, checked by finite differences on random states."""

import numpy as np
import pytest

from dualarm import frames as F
from dualarm import rotations as R

from .conftest import random_quat


def _state(rng):
    return (rng.normal(size=3), random_quat(rng), rng.normal(size=3), random_quat(rng),
            rng.normal(size=6), rng.normal(size=6))


def _move(p, q, v, h):
    """Pose after h seconds of constant world twist v (exact)."""
    return p + h * v[:3], R.quat_mul(R.quat_from_rotvec(h * v[3:]), q)


def _fd_twist(frame, h=1e-6):
    """Central-difference twist of a pose-valued function of time (world frame)."""
    pp, qp = frame(h)
    pm, qm = frame(-h)
    return np.concatenate([(pp - pm) / (2 * h),
                           R.quat_to_rotvec(R.quat_mul(qp, R.quat_conj(qm))) / (2 * h)])


@pytest.mark.parametrize("seed", range(8))
def test_exact_ects_twist_matches_finite_differences(seed):
    rng = np.random.default_rng(seed)
    p1, q1, p2, q2, v1, v2 = _state(rng)
    ap, aw, apd, awd = rng.uniform(-0.5, 1.5), rng.uniform(-0.5, 1.5), rng.normal(), rng.normal()

    def frame(h):
        a, b = _move(p1, q1, v1, h)
        c, d = _move(p2, q2, v2, h)
        return F.extended_absolute_frame(a, b, c, d, ap + h * apd, aw + h * awd)

    exact = F.extended_absolute_twist(p1, q1, p2, q2, v1, v2, ap, aw, apd, awd)
    np.testing.assert_allclose(exact, _fd_twist(frame), atol=1e-7)


@pytest.mark.parametrize("seed", range(4))
def test_exact_cts_twist_and_relative_twist(seed):
    rng = np.random.default_rng(100 + seed)
    p1, q1, p2, q2, v1, v2 = _state(rng)

    def absf(h):
        a, b = _move(p1, q1, v1, h)
        c, d = _move(p2, q2, v2, h)
        return F.absolute_frame(a, b, c, d)

    np.testing.assert_allclose(F.absolute_twist(p1, q1, p2, q2, v1, v2), _fd_twist(absf),
                               atol=1e-7)
    # relative twist v_r = v2 - v1 in the world frame: p_r and R1 R_r R1^T ... checked as
    # d/dt p_r and the world rate of R2 relative to R1: omega2 - omega1 = R1 (body rate of R_r)
    h = 1e-6
    pr_p, qr_p = F.relative_frame(*_move(p1, q1, v1, h), *_move(p2, q2, v2, h))
    pr_m, qr_m = F.relative_frame(*_move(p1, q1, v1, -h), *_move(p2, q2, v2, -h))
    _, qr0 = F.relative_frame(p1, q1, p2, q2)
    body = R.quat_to_rotvec(R.quat_mul(R.quat_conj(qr_m), qr_p)) / (2 * h)
    w_r = R.quat_rotate(R.quat_mul(q1, qr0), body)  # R1 R_r body = R2 (body of R_r)
    _, vr = F.cts_twists(v1, v2)
    np.testing.assert_allclose((pr_p - pr_m) / (2 * h), vr[:3], atol=1e-7)
    np.testing.assert_allclose(w_r, vr[3:], atol=1e-6)


def test_alpha_one_zero_half(rng):
    p1, q1, p2, q2, v1, v2 = _state(rng)
    p, q = F.extended_absolute_frame(p1, q1, p2, q2, 1.0, 1.0)
    np.testing.assert_allclose(p, p1)
    np.testing.assert_allclose(R.quat_positive(q), R.quat_positive(q1), atol=1e-12)
    p, q = F.extended_absolute_frame(p1, q1, p2, q2, 0.0, 0.0)
    np.testing.assert_allclose(p, p2)
    np.testing.assert_allclose(R.quat_to_matrix(q), R.quat_to_matrix(q2), atol=1e-12)
    pa, qa = F.absolute_frame(p1, q1, p2, q2)
    ph, qh = F.extended_absolute_frame(p1, q1, p2, q2, 0.5, 0.5)
    np.testing.assert_allclose(pa, 0.5 * (p1 + p2))
    np.testing.assert_allclose(qh, qa)
    # the CTS frame is the half-way rotation: R_a^T R2 = R1^T R_a
    np.testing.assert_allclose(R.quat_to_matrix(R.quat_mul(R.quat_conj(qa), q2)),
                               R.quat_to_matrix(R.quat_mul(R.quat_conj(q1), qa)), atol=1e-12)
    # twist maps at the extremes are the end effectors' own twists (linear part exact)
    a1, a2 = F.extended_absolute_twist_matrices(q1, q2, 1.0, 1.0)
    np.testing.assert_allclose(a1 @ v1 + a2 @ v2, v1, atol=1e-12)
    a1, a2 = F.extended_absolute_twist_matrices(q1, q2, 0.0, 0.0)
    np.testing.assert_allclose(a1 @ v1 + a2 @ v2, v2, atol=1e-12)


def test_resolution_inverts_ects_map_and_disturbance(rng):
    vad, vrd = rng.normal(size=6), rng.normal(size=6)
    ap, aw = 0.8, -0.3
    v1, v2 = F.resolve(vad, vrd, ap, aw)
    vae, vr = F.ects_twists(v1, v2, ap, aw)
    np.testing.assert_allclose(vae, vad)
    np.testing.assert_allclose(vr, vrd)
    va, _ = F.cts_twists(v1, v2)
    np.testing.assert_allclose(va, F.disturbance(vr, vae, ap, aw))
    lam = F.cooperation_matrix(ap, aw)
    np.testing.assert_allclose(va, (lam - 0.5 * np.eye(6)) @ vr + vae)
    v1c, v2c = F.cts_inverse(vad, vrd)
    np.testing.assert_allclose(F.cts_twists(v1c, v2c)[0], vad)
    # points (n-D): Lambda = a_p I_n
    u1, u2 = F.resolve(np.ones(2), np.array([1.0, -2.0]), 0.25)
    np.testing.assert_allclose(u1, [1 - 0.75, 1 + 1.5])
    np.testing.assert_allclose(u2, [1 + 0.25, 1 - 0.5])


def test_erratum2_average_exact_only_for_constant_relative_axis(rng):
    """omega_a = (omega1 + omega2)/2 holds iff phi_dot is parallel to phi (erratum 2)."""
    q1 = random_quat(rng)
    q2 = R.quat_mul(q1, R.quat_from_rotvec([0.0, 0.0, 1.2]))  # phi = [0, 0, 1.2] in frame 1
    w1 = rng.normal(size=3)
    v1 = np.concatenate([np.zeros(3), w1])
    axis_world = R.quat_rotate(q1, [0.0, 0.0, 1.0])
    # relative rate about the relative axis: average exact
    v2 = np.concatenate([np.zeros(3), w1 + 0.7 * axis_world])
    exact = F.absolute_twist(np.zeros(3), q1, np.zeros(3), q2, v1, v2)[3:]
    np.testing.assert_allclose(exact, 0.5 * (w1 + v2[3:]), atol=1e-12)
    # relative rate across the axis: the average is wrong by a visible amount
    v2 = np.concatenate([np.zeros(3), w1 + 0.7 * R.quat_rotate(q1, [1.0, 0.0, 0.0])])
    exact = F.absolute_twist(np.zeros(3), q1, np.zeros(3), q2, v1, v2)[3:]
    assert np.linalg.norm(exact - 0.5 * (w1 + v2[3:])) > 1e-2
