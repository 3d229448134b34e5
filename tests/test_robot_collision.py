"""Geom-pair distances, default pairs and the velocity-damper rows (robot/collision.py)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from dualarm.errors import InvalidInputError
from dualarm.robot import collision as col
from dualarm.robot.model import DualArmModel, available_models, load_model

DETECT = 0.10


@pytest.fixture(scope="module")
def dm() -> DualArmModel:
    return load_model("default")


@pytest.fixture(scope="module")
def cm(dm: DualArmModel) -> col.CollisionModel:
    return col.CollisionModel(dm, detection_distance=DETECT)


def _closer(dm: DualArmModel, s: float) -> np.ndarray:
    """Home with both shoulders turned by s (rad) towards the other arm."""
    q = dm.q_home.copy()
    q[0] -= s
    q[dm.n_arm1] += s
    return q


def _data(dm: DualArmModel, q: np.ndarray) -> mujoco.MjData:
    d = mujoco.MjData(dm.model)
    d.qpos[:] = dm.qpos_home
    d.qpos[dm.qpos_idx] = q
    mujoco.mj_kinematics(dm.model, d)
    return d


def _dist(dm: DualArmModel, q: np.ndarray, g1: int, g2: int) -> float:
    d = _data(dm, q)
    return float(mujoco.mj_geomDistance(dm.model, d, g1, g2, 1.0, None))


def _jacobian_rows(dm: DualArmModel, cm: col.CollisionModel, q: np.ndarray):
    """Distance-Jacobian rows (-G) from `rows`, with the pair index of each row."""
    d = _data(dm, q)
    G = np.full((cm.n_pairs, dm.n_joints), np.nan)
    h = np.full(cm.n_pairs, np.nan)
    r = cm.rows(d, None, 0.0, 1.0, 1.0, G, h)
    dist, fromto = cm.distances(d)
    idx = np.flatnonzero(dist < DETECT)
    assert r == idx.size  # no degenerate normals at these configurations
    np.testing.assert_allclose(h[:r], dist[idx], rtol=0, atol=1e-12)  # gain = dt = 1
    return -G[:r], idx, dist, fromto


def test_jacobian_matches_finite_difference(dm, cm):
    rng = np.random.default_rng(0)
    eps = 1e-6
    checked = 0
    for _ in range(12):
        q = _closer(dm, rng.uniform(0.12, 0.19)) + rng.normal(0.0, 0.03, dm.n_joints)
        J, idx, dist, fromto = _jacobian_rows(dm, cm, q)
        for row, i in zip(J, idx, strict=True):
            if dist[i] <= 1e-4 or np.linalg.norm(fromto[i, 3:] - fromto[i, :3]) < 1e-6:
                continue  # touching / degenerate nearest points
            g1, g2 = (int(g) for g in cm.pairs.ids[i])
            for _ in range(3):
                v = rng.normal(size=dm.n_joints)
                v /= np.linalg.norm(v)
                d0 = _dist(dm, q, g1, g2)
                dp = _dist(dm, q + eps * v, g1, g2)
                dn = _dist(dm, q - eps * v, g1, g2)
                fd = (dp - dn) / (2 * eps)
                # skip a switch of the nearest feature (one-sided slopes disagree)
                if abs((dp - d0) / eps - (d0 - dn) / eps) > 1e-4 * max(1.0, abs(fd)):
                    continue
                an = float(row @ v)
                scale = max(abs(an), 1e-3 * np.linalg.norm(row))
                assert abs(fd - an) <= 1e-5 * scale + 1e-9, (cm.pairs.names[i], fd, an)
                checked += 1
    assert checked >= 30


def test_kernel_rows_match_mj_jac_reference(dm, cm):
    q = _closer(dm, 0.2)
    d = _data(dm, q)
    cols = dm.dof_idx[: dm.n_arm1]  # arm 1's columns only
    G = np.zeros((cm.n_pairs, cols.size))
    h = np.zeros(cm.n_pairs)
    r = cm.rows(d, cols, 0.01, 0.5, 0.002, G, h)
    dist, fromto = cm.distances(d)
    mujoco.mj_comPos(dm.model, d)
    ref_G, ref_h = [], []
    for i in np.flatnonzero(dist < DETECT):
        row = cm.jacobian_row(d, int(i), float(dist[i]), fromto[i])
        assert row is not None
        ref_G.append(-row[cols])
        ref_h.append(0.5 * (dist[i] - 0.01) / 0.002)
    assert r == len(ref_G) > 5
    np.testing.assert_allclose(G[:r], np.array(ref_G), atol=1e-12)
    np.testing.assert_allclose(h[:r], ref_h, atol=1e-9)


def test_distance_negative_when_penetrating(dm, cm):
    d = _data(dm, _closer(dm, 0.22))  # about 16 mm deep (deeper, box-box EPA picks z)
    dist, fromto = cm.distances(d)
    i = cm.pairs.index("left_hand/#0", "right_hand/#0")
    assert dist[i] < -0.01
    # the damper's normal still points from geom 1 to geom 2 (from left to right hand)
    n = cm.normal(d, i, float(dist[i]), fromto[i])
    c1, c2 = d.geom_xpos[cm.pairs.ids[i]]
    assert n is not None and float(n @ (c2 - c1)) > 0.0
    # separated at home
    dist0, _ = cm.distances(_data(dm, dm.q_home))
    assert dist0.min() > 0.1


def test_default_pairs_structure(dm):
    m = dm.model
    p = col.default_pairs(dm)
    assert len(p) == 132
    parent = m.body_parentid
    for g1, g2 in p.ids:
        b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
        assert b1 != b2 and parent[b1] != b2 and parent[b2] != b1
    names = set(p.names)
    for a, b in [
        ("left_link6/#0", "right_link6/#0"),
        ("left_link7/#0", "right_link7/#0"),
        ("left_hand/#0", "right_hand/#0"),
        ("left_link6/#1", "right_hand/#1"),
        ("left_link3/#0", "right_link3/#0"),
        ("left_hand/#0", "table_top"),
        ("right_link4/#0", "table_top"),
    ]:
        assert (a, b) in names, (a, b)
    flat = {n for pair in p.names for n in pair}
    assert not any(n.startswith(("left_link0", "left_link1", "left_link2")) for n in flat)
    assert ("left_link3/#0", "table_top") not in names  # table pairs from link 4 only
    # ids and names agree
    for (g1, g2), (n1, n2) in zip(p.ids, p.names, strict=True):
        assert col.geoms_of(m, n1)[0] == g1 and col.geoms_of(m, n2)[0] == g2


def test_default_pairs_other_models():
    pp = col.default_pairs(load_model("panda_pair"))
    assert len(pp) == 33
    assert ("left_panda_link7/#0", "right_panda_link7/#0") in pp.names
    assert ("left_panda_link4/#0", "table_top") in pp.names
    if "yumi" in available_models():
        try:
            ym = load_model("yumi")
        except Exception:  # pragma: no cover - optional package broken
            return
        yp = col.default_pairs(ym)
        assert len(yp) == 25  # no table: arm-arm only
        assert all("collision" in a and "collision" in b for a, b in yp.names)


def test_pairs_excludes_same_and_adjacent_bodies(dm):
    m = dm.model
    p = col.pairs(m, ["left_link5", "left_link6"], ["left_link6", "left_link7", "right_link6"])
    bodies = {(m.body(m.geom_bodyid[a]).name, m.body(m.geom_bodyid[b]).name) for a, b in p.ids}
    assert bodies == {
        ("left_link5", "left_link7"),
        ("left_link5", "right_link6"),
        ("left_link6", "right_link6"),
    }
    # an unordered pair appears once
    q = col.pairs(m, ["left_hand", "right_hand"], ["left_hand", "right_hand"])
    assert len(q) == 9


def test_unknown_names_suggest(dm):
    m = dm.model
    with pytest.raises(InvalidInputError, match="left_hand"):
        col.geoms_of(m, "left_hnd")
    with pytest.raises(InvalidInputError, match="table_top"):
        col.pairs(m, "left_hand", ["table_tp"])
    with pytest.raises(InvalidInputError, match="left_hand/#2"):
        col.geoms_of(m, "left_hand/#7")
    with pytest.raises(ValueError):
        col.geoms_of(m, "nothing_like_it_at_all")


def test_rows_none_when_far(dm, cm):
    d = _data(dm, dm.q_home)
    G = np.full((cm.n_pairs, dm.n_joints), 7.0)
    h = np.full(cm.n_pairs, 7.0)
    assert cm.rows(d, None, 0.01, 0.5, 0.002, G, h) == 0
    assert np.all(G == 7.0) and np.all(h == 7.0)
    with pytest.raises(InvalidInputError):
        cm.rows(d, None, 0.01, 0.5, 0.002, G[:3], h)


def test_broad_phase_keeps_every_near_pair(dm, cm):
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = _closer(dm, rng.uniform(0.0, 0.35)) + rng.normal(0.0, 0.2, dm.n_joints)
        d = _data(dm, q)
        dist, _ = cm.distances(d)
        near = set(cm.near_pairs(d).tolist())
        assert set(np.flatnonzero(dist < DETECT).tolist()) <= near


def test_trajectory_clearance(dm):
    s = np.linspace(0.0, 0.25, 16)
    qs = np.array([_closer(dm, v) for v in s])
    c = col.trajectory_clearance(dm, qs)
    assert c.per_tick.shape == (16,)
    assert np.all(np.diff(c.per_tick) <= 1e-12)  # the arms only approach
    assert c.tick == 15 and c.min_distance == pytest.approx(c.per_tick[-1])
    assert c.min_distance < 0 < c.per_tick[0]
    assert c.pair == ("left_hand/#0", "right_hand/#0")
    cm = col.CollisionModel(dm)
    dist0, _ = cm.distances(_data(dm, qs[0]))
    assert c.per_tick[0] == pytest.approx(dist0.min())
    with pytest.raises(InvalidInputError):
        col.trajectory_clearance(dm, qs[:, :5])


def test_compiled_distances_are_mujocos_to_the_bit(dm, cm):
    from dualarm.robot import mj_native

    if not mj_native.GEOM_DISTANCE:
        pytest.skip("no MuJoCo shared library next to the bindings on this platform")
    rng = np.random.default_rng(3)
    near = np.arange(cm.n_pairs, dtype=np.intp)
    for s in (0.0, 0.2, 0.35):
        q = _closer(dm, s) + rng.normal(0.0, 0.05, dm.n_joints)
        d = _data(dm, q)
        dist = np.full(cm.n_pairs, np.nan)
        fromto = np.full((cm.n_pairs, 6), np.nan)
        hits = mj_native._geom_distances(mj_native.GEOM_DISTANCE, dm.model._address,
                                         d._address, near, cm.n_pairs, cm.g1, cm.g2, DETECT,
                                         dist, fromto)
        ref_ft = np.zeros(6)
        for k in range(cm.n_pairs):
            ref = mujoco.mj_geomDistance(dm.model, d, int(cm.g1[k]), int(cm.g2[k]), DETECT,
                                         ref_ft)
            assert dist[k] == ref and np.array_equal(fromto[k], ref_ft), k
        assert hits == np.count_nonzero(dist < DETECT)


def test_rows_are_the_same_with_and_without_the_compiled_distances(dm, cm, monkeypatch):
    from dualarm.robot import mj_native

    assert cm._native  # capsules and boxes: the compiled path where the library is found
    d = _data(dm, _closer(dm, 0.3))
    out = []
    for fn in (mj_native.GEOM_DISTANCE, 0):
        monkeypatch.setattr(mj_native, "GEOM_DISTANCE", fn)
        G = np.full((cm.n_pairs, dm.n_joints), np.nan)
        h = np.full(cm.n_pairs, np.nan)
        r = cm.rows(d, None, 0.01, 0.5, 0.002, G, h)
        out.append((r, G[:r].copy(), h[:r].copy(), cm.last_near))
    assert out[0][0] == out[1][0] > 5
    assert out[0][3] == out[1][3] >= out[0][0]
    np.testing.assert_array_equal(out[0][1], out[1][1])
    np.testing.assert_array_equal(out[0][2], out[1][2])


def test_meshes_keep_the_bindings_guarded_distances():
    from dualarm.robot import mj_native

    dm = load_model("yumi")  # mesh geoms: an error inside MuJoCo must stay a Python error
    cm = col.CollisionModel(dm)
    assert not cm._native
    assert mj_native.PRIMITIVE_GEOMS.isdisjoint({int(mujoco.mjtGeom.mjGEOM_MESH),
                                                 int(mujoco.mjtGeom.mjGEOM_HFIELD),
                                                 int(mujoco.mjtGeom.mjGEOM_SDF)})


def test_native_rows_refuse_data_of_another_model(dm, cm):
    from dualarm.robot import mj_native

    if not mj_native.GEOM_DISTANCE:
        pytest.skip("no MuJoCo shared library next to the bindings on this platform")
    other = load_model("yumi")
    d = mujoco.MjData(other.model)
    mujoco.mj_kinematics(other.model, d)
    G, h = np.zeros((cm.n_pairs, dm.n_joints)), np.zeros(cm.n_pairs)
    if d.geom_xpos.shape[0] == dm.model.ngeom:
        pytest.skip("the two models happen to have as many geoms")
    with pytest.raises(InvalidInputError, match="geoms"):
        cm.rows(d, None, 0.01, 0.5, 0.002, G, h)


def test_rows_follow_the_columns_asked_for_then_the_models_again(dm, cm):
    d = _data(dm, _closer(dm, 0.3))
    G = np.zeros((cm.n_pairs, dm.n_joints))
    h = np.zeros(cm.n_pairs)
    r0 = cm.rows(d, None, 0.01, 0.5, 0.002, G, h)
    first = G[:r0].copy()
    rev = np.asarray(dm.dof_idx)[::-1].copy()  # the same dofs, columns reversed
    r1 = cm.rows(d, rev, 0.01, 0.5, 0.002, G, h)
    assert r1 == r0 > 0
    np.testing.assert_array_equal(G[:r1], first[:, ::-1])
    r2 = cm.rows(d, None, 0.01, 0.5, 0.002, G, h)
    assert r2 == r0
    np.testing.assert_array_equal(G[:r2], first)


def _every_pair(dm: DualArmModel, qs: np.ndarray, gp: col.GeomPairs,
                distmax: float = col.FAR_DISTANCE) -> tuple[np.ndarray, int, int]:
    """Every pair at every tick through the bindings: (per tick minimum, tick, first pair)."""
    d = mujoco.MjData(dm.model)
    d.qpos[:] = dm.qpos_home
    per_tick = np.empty(len(qs))
    best, best_t, best_i = np.inf, 0, 0
    for t, q in enumerate(qs):
        d.qpos[dm.qpos_idx] = q
        mujoco.mj_kinematics(dm.model, d)
        dist = [mujoco.mj_geomDistance(dm.model, d, int(a), int(b), distmax, None)
                for a, b in gp.ids]
        i = int(np.argmin(dist))  # the first pair of the smallest
        per_tick[t] = dist[i]
        if dist[i] < best:
            best, best_t, best_i = dist[i], t, i
    return per_tick, best_t, best_i


@pytest.mark.parametrize("native", [True, False])
def test_trajectory_clearance_measures_only_what_can_be_closest(dm, native, monkeypatch):
    """The bounded search gives what measuring every pair at every tick gives, to the bit:
    apart, near and interpenetrating arms, a distance cap below some pairs, and a tie."""
    if not native:
        monkeypatch.setattr(col.mj_native, "GEOM_DISTANCE", 0)
    elif not col.mj_native.GEOM_DISTANCE:
        pytest.skip("MuJoCo's C library is not reachable here")
    rng = np.random.default_rng(3)
    qs = np.array([_closer(dm, s) + rng.normal(0.0, 0.15, dm.n_joints)
                   for s in rng.uniform(0.0, 0.35, 40)])
    gp = col.default_pairs(dm)
    for distmax in (col.FAR_DISTANCE, 0.05):
        c = col.trajectory_clearance(dm, qs, distmax=distmax)
        per_tick, t, i = _every_pair(dm, qs, gp, distmax)
        np.testing.assert_array_equal(c.per_tick, per_tick)
        assert (c.tick, c.pair_index, c.pair) == (t, i, gp.names[i])
    assert c.per_tick.min() < 0 < c.per_tick.max()  # both sides of contact were visited
    # every pair beyond the cap at home: all capped, the first pair is reported, as the
    # full loop reports it
    home = np.array([dm.q_home])
    for distmax in (1e-3, 0.05):
        c0 = col.trajectory_clearance(dm, home, distmax=distmax)
        per_tick, t, i = _every_pair(dm, home, gp, distmax)
        assert (c0.min_distance, c0.pair_index) == (per_tick[0], i) == (distmax, 0)
    # a tie: the same pair twice after a farther one, the first of the two is reported
    j = c.pair_index
    k = (j + 1) % len(gp)
    tie = col.GeomPairs(gp.ids[[k, j, j]], (gp.names[k], gp.names[j], gp.names[j]))
    c2 = col.trajectory_clearance(dm, qs[c.tick:c.tick + 1], tie)
    assert (c2.min_distance, c2.pair_index) == (c.min_distance, 1)


def test_trajectory_clearance_refuses_what_its_compiled_search_cannot_read(dm):
    """Geom ids the model does not have and a distance cap that is not a distance are
    refused by name before any compiled read."""
    q = dm.q_home[None, :]
    bad = col.GeomPairs([[0, dm.model.ngeom]], (("a", "b"),))
    with pytest.raises(InvalidInputError, match=rf"geom ids must be in \[0, {dm.model.ngeom}\)"):
        col.trajectory_clearance(dm, q, bad)
    for distmax in (0.0, -1.0, float("nan"), float("inf"), "1", True):
        with pytest.raises(InvalidInputError, match="distmax must be a finite distance > 0"):
            col.trajectory_clearance(dm, q, distmax=distmax)  # type: ignore[arg-type]
    assert col.trajectory_clearance(dm, q, distmax=np.float32(0.5)).min_distance <= 0.5
