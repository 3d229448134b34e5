"""Held parts under MuJoCo physics (issue 21): peg-in-hole, a carried box, forces, compliance."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from dualarm.control import RelativeAdmittance
from dualarm.control.jam import JamDetector
from dualarm.errors import InvalidInputError, ScenarioError
from dualarm.experiments import robot as rx
from dualarm.experiments.robot.runs import held_metrics, load_run, run_variant, save_run
from dualarm.experiments.robot.schema import _with
from dualarm.robot.collision import trajectory_clearance
from dualarm.robot.parts import CarriedBox, PegInHole, build_scene
from dualarm.robot.wrench import internal_wrench, wrist_wrenches

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TOO_BIG = {"parts.clearance": -0.002, "parts.misplacement": [0.0, 0.0]}
"""A peg 2 mm too big for its hole (centred on it)."""


def _cfg(name: str, **changes):
    """The example file ``name`` with (dotted) fields replaced, validated."""
    return _with(rx.load_experiment(EXAMPLES / name), **changes)


def _metrics(setup, variant):
    rec = run_variant(setup, variant)
    return rec, held_metrics(setup, rec)


@pytest.fixture(scope="module")
def peg_setup():
    return rx.build(_cfg("robot_peg_in_hole.toml"))


@pytest.fixture(scope="module")
def peg_runs(peg_setup):
    return {v: _metrics(peg_setup, v) for v in ("symmetric", "asymmetric", "barrier")}


@pytest.fixture(scope="module")
def box_runs():
    with_c = rx.build(_cfg("robot_carry_box.toml"))
    without = rx.build(_cfg("robot_carry_box.toml", **{"mating.compliance": None}))
    return {"compliant": _metrics(with_c, "asymmetric"), "stiff": _metrics(without, "asymmetric"),
            "setup": with_c}


# --------------------------------------------------------------------- the scene itself
@pytest.mark.parametrize("scene", [PegInHole(), CarriedBox()])
def test_grasps_hold_exactly_at_the_start(scene):
    dm, held = build_scene(scene)
    m = dm.model
    d = mujoco.MjData(m)
    d.qpos[:] = dm.qpos_home
    mujoco.mj_forward(m, d)
    eq = d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    assert eq.sum() == 12  # two welds of 6 rows
    assert np.abs(d.efc_pos[eq]).max() < 1e-9
    assert d.ncon == 0  # nothing touches at the start
    assert len(held.welds) == 2 and dm.model.nsensor == 4


def test_the_hand_geoms_stay_contact_free_the_parts_collide():
    dm, held = build_scene(PegInHole())
    m = dm.model
    part_geoms = {g for gs in held.part_geoms for g in gs}
    for g in range(m.ngeom):
        name = m.geom(g).name
        if g in part_geoms or name in ("floor", "table_top", "table_leg"):
            assert m.geom_contype[g] and m.geom_conaffinity[g], name
        else:
            assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0, name


def test_scene_parameters_are_checked():
    with pytest.raises(InvalidInputError, match="reach"):
        PegInHole(reach=0.01)
    with pytest.raises(InvalidInputError, match="mass"):
        CarriedBox(mass=0.0)
    with pytest.raises(InvalidInputError, match="servo"):
        build_scene(CarriedBox(), servo="torque")  # type: ignore[arg-type]


def test_internal_wrench_separates_squeeze_from_what_moves_the_part():
    g1, g2, c = np.array([0.0, 0.2, 0.0]), np.array([0.0, -0.2, 0.0]), np.zeros(3)
    u = (g2 - g1) / 0.4
    squeeze = np.zeros((2, 6))
    squeeze[0, :3], squeeze[1, :3] = 3.0 * u, -3.0 * u  # both push into the part
    w_int, s = internal_wrench(squeeze, g1, g2, c)
    assert s == pytest.approx(3.0) and np.allclose(w_int[:3], 3.0 * u)
    lift = np.zeros((2, 6))
    lift[:, 2] = 4.9  # both hold it up: nothing internal
    w_int, s = internal_wrench(lift, g1, g2, c)
    assert abs(s) < 1e-12 and np.abs(w_int).max() < 1e-12


def test_wrist_wrench_compensates_the_hands_weight():
    dm, held = build_scene(CarriedBox(mass=2.0), servo="position")
    m = dm.model
    d = mujoco.MjData(m)
    d.qpos[:] = dm.qpos_home
    d.ctrl[dm.actuator_ids] = dm.q_home  # position servos hold the arms; the welds the box
    for _ in range(1500):
        mujoco.mj_step(m, d)
    w = wrist_wrenches(dm, d, held)
    assert w[:, 2].sum() == pytest.approx(2.0 * 9.81, rel=0.02)


# --------------------------------------------------------------------- peg-in-hole
def test_peg_inserts_with_symmetric_and_both_adaptive_laws(peg_runs):
    for v, (_rec, p) in peg_runs.items():
        assert p["inserted"], (v, p)
        assert p["time_to_full_depth"] is not None and p["time_to_full_depth"] < 6.0, v
        assert p["event"] is None and not p["jammed"]
        # the misplaced hole (1.2 mm > 0.8 mm clearance) is found through the chamfer
        assert p["contact_force_max"] > 1.0, v
        assert p["lateral_final"] <= 0.0008 + 1e-4, v


def test_peg_run_bounds_grasp_slip_and_interpenetration(peg_setup, peg_runs):
    for v, (rec, p) in peg_runs.items():
        assert p["grasp_error_max"] < 5e-4 and p["grasp_rotation_max"] < 0.01, v
        assert p["penetration_max"] < 5e-4, v  # well under a millimetre
        cl = trajectory_clearance(peg_setup.dm, rec.q[::10])
        assert cl.min_distance > 0.0, v  # the arms never touch


def test_a_peg_that_cannot_fit_is_reported_as_a_jam():
    setup = rx.build(_cfg("robot_peg_in_hole.toml", **TOO_BIG))
    rec, p = _metrics(setup, "symmetric")
    assert p["jammed"] and not p["inserted"]
    assert rec.event is not None and "jammed" in rec.event
    assert rec.t[-1] < setup.cfg.duration - 0.5  # stopped, not left running
    assert p["depth_final"] < 0.005


def test_jam_detector_rule():
    jd = JamDetector(depth=0.04, capture=0.005, window=0.5)
    # progress: no jam
    assert all(jd.update(0.01 * k, 0.001 * k, 2.0 + k, 0.0) is None for k in range(100))
    jd = JamDetector(depth=0.04, capture=0.005, window=0.5)
    out = [jd.update(0.01 * k, 0.01, 5.0 + 0.5 * k, 0.0) for k in range(100)]
    assert any(o is not None and o.startswith("jammed") for o in out)
    jd = JamDetector(depth=0.04, capture=0.005, window=0.5)  # off the hole: not a jam
    assert all(jd.update(0.01 * k, 0.01, 5.0 + 0.5 * k, 0.02) is None for k in range(100))
    with pytest.raises(InvalidInputError, match="window"):
        JamDetector(depth=0.04, capture=0.005, window=0.0)


# --------------------------------------------------------------------- the carried box
def test_carried_box_weight_is_held_by_the_two_wrists(box_runs):
    for key in ("compliant", "stiff"):
        p = box_runs[key][1]
        assert p["weight_ratio"] == pytest.approx(1.0, abs=0.02), key


def test_compliant_relative_task_keeps_the_squeeze_under_its_bound(box_runs):
    pc = box_runs["compliant"][1]
    ps = box_runs["stiff"][1]
    bound = box_runs["setup"].cfg.mating.compliance.bound
    assert pc["within_bound"] is True and pc["squeeze_carry_max"] <= bound
    assert ps["squeeze_carry_max"] > bound  # without it the taught gap squeezes the box
    assert pc["squeeze_carry_rms"] < 0.25 * ps["squeeze_carry_rms"]
    assert pc["shift_max"] > 0.5 * box_runs["setup"].cfg.parts.misfit  # it gave way


def test_carried_box_follows_the_path(box_runs):
    for key in ("compliant", "stiff"):
        rec, p = box_runs[key]
        assert p["box_position_error_max"] < 0.01, key  # m, along a 0.1 m path
        assert p["box_rotation_error_max"] < 0.02, key
        assert p["grasp_error_max"] < 5e-4, key
        assert p["contact_force_max"] == 0.0  # one part: nothing between parts


def test_held_run_round_trips_through_its_file(box_runs, tmp_path):
    rec = box_runs["compliant"][0]
    path = save_run(rec, tmp_path / "r.npz", "abc")
    back, digest = load_run(path)
    assert digest == "abc" and back.held and back.event is None
    assert np.array_equal(back.wrench, rec.wrench) and np.array_equal(back.shift, rec.shift)


def test_position_servos_carry_the_box_too():
    setup = rx.build(_cfg("robot_carry_box.toml", duration=1.5,
                          **{"physics.servo": "position"}))
    assert setup.dm.actuator_kind == "position"
    rec, p = _metrics(setup, "symmetric")
    assert rec.event is None and p["grasp_error_max"] < 5e-4
    assert np.all(np.isfinite(rec.wrench))


def test_admittance_rule():
    a = RelativeAdmittance(gain=0.01, max_shift=0.002)
    r1 = np.eye(3)
    for _ in range(10):
        a.update(np.array([0.0, 5.0, 0.0]), r1, 0.01)
    assert a.shift[1] == pytest.approx(0.002)  # capped
    a.reset()
    assert not a.shift.any()
    with pytest.raises(InvalidInputError, match="gain"):
        RelativeAdmittance(gain=-1.0)


# --------------------------------------------------------------------- files
@pytest.mark.parametrize(("change", "match"), [
    ({"mode": "kinematic"}, "mode = 'dynamic'"),
    ({"model.name": "yumi"}, "'default' and 'panda_pair'"),
    ({"mating.offset": [0.0, 0.1, 0.0]}, "sets the relative task itself"),
    ({"parts.mass": 2.0}, "do not apply to scene 'peg_in_hole'"),
])
def test_bad_parts_files_are_one_clear_error(change, match):
    with pytest.raises(ScenarioError, match=match):
        _cfg("robot_peg_in_hole.toml", **change)


def test_compliance_needs_a_box():
    with pytest.raises(ScenarioError, match="carry_box"):
        _cfg("robot_peg_in_hole.toml", **{"mating.compliance": {"gain": 0.01}})


def test_experiment_writes_the_parts_figure_and_the_viewer_shows_the_parts(tmp_path):
    from dualarm.viewer.data import load_run_dir
    from dualarm.viewer.geometry import geom_meshes
    from dualarm.viewer.replay import replay

    cfg = _cfg("robot_carry_box.toml", duration=1.0, variants=["symmetric"])
    res = rx.run_experiment(cfg, tmp_path)
    assert (tmp_path / "parts.png").stat().st_size > 10_000
    assert res.metrics["variants"]["symmetric"]["parts"]["scene"] == "carry_box"
    header, rows = rx.parts_rows(res.metrics)
    assert header == rx.BOX_HEADER and len(rows) == 1
    run = load_run_dir(tmp_path)
    dm = run.dm
    gids = [g.geom_id for g in geom_meshes(dm.model)]
    box = dm.model.geom("box_body").id
    assert box in gids  # the viewer draws the part
    rec = run.records["symmetric"]
    rp = replay(dm, rec.t, rec.q, gids, rec.qpos)
    i = gids.index(box)
    moved = np.linalg.norm(rp.geom_pos[-1, i] - rp.geom_pos[0, i])
    want = np.linalg.norm(rec.part_pose[-1, 0, :3] - rec.part_pose[0, 0, :3])
    # the part rides with the hands (the recorded poses are MuJoCo's xpos after mj_step, from
    # the state before its last integration: one physics step, 1 ms, behind qpos)
    assert moved == pytest.approx(want, abs=5e-4) and moved > 1e-2


def test_compiled_measurements_match_a_numpy_reference(peg_setup):
    """The compiled measurements against the formulas written out in numpy."""
    from dualarm.robot import wrench as W
    from dualarm.rotations import quat_conj, quat_mul, quat_rotate

    dm, held = peg_setup.dm, peg_setup.held
    m = dm.model
    d = mujoco.MjData(m)
    d.qpos[:] = dm.qpos_home
    d.qpos[dm.qpos_idx] = held.q0
    for _ in range(40):
        mujoco.mj_step(m, d)
    out = W.measure(dm, d, held)
    g = m.opt.gravity
    for arm in (0, 1):  # f = R_s f_s + m_h g; tau = R_s tau_s + (s - p) x R_s f_s + (c - p) x m_h g
        site, (fa, ta) = held.sensor_sites[arm], held.sensor_adr[arm]
        rs = d.site_xmat[site].reshape(3, 3)
        f_s, t_s = rs @ d.sensordata[fa:fa + 3], rs @ d.sensordata[ta:ta + 3]
        body = held.tool_bodies[arm]
        mh = m.body_subtreemass[body]
        p = d.site_xpos[dm.site_ids[arm]]
        f = f_s + mh * g
        tau = t_s + np.cross(d.site_xpos[site] - p, f_s) + np.cross(d.subtree_com[body] - p,
                                                                      mh * g)
        assert np.allclose(out[6 * arm:6 * arm + 3], f, rtol=1e-12, atol=1e-12)
        assert np.allclose(out[6 * arm + 3:6 * arm + 6], tau, rtol=1e-12, atol=1e-12)
        eq, hand, part = held.welds[arm], held.tool_bodies[arm], held.parts[held.weld_parts[arm]]
        want_p = d.xpos[hand] + quat_rotate(d.xquat[hand], m.eq_data[eq, 3:6])
        want_q = quat_mul(d.xquat[hand], m.eq_data[eq, 6:10])
        dq = quat_mul(quat_conj(want_q), d.xquat[part])
        assert out[12 + 2 * arm] == pytest.approx(np.linalg.norm(d.xpos[part] - want_p),
                                                  rel=1e-9, abs=1e-15)
        assert out[13 + 2 * arm] == pytest.approx(
            2 * np.arctan2(np.linalg.norm(dq[1:]), abs(dq[0])), rel=1e-9, abs=1e-12)
    assert np.array_equal(out[16:30].reshape(2, 7), W.part_poses(d, held))
    # the insertion: the tip's depth below the real mouth along the block's z
    peg, block = held.parts
    tip = d.xpos[peg] + d.xmat[peg].reshape(3, 3) @ [0, 0, held.scene.peg_length]
    rb = d.xmat[block].reshape(3, 3)
    local = rb.T @ (tip - d.xpos[block]) - held.scene.hole_mouth_block()
    assert out[37] == pytest.approx(local[2], abs=1e-12)
    assert out[38] == pytest.approx(np.hypot(local[0], local[1]), abs=1e-12)
    assert np.all(np.isnan(out[30:37]))  # no part held by both hands


def test_the_box_at_rest_is_in_balance(box_runs):
    """At rest the two hands' wrenches hold the box's weight and nothing else: forces and
    moments about its centre balance its weight (the torque terms of the wrist wrench)."""
    rec, _ = box_runs["stiff"]
    setup = box_runs["setup"]
    k = -1
    w = rec.wrench[k]
    c = rec.part_pose[k, 0, :3]
    mass = setup.cfg.parts.mass
    g = setup.dm.model.opt.gravity
    from dualarm.robot.kinematics import Kinematics

    ks = Kinematics(setup.dm).update(rec.q_final)
    net_f = w[0, :3] + w[1, :3] + mass * g
    net_t = (w[0, 3:] + w[1, 3:] + np.cross(ks.p1 - c, w[0, :3]) + np.cross(ks.p2 - c, w[1, :3]))
    assert np.linalg.norm(net_f) < 0.02 * mass * 9.81
    assert np.linalg.norm(net_t) < 0.02 * mass * 9.81 * 0.1  # N m: 2 % of m g at 0.1 m


def test_a_jammed_run_round_trips_and_the_detector_starts_afresh(tmp_path):
    setup = rx.build(_cfg("robot_peg_in_hole.toml", **TOO_BIG))
    jam = setup.jam_detector()
    from dualarm.control import run_dynamic

    cfg = setup.cfg
    runs = [run_dynamic(setup.dm, setup.controller("symmetric"), setup.q0, cfg.rate_hz,
                        cfg.duration, cfg.physics_dt, held=setup.held, jam=jam) for _ in range(2)]
    assert runs[0].event is not None and runs[0].event == runs[1].event  # the same run twice
    path = save_run(runs[0], tmp_path / "jam.npz", "h")
    back, _ = load_run(path)
    assert back.event == runs[0].event and back.t.shape == runs[0].t.shape
    assert np.array_equal(back.insertion, runs[0].insertion)


def test_held_parts_refuse_another_model_or_start(peg_setup):
    from dualarm.control import run_dynamic
    from dualarm.robot.model import load_default

    ctrl = peg_setup.controller("symmetric")
    with pytest.raises(InvalidInputError, match="belong to model"):
        run_dynamic(load_default(), ctrl, peg_setup.q0, held=peg_setup.held)
    with pytest.raises(InvalidInputError, match="q0 must be the start"):
        run_dynamic(peg_setup.dm, ctrl, np.zeros(14), held=peg_setup.held)
    with pytest.raises(InvalidInputError, match="clearance \\+ chamfer"):
        PegInHole(misplacement=(0.005, 0.0))
    with pytest.raises(ScenarioError, match="applies to held-parts scenes"):
        rx.parse_experiment({**rx.builtin_experiment().model_dump(), "mode": "dynamic",
                             "physics": {"servo": "position"}})


def _payload_by_mj_jac(dm, data, held):
    """The payload torques from MuJoCo's own ``mj_jac`` (the reference of the kernel)."""
    m = dm.model
    tau = np.zeros(m.nv)
    jac = np.zeros((3, m.nv))
    for arm in (0, 1):
        part = held.weld_parts[arm]
        n = sum(1 for p in held.weld_parts if p == part)
        body = held.parts[part]
        mujoco.mj_jac(m, data, jac, None, data.xipos[body], held.tool_bodies[arm])
        tau -= jac.T @ (float(m.body_mass[body]) * m.opt.gravity / n)
    return tau


@pytest.mark.parametrize("scene", [PegInHole(), CarriedBox()])
def test_payload_torques_are_mj_jac_transposed_times_the_weight(scene):
    from dualarm.robot.wrench import payload_torques

    dm, held = build_scene(scene)
    m = dm.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    for _ in range(5):  # joints away from home, so that every column of J matters
        q = dm.q_home + rng.uniform(-0.3, 0.3, len(dm.q_home))
        d.qpos[:] = dm.qpos(np.clip(q, dm.q_min, dm.q_max))
        mujoco.mj_forward(m, d)
        want = _payload_by_mj_jac(dm, d, held)
        got = payload_torques(dm, d, held)
        assert np.abs(want).max() > 1.0  # the parts weigh something at the arms' joints
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
        into = np.full(m.nv, 7.0)  # written in place, the old content replaced
        assert payload_torques(dm, d, held, into) is into
        np.testing.assert_array_equal(into, got)


def test_payload_torques_refuse_an_output_of_the_wrong_shape_or_type():
    from dualarm.robot.wrench import payload_torques

    dm, held = build_scene(CarriedBox())
    d = mujoco.MjData(dm.model)
    mujoco.mj_forward(dm.model, d)
    nv = dm.model.nv
    for bad in (np.zeros(nv - 1), np.zeros(nv, np.float32), np.zeros((nv, 2))[:, 0]):
        with pytest.raises(InvalidInputError, match=f"shape \\({nv},\\)"):
            payload_torques(dm, d, held, bad)
