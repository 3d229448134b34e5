"""Cost of one control tick on the default two-Panda model: dualarm vs mink.

Ours: kinematics (mj_kinematics, mj_comPos, 2x mj_jacSite) + CTS frames and exact Jacobians +
errors + relative task + cooperation laws (law 1 + law 3) + QP (box, DAQP; the
unconstrained minimiser first) + integration ``q += qdot dt``: ``ControlTick.step``.
Also reported: the same tick with DAQP forced on every tick.

mink 1.3 (benchmark-only extra), same MjModel, closest task set: a RelativeFrameTask
(tool 2 in tool 1, cost 1e3 like our relative weight) + a FrameTask (tool 1, cost 1) +
ConfigurationLimit + VelocityLimit, solver "daqp"; one tick = configuration.update(q) +
solve_ik + integrate_inplace.

Run: /work/venv/bin/python benchmarks/bench_tick.py [--ticks 6000] [--repeats 3]
The last line printed is a JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from dualarm import laws
from dualarm.frames import absolute_frame
from dualarm.relative import RelativeFeedback
from dualarm.robot.loop import Controller, ControlTick
from dualarm.robot.model import load_default
from dualarm.rotations import quat_conj, quat_mul, quat_rotate


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _stats(ts: np.ndarray) -> tuple[float, float]:
    return float(np.median(ts) * 1e6), float(np.percentile(ts, 90) * 1e6)


def make_controller(dm):  # type: ignore[no-untyped-def]
    tick = ControlTick(dm, Controller(p_d=(0.4, 0.0, 0.5)), 0.002)
    tick.command(tick.initial_state())
    info = tick.info
    p1, q1, p2, q2 = info["p1"], info["q1"], info["p2"], info["q2"]
    off = quat_rotate(quat_conj(q1), p2 - p1)
    q_rd = quat_mul(quat_conj(q1), q2)
    p_a, q_a = absolute_frame(p1, q1, p2, q2)
    rel = RelativeFeedback(kr=1.0, offset=tuple(off * 0.9), q_rd=tuple(q_rd))
    return Controller(
        p_d=tuple(p_a + np.array([0.08, 0.05, -0.06])), q_d=tuple(q_a),
        law_p=laws.law1(), law_w=laws.law3(), relative=rel,
    )


def bench_ours(dm, ticks: int, dt: float, unconstrained_first: bool):  # type: ignore[no-untyped-def]
    tick = ControlTick(dm, make_controller(dm), dt, unconstrained_first=unconstrained_first)
    state = tick.initial_state()
    for _ in range(300):
        state, _ = tick.step(state)
    state = tick.initial_state()
    ts = np.empty(ticks)
    pc = time.perf_counter
    for k in range(ticks):
        t0 = pc()
        state, _ = tick.step(state)
        ts[k] = pc() - t0
    return ts, state


def bench_mink(dm, ticks: int, dt: float):  # type: ignore[no-untyped-def]
    import mink

    model = dm.model
    s1, s2 = dm.site_names
    cfg = mink.Configuration(model, q=np.array(dm.qpos_home))
    rel = mink.RelativeFrameTask(s2, "site", s1, "site", position_cost=1e3,
                                 orientation_cost=1e3)
    rel.set_target_from_configuration(cfg)
    ft = mink.FrameTask(s1, "site", position_cost=1.0, orientation_cost=1.0)
    t1 = cfg.get_transform_frame_to_world(s1, "site")
    ft.set_target(mink.SE3.from_translation(np.array([0.08, 0.05, -0.06])) @ t1)
    vel = {mujoco_name: float(v) for mujoco_name, v in zip(
        [j for g in dm.joint_names for j in g], dm.v_max, strict=True)}
    limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, vel)]
    tasks = [rel, ft]
    q = cfg.q.copy()

    def one() -> None:
        cfg.update(q)
        v = mink.solve_ik(cfg, tasks, dt, "daqp", damping=1e-6, limits=limits)
        cfg.integrate_inplace(v, dt)
        q[:] = cfg.q

    for _ in range(300):
        one()
    ts = np.empty(ticks)
    pc = time.perf_counter
    for k in range(ticks):
        t0 = pc()
        one()
        ts[k] = pc() - t0
    return ts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=6000)
    ap.add_argument("--repeats", type=int, default=3, help="interleaved runs; best median kept")
    ap.add_argument("--rate", type=float, default=500.0, help="control rate (Hz)")
    args = ap.parse_args()
    dm = load_default()
    dt = 1.0 / args.rate
    best: dict[str, tuple[float, float]] = {}
    for _ in range(args.repeats):
        for name, fn in (
            ("ours", lambda: bench_ours(dm, args.ticks, dt, True)[0]),
            ("ours_daqp_every_tick", lambda: bench_ours(dm, args.ticks, dt, False)[0]),
            ("mink", lambda: bench_mink(dm, args.ticks, dt)),
        ):
            med, p90 = _stats(fn())
            if name not in best or med < best[name][0]:
                best[name] = (med, p90)
    _, final = bench_ours(dm, args.ticks, dt, True)
    cpu = f"{_cpu()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    print(f"machine: {cpu}")
    print(f"{args.ticks} ticks at {args.rate:g} Hz, best median of {args.repeats} interleaved runs")
    for name, (med, p90) in best.items():
        print(f"  {name:22s} median {med:7.1f} us   p90 {p90:7.1f} us")
    ratio = best["ours"][0] / best["mink"][0]
    ratio_daqp = best["ours_daqp_every_tick"][0] / best["mink"][0]
    print(f"  ours / mink = {ratio:.3f} (1/{1 / ratio:.1f}); with DAQP every tick "
          f"{ratio_daqp:.3f} (1/{1 / ratio_daqp:.1f})")
    print(f"  target: ours median <= 50 us: {best['ours'][0] <= 50.0}; "
          f"<= mink/5: {ratio <= 0.2}")
    print(json.dumps({
        "ours_median_us": round(best["ours"][0], 2), "ours_p90_us": round(best["ours"][1], 2),
        "ours_daqp_every_tick_median_us": round(best["ours_daqp_every_tick"][0], 2),
        "ours_daqp_every_tick_p90_us": round(best["ours_daqp_every_tick"][1], 2),
        "mink_median_us": round(best["mink"][0], 2), "mink_p90_us": round(best["mink"][1], 2),
        "ratio": round(ratio, 4), "ratio_daqp_every_tick": round(ratio_daqp, 4),
        "ticks": args.ticks, "rate_hz": args.rate, "machine": cpu,
    }))


if __name__ == "__main__":
    main()
