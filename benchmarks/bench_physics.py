"""Cost of a MuJoCo physics run with held parts: wall time per simulated second, mj_step share.

Two scenes, the shipped example files, each run with the ``asymmetric`` variant (paper laws
1 + 3) at 500 Hz control and 1 ms physics steps (2 ``mj_step`` a tick; both files set these,
the benchmark forces them anyway):

* ``peg_in_hole``: examples/robot_peg_in_hole.toml (6.5 s simulated; the jam detector is on,
  a jam would stop the run early: the ticks actually run are what is counted);
* ``carry_box``: examples/robot_carry_box.toml (7.0 s simulated, compliant relative task).

Per scene, three timings:

* ``loop``: the whole ``run_dynamic`` call (what ``dualarm robot`` runs: the controller tick,
  the record, the payload torques, the physics steps and, after them, the held-part
  measurements, the admittance and the jam detector), best of ``--repeats`` after one untimed
  warm-up run (numba compiles, or loads from its cache, on first use). A fresh controller,
  admittance and jam detector for every run;
* ``step``: the physics alone, replayed from the loop's record: a copy of the model
  (``opt.timestep = 0.001``), an ``MjData`` at ``dm.qpos_home`` with the start joints ``q0``
  and ``mj_forward`` (as ``run_dynamic`` starts), then per tick ``data.ctrl[actuator_ids] =
  rec.qdot[k]`` (velocity servos), ``payload_torques`` into ``qfrc_applied`` (the loop applies
  them once a tick) and 2 ``mj_step``; best of ``--repeats``. MuJoCo being deterministic, the
  replay follows the loop's trajectory exactly (checked: the largest ``|qpos - rec.qpos|`` is
  printed);
* ``measure`` and ``payload``: in one more, untimed-as-a-whole replay, each tick's
  ``payload_torques`` call and its measurement calls after the steps (what ``run_dynamic``
  calls: ``dualarm.robot.wrench.measure``, one compiled call for the wrist wrenches, grasp
  errors, part poses, the internal wrench or the insertion; and ``contact_forces`` when
  MuJoCo has contacts) are timed with ``perf_counter`` around them.

Reported: wall s per simulated s (``loop / (ticks x 2 ms)``), ticks/s, the ``step`` share
``step / loop`` (MuJoCo's steps, with the payload torques and the ctrl writes the replay needs),
and the controller share ``1 - step share``: the controller tick plus the measurements, the
record and the loop's Python. It is split further into ``measure / loop`` and the rest (the
controller tick and the loop's bookkeeping); ``payload / loop`` is printed too, to move it to
the controller's side if one prefers. ``run_dynamic``'s fixed cost (ControlTick, model copy,
record; from a one-tick run) is printed, it is part of ``loop`` (well under 1 % of it).

The issue's target: "the controller at most a third of the loop's time at 500 Hz control and
1 ms physics steps", taken as ``max over the scenes of the controller share <= 1/3``. Nothing
is tuned: the figures are what this machine measures (a shared machine: its speed drifts).

Run: .venv/bin/python benchmarks/bench_physics.py [--repeats 3]
The last line printed is a JSON object with the figures.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import time
from pathlib import Path
from typing import Any

import _machine  # benchmarks/ is on sys.path when this file is run as a script
import mujoco
import numpy as np

from dualarm.control import run_dynamic
from dualarm.experiments import robot as rx
from dualarm.robot.wrench import contact_forces, measure, payload_torques
from dualarm.robot.wrench_kernels import OUT_SIZE as MEASURE_SIZE

ROOT = Path(__file__).resolve().parent.parent
SCENES = {
    "peg_in_hole": ROOT / "examples" / "robot_peg_in_hole.toml",
    "carry_box": ROOT / "examples" / "robot_carry_box.toml",
}
VARIANT = "asymmetric"
RATE_HZ = 500.0
PHYSICS_DT = 0.001
TARGET_CONTROLLER_SHARE = 1.0 / 3.0


def _vector_width() -> str:
    """The host's widest SIMD extension as LLVM (numba's compiler) sees it."""
    return _machine.vector_label()


def machine() -> dict[str, Any]:
    """CPU model, vector width, cores, Python, MuJoCo."""
    m = _machine.machine()
    return {"cpu": m["cpu"], "vector": m["vector"], "cores": m["cores"],
            "python": m["python"], "mujoco": mujoco.__version__}


def load(path: Path) -> Any:
    """The scene's setup at RATE_HZ / PHYSICS_DT (forced)."""
    cfg = rx.load_experiment(path)
    cfg = rx.parse_experiment({**cfg.model_dump(), "rate_hz": RATE_HZ,
                               "physics_dt": PHYSICS_DT})
    return cfg, rx.build(cfg)


def run_loop(cfg: Any, setup: Any, duration: float | None = None) -> tuple[float, Any]:
    """One ``run_dynamic`` call: (wall s, record); fresh controller, admittance, jam."""
    ctrl = setup.controller(VARIANT)
    adm, jam = setup.admittance(), setup.jam_detector()
    t0 = time.perf_counter()
    rec = run_dynamic(setup.dm, ctrl, setup.q0, cfg.rate_hz,
                      cfg.duration if duration is None else duration, cfg.physics_dt,
                      held=setup.held, admittance=adm, jam=jam)
    return time.perf_counter() - t0, rec


def _start(setup: Any) -> tuple[Any, Any]:
    """Model copy and data as ``run_dynamic`` starts them."""
    dm = setup.dm
    model = copy.deepcopy(dm.model)
    model.opt.timestep = PHYSICS_DT
    data = mujoco.MjData(model)
    data.qpos[:] = dm.qpos_home
    data.qpos[np.asarray(dm.qpos_idx)] = setup.q0
    mujoco.mj_forward(model, data)
    return model, data


def replay(setup: Any, qdot: np.ndarray, substeps: int) -> tuple[float, np.ndarray]:
    """The physics alone on the recorded commands: (wall s, final qpos)."""
    dm, held = setup.dm, setup.held
    model, data = _start(setup)
    act = np.asarray(dm.actuator_ids)
    step = mujoco.mj_step
    qfrc = data.qfrc_applied
    t0 = time.perf_counter()
    for k in range(qdot.shape[0]):
        data.ctrl[act] = qdot[k]
        payload_torques(dm, data, held, qfrc)
        for _ in range(substeps):
            step(model, data)
    return time.perf_counter() - t0, data.qpos.copy()


def replay_timed_parts(setup: Any, rec: Any, substeps: int) -> tuple[float, float, float]:
    """A replay timing each tick's payload call and measurements: (payload s, measure s,
    max |qpos - rec.qpos|)."""
    dm, held = setup.dm, setup.held
    model, data = _start(setup)
    act = np.asarray(dm.actuator_ids)
    buf = np.empty(MEASURE_SIZE)
    pc = time.perf_counter
    t_pay = t_meas = 0.0
    dev = 0.0
    for k in range(rec.qdot.shape[0]):
        data.ctrl[act] = rec.qdot[k]
        t0 = pc()
        payload_torques(dm, data, held, data.qfrc_applied)
        t_pay += pc() - t0
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        t0 = pc()
        measure(dm, data, held, buf)  # what the loop calls after the steps
        if data.ncon:
            contact_forces(dm, data, held)
        t_meas += pc() - t0
        if rec.qpos is not None:
            dev = max(dev, float(np.max(np.abs(data.qpos - rec.qpos[k]))))
    return t_pay, t_meas, dev


def bench_scene(name: str, path: Path, repeats: int) -> dict[str, Any]:
    cfg, setup = load(path)
    substeps = int(round(1.0 / (cfg.rate_hz * cfg.physics_dt)))
    dt = substeps * cfg.physics_dt
    _, rec = run_loop(cfg, setup)  # warm-up: numba compiles (or loads its cache)
    t_fixed = min(run_loop(cfg, setup, dt)[0] for _ in range(repeats))
    loops = []
    for _ in range(repeats):
        t, rec = run_loop(cfg, setup)
        loops.append(t)
    t_loop = min(loops)
    n = int(rec.qdot.shape[0])
    qdot = np.ascontiguousarray(rec.qdot)
    replay(setup, qdot[: min(n, 50)], substeps)  # warm-up
    t_step = min(replay(setup, qdot, substeps)[0] for _ in range(repeats))
    t_pay, t_meas, dev = replay_timed_parts(setup, rec, substeps)
    sim_s = n * dt
    step_share = t_step / t_loop
    return {
        "ticks": n, "sim_s": round(sim_s, 4), "event": rec.event,
        "loop_s": round(t_loop, 4), "loop_s_all": [round(t, 4) for t in loops],
        "step_s": round(t_step, 4), "payload_s": round(t_pay, 4),
        "measure_s": round(t_meas, 4), "fixed_s": round(t_fixed, 5),
        "wall_per_sim_s": round(t_loop / sim_s, 4),
        "ticks_per_s": round(n / t_loop, 1),
        "loop_us_per_tick": round(t_loop / n * 1e6, 1),
        "step_us_per_tick": round(t_step / n * 1e6, 1),
        "step_share": round(step_share, 4),
        "controller_share": round(1.0 - step_share, 4),
        "measure_share": round(t_meas / t_loop, 4),
        "controller_tick_share": round(1.0 - step_share - t_meas / t_loop, 4),
        "payload_share": round(t_pay / t_loop, 4),
        "replay_max_qpos_dev": dev,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    mach = machine()
    print(f"machine: {mach['cpu']}, {mach['vector']}, {mach['cores']} cores, "
          f"Python {mach['python']}, MuJoCo {mach['mujoco']}")
    load_avg = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"variant {VARIANT}, control {RATE_HZ:g} Hz, physics dt {PHYSICS_DT * 1e3:g} ms "
          f"({int(round(1 / (RATE_HZ * PHYSICS_DT)))} mj_step a tick); best of "
          f"{args.repeats} after a warm-up; load average {load_avg:.2f} at the start")
    scenes: dict[str, dict[str, Any]] = {}
    for name, path in SCENES.items():
        r = bench_scene(name, path, args.repeats)
        scenes[name] = r
        ev = f", stopped: {r['event']}" if r["event"] else ""
        print(f"  {name}: {r['ticks']} ticks = {r['sim_s']:g} s simulated{ev}")
        print(f"    loop   {r['loop_s']:.3f} s  = {r['wall_per_sim_s']:.3f} s wall per "
              f"simulated s, {r['ticks_per_s']:.0f} ticks/s, {r['loop_us_per_tick']:.0f} us "
              f"a tick (runs: {', '.join(f'{t:.3f}' for t in r['loop_s_all'])} s; fixed "
              f"cost {r['fixed_s'] * 1e3:.1f} ms)")
        print(f"    step   {r['step_s']:.3f} s  = {r['step_share'] * 100:5.1f} % of the loop "
              f"({r['step_us_per_tick']:.0f} us a tick; the payload torques in it: "
              f"{r['payload_share'] * 100:.1f} % of the loop; replay max |qpos - rec| "
              f"{r['replay_max_qpos_dev']:.1e})")
        print(f"    controller + measurement {r['controller_share'] * 100:5.1f} % of the loop"
              f" (measurement {r['measure_share'] * 100:.1f} %, controller tick and loop "
              f"bookkeeping {r['controller_tick_share'] * 100:.1f} %)")
    worst = max(r["controller_share"] for r in scenes.values())
    met = worst <= TARGET_CONTROLLER_SHARE
    print(f"  controller share, worst scene: {worst * 100:.1f} %; target <= 1/3 "
          f"(33.3 %): {'met' if met else 'NOT met'}")
    print(json.dumps({
        "machine": mach, "variant": VARIANT, "rate_hz": RATE_HZ, "physics_dt": PHYSICS_DT,
        "repeats": args.repeats, "scenes": scenes,
        "controller_share_max": round(worst, 4),
        "target_controller_share": round(TARGET_CONTROLLER_SHARE, 4),
        "target_met": bool(met),
    }))


if __name__ == "__main__":
    main()
