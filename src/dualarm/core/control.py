"""Compiled absolute-task errors and feedback (paper ``pa_law``, ``angular_control``).

* ``e_p = p_d - p_a`` (m); ``Q_e = Q_d (x) Q_a^-1 = {eta_e, eps_e}`` flipped to
  ``eta_e >= 0`` (shortest path; at ``eta_e = 0`` exactly the product is kept);
* feedback per channel ``v_ad = K e`` (diagonal ``K``, 1/s), plus ``-(alpha - 1/2) v_rd`` when
  the command compensates the split (paper ``trivial``: the result equals the CTS);
* erratum 1: ``Q_e_dot = -1/2 Q_e (x) [0, omega_a]`` for constant ``Q_d``;
* Lyapunov terms ``V_a = 1/2 |e_p|^2`` and ``V_w = 2 (1 - eta_e)``.
"""

from __future__ import annotations

from dualarm.core.jit import jit
from dualarm.core.quat import qconj, qmul, qpositive


@jit(inline="always")
def position_error(p_d, p_a):  # type: ignore[no-untyped-def]
    """``e_p = p_d - p_a``."""
    return (p_d[0] - p_a[0], p_d[1] - p_a[1], p_d[2] - p_a[2])


@jit(inline="always")
def orientation_error(q_d, q_a):  # type: ignore[no-untyped-def]
    """``Q_e = Q_d (x) Q_a^-1`` with ``eta_e >= 0``."""
    return qpositive(qmul(q_d, qconj(q_a)))


@jit
def orientation_error_rate(q_e, omega_a):  # type: ignore[no-untyped-def]
    """Corrected propagation (erratum 1): ``-1/2 Q_e (x) [0, omega_a]``."""
    d = qmul(q_e, (0.0, omega_a[0], omega_a[1], omega_a[2]))
    return (-0.5 * d[0], -0.5 * d[1], -0.5 * d[2], -0.5 * d[3])


@jit
def orientation_error_rate_printed(q_e, omega_a):  # type: ignore[no-untyped-def]
    """The propagation as printed in the paper (erratum 1, kept to show it is wrong).

    ``eta_dot = -1/2 eps^T omega``, ``eps_dot = 1/2 (eta I - S(eps)) omega``.
    """
    eta, ex, ey, ez = q_e
    wx, wy, wz = omega_a
    return (
        -0.5 * (ex * wx + ey * wy + ez * wz),
        0.5 * (eta * wx - (ey * wz - ez * wy)),
        0.5 * (eta * wy - (ez * wx - ex * wz)),
        0.5 * (eta * wz - (ex * wy - ey * wx)),
    )


@jit(inline="always")
def command_component(error, gain, alpha, v_rd, compensate):  # type: ignore[no-untyped-def]
    """One component of the feedback: ``k e``, minus ``(alpha - 1/2) v_rd`` if ``compensate``."""
    s = alpha - 0.5 if compensate else 0.0
    return gain * error - s * v_rd


@jit(inline="always")
def command_channel(error, gain, alpha, v_rd, compensate):  # type: ignore[no-untyped-def]
    """``K e`` (diagonal ``gain``), minus ``(alpha - 1/2) v_rd`` if ``compensate``."""
    return (
        command_component(error[0], gain[0], alpha, v_rd[0], compensate),
        command_component(error[1], gain[1], alpha, v_rd[1], compensate),
        command_component(error[2], gain[2], alpha, v_rd[2], compensate),
    )


@jit(inline="always")
def dot3(a, b):  # type: ignore[no-untyped-def]
    """``a . b`` of two 3-vectors (the couplings ``c_p = e_p . p_rd``, ``c_w = eps_e . w_rd``)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
