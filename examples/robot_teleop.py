"""Teleoperation: an operator streams the pair's target pose at every tick.

A scripted operator (a hand moving the part on a circle of 60 mm radius in 4 s while turning
it 0.3 rad about z, as a VR controller would stream it) sends a target pose and its twist at
every 2 ms tick, with 0.3 mm of tracking noise. The stream glitches twice: one sample is
dropped (the tick gets nothing new) and one sample jumps 0.15 m away (a tracking glitch of
the headset). The loop below is the user's own: it calls ``tick.set_target`` and
``tick.step`` each tick, nothing is rebuilt. ``TargetLimits`` bounds the target's speed and
acceleration: the script runs the stream with and without them and prints the tracking error
(against the operator's clean path) and the largest joint speed of both. Without limits the
one-tick glitch kicks the joints (the feedback acts on it for one tick: twice the joint
speed of the limited run); with them the goal moves toward the glitch by at most
``v_max dt`` a tick and comes back, so the joints stay smooth and the error peaks at about
1.5 mm.

Run: python examples/robot_teleop.py
"""

from __future__ import annotations

import numpy as np

from dualarm.control import Controller, ControlTick, TargetLimits
from dualarm.frames import absolute_frame
from dualarm.relative import RelativeFeedback
from dualarm.robot.kinematics import Kinematics
from dualarm.robot.model import load_default
from dualarm.rotations import quat_conj, quat_from_rotvec, quat_mul, quat_rotate

RATE = 500.0  # Hz
DURATION = 4.0  # s
RADIUS = 0.06  # m
DROP, JUMP = 600, 1200  # the ticks where the stream drops a sample and jumps


def operator(t: float, rng: np.random.Generator, p0: np.ndarray, q0: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The operator's pose and twist at ``t``: a circle in x-y, turning about z, plus noise."""
    w = 2 * np.pi / DURATION
    p = p0 + RADIUS * np.array([np.cos(w * t) - 1.0, np.sin(w * t), 0.0])
    v = RADIUS * w * np.array([-np.sin(w * t), np.cos(w * t), 0.0])
    ang = 0.3 * np.sin(w * t)
    q = quat_mul(quat_from_rotvec([0.0, 0.0, ang]), q0)
    om = np.array([0.0, 0.0, 0.3 * w * np.cos(w * t)])
    return p + rng.normal(0.0, 3e-4, 3), q, v, om


def run(limits: TargetLimits | None) -> dict[str, float]:
    dm = load_default()
    ks = Kinematics(dm).update(dm.q_home)
    p0, q0 = absolute_frame(ks.p1, ks.q1, ks.p2, ks.q2)
    mate = RelativeFeedback(kr=3.0, offset=tuple(quat_rotate(quat_conj(ks.q1), ks.p2 - ks.p1)),
                            q_rd=tuple(quat_mul(quat_conj(ks.q1), ks.q2)), feedforward=True)
    ctrl = Controller(p_d=tuple(p0), q_d=tuple(q0), kp=2.0, kw=2.0, relative=mate)
    tick = ControlTick(dm, ctrl, 1.0 / RATE, target_limits=limits)
    state = tick.initial_state()
    rng = np.random.default_rng(0)
    err, speed = [], []
    for k in range(int(DURATION * RATE)):
        t = k / RATE
        p, q, v, om = operator(t, rng, p0, q0)
        if k == JUMP:
            p = p + np.array([0.15, 0.0, 0.0])  # a glitch: one sample 0.15 m off
        if k != DROP:  # at DROP the sample is lost: no call this tick
            tick.set_target(p, q, v, om)
        state, info = tick.step(state)
        clean = p0 + RADIUS * np.array([np.cos(2 * np.pi / DURATION * t) - 1.0,
                                        np.sin(2 * np.pi / DURATION * t), 0.0])
        err.append(float(np.linalg.norm(tick.info["p_a"] - clean)))
        speed.append(float(np.abs(info.qdot).max()))
    e = np.array(err)
    return {"rms_mm": 1e3 * float(np.sqrt(np.mean(e**2))), "max_mm": 1e3 * float(e.max()),
            "qdot_max": max(speed), "rel_final_m": float(info.rel_pos)}


def main() -> None:
    limited = run(TargetLimits(max_speed=0.3, max_acceleration=3.0, max_angular_speed=1.0,
                               max_angular_acceleration=10.0))
    raw = run(None)
    for name, r in (("with TargetLimits", limited), ("without limits", raw)):
        print(f"{name:>18}: tracking error rms {r['rms_mm']:.2f} mm, max {r['max_mm']:.2f} mm; "
              f"largest joint speed {r['qdot_max']:.2f} rad/s; final relative error "
              f"{r['rel_final_m']:.1e} m")
    # the limits keep the glitch from becoming a joint-velocity spike, and the pair still
    # follows the operator within a few millimetres
    assert limited["qdot_max"] < 0.8 * raw["qdot_max"]
    assert limited["max_mm"] < 5.0 and raw["max_mm"] < 5.0


if __name__ == "__main__":
    main()
