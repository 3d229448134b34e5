"""Geom-pair distances and a velocity-damper collision constraint for two-arm models.

The shipped models disable contacts (every arm geom has ``contype = conaffinity = 0``), so
distances are not taken from ``data.contact`` but from :func:`mujoco.mj_geomDistance`,
which works for any pair of geoms regardless of their contact bits. For a pair
``(g1, g2)`` it returns the signed distance ``d`` (m; negative when the geoms penetrate,
``-d`` is then the penetration depth) and the nearest points ``x1`` on ``g1`` and ``x2``
on ``g2`` (world frame, m). When the geoms separate, ``x2 - x1 = d n`` with ``n`` the unit
separating normal from ``g1`` to ``g2``; when they penetrate MuJoCo returns the deepest
points, so ``x2 - x1 = d n`` still holds with ``d < 0``, i.e. ``x2 - x1`` points *against*
``n``. This module therefore uses ``n = sign(d) (x2 - x1) / |x2 - x1|``.

Distance rate. With ``x1`` attached to the body of ``g1`` and ``x2`` to the body of
``g2``, the translational Jacobians ``J_p(x)`` (3 x nv, m per joint unit) give

    d_dot = n^T (J_p(x2) - J_p(x1)) qdot                                  (m/s)

(the envelope theorem: the motion of the nearest points along the surfaces does not change
``d`` to first order). Restricted to the controlled dof columns this is one row of the
distance Jacobian.

Velocity damper (Faverjon & Tournassoud 1987, as mink's ``CollisionAvoidanceLimit``): for
every pair closer than the detection distance ``d_i`` (m),

    d_dot >= -gain (d - d_s) / dt      <=>      G qdot <= h,
    G = -n^T (J_p(x2) - J_p(x1)),   h = gain (d - d_s) / dt,

with the safety margin ``d_s`` (m), a dimensionless ``gain`` in (0, 1] and the control step
``dt`` (s): in one step the pair closes at most the fraction ``gain`` of the distance left
to the margin, so ``d`` never crosses ``d_s`` in the linearised model (and a pair already
inside the margin is pushed out at that rate).

Broad phase: a pair cannot be closer than ``|c1 - c2| - r1 - r2`` where ``c`` is the geom
centre (``data.geom_xpos``) and ``r`` its bounding-sphere radius (``model.geom_rbound``;
0 for planes, treated as infinite), so :meth:`CollisionModel.rows` calls
``mj_geomDistance`` only for pairs whose lower bound is below the detection distance
(a compiled numba loop).

Default pairs (:func:`default_pairs`): see its docstring; measured counts are
``default``: 132 pairs (100 arm-arm, 32 arm-table), ``panda_pair``: 33 (25 arm-arm, 8
arm-table), ``yumi``: 25 arm-arm (no table).
"""

from __future__ import annotations

import difflib
import math
import numbers
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from dualarm.errors import InvalidInputError, ModelError
from dualarm.robot import mj_native
from dualarm.robot.model import DualArmModel

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

GeomSpec = str | Sequence[str]
"""A geom set specification: a geom name, a body name (that body's own geoms), an unnamed geom as
``"body/#i"`` (the i-th geom of that body), or a sequence of these."""

DEGENERATE_FROMTO = 1e-9
"""``|x2 - x1|`` (m) below which the nearest points do not define a normal and the geom-centre
direction is used instead."""
FAR_DISTANCE = 10.0
"""Default ``distmax`` (m) of :meth:`CollisionModel.distances` and :func:`trajectory_clearance`:
pairs farther than this report exactly this value."""
_MENAGERIE_VISUAL, _MENAGERIE_COLLISION = 2, 3
"""Geom groups that the MuJoCo Menagerie uses for visual (2) and collision (3) geoms."""

_OBJ_GEOM = mujoco.mjtObj.mjOBJ_GEOM
_OBJ_BODY = mujoco.mjtObj.mjOBJ_BODY
_UNNAMED = re.compile(r"^(?P<body>.+)/#(?P<i>\d+)$")


# ----------------------------------------------------------------------------- naming


def geom_name(model: mujoco.MjModel, geom: int) -> str:
    """The geom's name, or ``"body/#i"`` (i-th geom of its body) for an unnamed geom."""
    name = mujoco.mj_id2name(model, _OBJ_GEOM, int(geom))
    if name:
        return str(name)
    body = int(model.geom_bodyid[geom])
    bname = mujoco.mj_id2name(model, _OBJ_BODY, body) or f"body{body}"
    return f"{bname}/#{int(geom) - int(model.body_geomadr[body])}"


def _body_name(model: mujoco.MjModel, body: int) -> str:
    return str(mujoco.mj_id2name(model, _OBJ_BODY, int(body)) or f"body{body}")


def _body_geoms(model: mujoco.MjModel, body: int) -> list[int]:
    start, num = int(model.body_geomadr[body]), int(model.body_geomnum[body])
    return list(range(start, start + num)) if start >= 0 else []


@dataclass(frozen=True, eq=False)
class GeomPairs:
    """Geom pairs whose distances are monitored.

    Attributes:
        ids: Geom ids, int array of shape ``(k, 2)`` (read-only).
        names: ``(name1, name2)`` per pair (see :func:`geom_name`).

    """

    ids: IntArray
    names: tuple[tuple[str, str], ...]

    def __post_init__(self) -> None:
        ids = np.array(self.ids, dtype=np.intp).reshape(-1, 2)
        if len(self.names) != ids.shape[0]:
            raise InvalidInputError(
                f"GeomPairs needs one name pair per id pair, got {ids.shape[0]} id pairs "
                f"and {len(self.names)} name pairs"
            )
        ids.setflags(write=False)
        object.__setattr__(self, "ids", ids)

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def __add__(self, other: GeomPairs) -> GeomPairs:
        """Union of two pair sets, in order, without repeating an (unordered) pair."""
        seen: set[tuple[int, int]] = set()
        ids: list[tuple[int, int]] = []
        names: list[tuple[str, str]] = []
        for src in (self, other):
            for (a, b), nm in zip(src.ids.tolist(), src.names, strict=True):
                key = (min(a, b), max(a, b))
                if key not in seen:
                    seen.add(key)
                    ids.append((a, b))
                    names.append(nm)
        return GeomPairs(np.array(ids, dtype=np.intp).reshape(-1, 2), tuple(names))

    def index(self, name1: str, name2: str) -> int:
        """Row of the pair ``(name1, name2)`` (either order).

        Raises:
            InvalidInputError: The pair is not in this set.

        """
        for i, (a, b) in enumerate(self.names):
            if (a, b) == (name1, name2) or (a, b) == (name2, name1):
                return i
        raise InvalidInputError(f"pair ({name1!r}, {name2!r}) is not among the {len(self)} pairs")


# ----------------------------------------------------------------------------- geom sets


def _unknown(model: mujoco.MjModel, spec: str) -> InvalidInputError:
    geoms = [geom_name(model, g) for g in range(model.ngeom)]
    bodies = [_body_name(model, b) for b in range(model.nbody)]
    close = difflib.get_close_matches(spec, geoms + bodies, n=3)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    shown = ", ".join(bodies[:40]) + (", ..." if len(bodies) > 40 else "")
    return InvalidInputError(
        f"{spec!r} is neither a geom nor a body of this model{hint} "
        f"(bodies: {shown}; geoms are named or 'body/#i')"
    )


def _resolve_one(model: mujoco.MjModel, spec: str) -> list[int]:
    if not isinstance(spec, str):
        raise InvalidInputError(
            f"a geom spec must be a geom or body name (str), got {spec!r} "
            f"of type {type(spec).__name__}"
        )
    g = mujoco.mj_name2id(model, _OBJ_GEOM, spec)
    if g >= 0:
        return [int(g)]
    b = mujoco.mj_name2id(model, _OBJ_BODY, spec)
    if b >= 0:
        return _body_geoms(model, b)
    m = _UNNAMED.match(spec)
    if m is not None:
        b = mujoco.mj_name2id(model, _OBJ_BODY, m.group("body"))
        if b >= 0:
            geoms = _body_geoms(model, b)
            i = int(m.group("i"))
            if i < len(geoms):
                return [geoms[i]]
            valid = ", ".join(f"{m.group('body')}/#{j}" for j in range(len(geoms)))
            raise InvalidInputError(
                f"{spec!r}: body {m.group('body')!r} has {len(geoms)} geoms "
                f"(valid: {valid or 'none'})"
            )
    raise _unknown(model, spec)


def geoms_of(model: mujoco.MjModel, spec: GeomSpec) -> IntArray:
    """Geom ids of a spec, in order of first appearance, without repeats.

    A spec is a geom name, a body name (all geoms attached to that body itself, not to its
    children), ``"body/#i"`` for the i-th geom of a body (how :func:`geom_name` names
    unnamed geoms), or a sequence of these.

    Raises:
        InvalidInputError: A name is neither a geom nor a body (the message suggests close
            names), or the spec selects no geom at all.

    """
    items: Iterable[str] = [spec] if isinstance(spec, str) else spec
    out: list[int] = []
    for item in items:
        for g in _resolve_one(model, item):
            if g not in out:
                out.append(g)
    if not out:
        raise InvalidInputError(f"geom spec {spec!r} selects no geom (its bodies have none)")
    return np.array(out, dtype=np.intp)


def _as_geoms(model: mujoco.MjModel, spec: GeomSpec | ArrayLike) -> IntArray:
    if isinstance(spec, str) or (
        isinstance(spec, Sequence) and len(spec) > 0 and all(isinstance(s, str) for s in spec)
    ):
        return geoms_of(model, spec)  # type: ignore[arg-type]
    ids = np.asarray(spec, dtype=np.intp).reshape(-1)
    bad = ids[(ids < 0) | (ids >= model.ngeom)]
    if bad.size:
        raise InvalidInputError(f"geom ids must be in [0, {model.ngeom}), got {bad.tolist()}")
    return ids


def pairs(model: mujoco.MjModel, a: GeomSpec | ArrayLike, b: GeomSpec | ArrayLike) -> GeomPairs:
    """All pairs ``(g1 in a, g2 in b)`` whose distance can change.

    ``a`` and ``b`` are geom specs (see :func:`geoms_of`) or arrays of geom ids. Excluded
    are: a geom with itself; two geoms of the same body; geoms of bodies in a direct
    parent-child relation (adjacent links always touch at their joint); and geoms of bodies
    rigidly welded together (same ``body_weldid``, e.g. two static bodies), whose distance
    is constant. An unordered pair appears once even if ``a`` and ``b`` overlap.

    Raises:
        InvalidInputError: Unknown names or out-of-range ids.

    """
    ga, gb = _as_geoms(model, a), _as_geoms(model, b)
    parent = model.body_parentid
    weld = model.body_weldid
    seen: set[tuple[int, int]] = set()
    ids: list[tuple[int, int]] = []
    for g1 in ga.tolist():
        b1 = int(model.geom_bodyid[g1])
        for g2 in gb.tolist():
            b2 = int(model.geom_bodyid[g2])
            if b1 == b2 or parent[b1] == b2 or parent[b2] == b1 or weld[b1] == weld[b2]:
                continue
            key = (min(g1, g2), max(g1, g2))
            if key in seen:
                continue
            seen.add(key)
            ids.append((g1, g2))
    names = tuple((geom_name(model, i), geom_name(model, j)) for i, j in ids)
    return GeomPairs(np.array(ids, dtype=np.intp).reshape(-1, 2), names)


# ----------------------------------------------------------------------------- defaults


def _subtree(model: mujoco.MjModel, root: int) -> list[int]:
    """Bodies at or below ``root`` (body ids are topologically sorted: parent < child)."""
    inside = np.zeros(model.nbody, dtype=bool)
    inside[root] = True
    for b in range(root + 1, model.nbody):
        inside[b] = inside[model.body_parentid[b]]
    return [int(b) for b in np.flatnonzero(inside)]


def _joint_body(dm: DualArmModel, arm: int, k: int) -> int:
    names = dm.joint_names[arm]
    if k >= len(names):
        raise ModelError(
            f"model {dm.name!r}: arm {arm + 1} has {len(names)} controlled joints, "
            f"default pairs need at least {k + 1}"
        )
    j = mujoco.mj_name2id(dm.model, mujoco.mjtObj.mjOBJ_JOINT, names[k])
    return int(dm.model.jnt_bodyid[j])


def collision_geoms(model: mujoco.MjModel, geoms: ArrayLike) -> IntArray:
    """The geoms of ``geoms`` that stand for the collision shape.

    Rule: geoms without size (``geom_rbound == 0``: planes, empty geoms) are dropped. If
    some body carries geoms of more than one group (a visual/collision split, as in the
    robosuite and Menagerie models), only the collision group is kept: the group(s) whose
    geoms are named ``*collision*``/``*_col*``; failing names, the Menagerie collision
    group 3 if present; failing that, every group (nothing can tell them apart). Models
    with a single group per body (``default``, ``panda_pair``) keep all sized geoms.
    """
    g = np.asarray(geoms, dtype=np.intp).reshape(-1)
    g = g[model.geom_rbound[g] > 0.0]
    groups_per_body: dict[int, set[int]] = {}
    for i in g.tolist():
        groups_per_body.setdefault(int(model.geom_bodyid[i]), set()).add(int(model.geom_group[i]))
    if not any(len(s) > 1 for s in groups_per_body.values()):
        return g
    named = {
        int(model.geom_group[i])
        for i in g.tolist()
        if re.search(r"collision|(^|_)col($|_)", geom_name(model, i), re.IGNORECASE)
    }
    if not named and np.any(model.geom_group[g] == _MENAGERIE_COLLISION):
        named = {_MENAGERIE_COLLISION}
    if not named:
        return g
    return g[np.isin(model.geom_group[g], sorted(named))]


def _arm_geoms(dm: DualArmModel, arm: int, from_joint: int) -> IntArray:
    """Collision geoms at or below the body of the arm's ``from_joint``-th joint (0-based)."""
    model = dm.model
    bodies = _subtree(model, _joint_body(dm, arm, from_joint))
    geoms = [g for b in bodies for g in _body_geoms(model, b)]
    return collision_geoms(model, geoms)


def default_pairs(dm: DualArmModel, table: str = "table") -> GeomPairs:
    """Sensible default pairs for a two-arm model, derived from its kinematic tree.

    * arm-arm: every collision geom of the bodies at or below the body of arm 1's 3rd
      controlled joint (link 3, ..., link 7, hand, fingers) against every such geom of
      arm 2 (the bases and shoulders of two side-by-side arms cannot meet);
    * arm-table: every collision geom at or below the body of each arm's 4th controlled
      joint (link 4 outward) against the geoms of the body named ``table``, if the model
      has one (no arm-table pairs otherwise).

    Which geoms are collision geoms: :func:`collision_geoms`. Pair counts of the shipped
    models: ``default`` 132 (100 + 32), ``panda_pair`` 33 (25 + 8), ``yumi`` 25 (no
    table).

    Raises:
        ModelError: An arm has fewer than 4 controlled joints.

    """
    model = dm.model
    out = pairs(model, _arm_geoms(dm, 0, 2), _arm_geoms(dm, 1, 2))
    tb = mujoco.mj_name2id(model, _OBJ_BODY, table)
    if tb >= 0:
        tgeoms = collision_geoms(model, _body_geoms(model, tb))
        if tgeoms.size:
            arms = np.concatenate([_arm_geoms(dm, 0, 3), _arm_geoms(dm, 1, 3)])
            out = out + pairs(model, arms, tgeoms)
    return out


# ----------------------------------------------------------------------------- kernel


@njit(cache=True, nogil=True)
def _box_gap(
    xpos: Array, xmat: Array, aabb: Array, g: int, p0: float, p1: float, p2: float
) -> float:  # pragma: no cover - compiled
    """Distance (m) from the world point ``p`` to geom ``g``'s bounding box (0 inside).

    The box is ``model.geom_aabb[g]`` (centre and half sizes in the geom frame), which
    contains the geom, so this is a lower bound of the point-to-geom distance.
    """
    dx = p0 - xpos[g, 0]
    dy = p1 - xpos[g, 1]
    dz = p2 - xpos[g, 2]
    acc = 0.0
    for a in range(3):
        # coordinate along the geom's local axis a (column a of the row-major xmat)
        loc = xmat[g, a] * dx + xmat[g, 3 + a] * dy + xmat[g, 6 + a] * dz - aabb[g, a]
        ex = abs(loc) - aabb[g, 3 + a]
        if ex > 0.0:
            acc += ex * ex
    return math.sqrt(acc)


@njit(cache=True, nogil=True)
def _broad_phase(
    xpos: Array,
    xmat: Array,
    aabb: Array,
    rbound: Array,
    g1: IntArray,
    g2: IntArray,
    reach: float,
    out: IntArray,
) -> int:  # pragma: no cover - compiled
    """Write into ``out`` the pairs that may come within ``reach`` (m); return their count.

    A pair is dropped if a lower bound of its distance is ``>= reach``: first the
    bounding spheres, ``|c1 - c2| - r1 - r2``; then each geom's oriented bounding box
    against the other's bounding sphere, ``dist(box1, c2) - r2`` and ``dist(box2, c1) - r1``.
    A geom with ``rbound == 0`` (plane) is never dropped.
    """
    count = 0
    for i in range(g1.shape[0]):
        a = g1[i]
        b = g2[i]
        ra = rbound[a]
        rb = rbound[b]
        if ra > 0.0 and rb > 0.0:
            dx = xpos[b, 0] - xpos[a, 0]
            dy = xpos[b, 1] - xpos[a, 1]
            dz = xpos[b, 2] - xpos[a, 2]
            lim = reach + ra + rb
            if dx * dx + dy * dy + dz * dz >= lim * lim:
                continue
            if _box_gap(xpos, xmat, aabb, a, xpos[b, 0], xpos[b, 1], xpos[b, 2]) - rb >= reach:
                continue
            if _box_gap(xpos, xmat, aabb, b, xpos[a, 0], xpos[a, 1], xpos[a, 2]) - ra >= reach:
                continue
        out[count] = i
        count += 1
    return count


@njit(cache=True, nogil=True)
def _damper_rows(
    near: IntArray,
    cnt: int,
    dist: Array,
    fromto: Array,
    geom_xpos: Array,
    g1: IntArray,
    g2: IntArray,
    b1: IntArray,
    b2: IntArray,
    moves: NDArray[np.bool_],
    col_body: IntArray,
    col_jnt: IntArray,
    col_slide: NDArray[np.bool_],
    xanchor: Array,
    xaxis: Array,
    detect: float,
    margin: float,
    scale: float,
    G: Array,
    h: Array,
) -> int:  # pragma: no cover - compiled
    """Velocity-damper rows of the narrow-phase results (see :meth:`CollisionModel.rows`).

    Column ``c`` of the point Jacobian of a point ``x`` on body ``b`` is
    ``axis_j x (x - anchor_j)`` for a hinge ``j`` (``axis_j`` for a slide) if the dof's body
    is ``b`` or an ancestor of it (``moves[col_body[c], b]``), else 0.
    """
    r = 0
    for k in range(cnt):
        d = dist[k]
        if d >= detect:
            continue
        i = near[k]
        x10 = fromto[k, 0]
        x11 = fromto[k, 1]
        x12 = fromto[k, 2]
        x20 = fromto[k, 3]
        x21 = fromto[k, 4]
        x22 = fromto[k, 5]
        n0 = x20 - x10
        n1 = x21 - x11
        n2 = x22 - x12
        norm = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        if norm < DEGENERATE_FROMTO:
            n0 = geom_xpos[g2[i], 0] - geom_xpos[g1[i], 0]
            n1 = geom_xpos[g2[i], 1] - geom_xpos[g1[i], 1]
            n2 = geom_xpos[g2[i], 2] - geom_xpos[g1[i], 2]
            norm = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            if norm < DEGENERATE_FROMTO:
                continue
        elif d < 0.0:
            norm = -norm
        n0 /= norm
        n1 /= norm
        n2 /= norm
        for c in range(col_body.shape[0]):
            cb = col_body[c]
            m1 = moves[cb, b1[i]]
            m2 = moves[cb, b2[i]]
            val = 0.0
            if m1 != m2 or m1:
                j = col_jnt[c]
                a0 = xaxis[j, 0]
                a1 = xaxis[j, 1]
                a2 = xaxis[j, 2]
                if col_slide[c]:
                    nd = n0 * a0 + n1 * a1 + n2 * a2
                    val = (nd if m2 else 0.0) - (nd if m1 else 0.0)
                else:
                    # n . (a x (x - p)) = (n x a) . (x - p)
                    c0 = n1 * a2 - n2 * a1
                    c1 = n2 * a0 - n0 * a2
                    c2 = n0 * a1 - n1 * a0
                    if m2:
                        val += (
                            c0 * (x20 - xanchor[j, 0])
                            + c1 * (x21 - xanchor[j, 1])
                            + c2 * (x22 - xanchor[j, 2])
                        )
                    if m1:
                        val -= (
                            c0 * (x10 - xanchor[j, 0])
                            + c1 * (x11 - xanchor[j, 1])
                            + c2 * (x12 - xanchor[j, 2])
                        )
            G[r, c] = -val
        h[r] = scale * (d - margin)
        r += 1
    return r


@njit(cache=True, nogil=True)
def _native_rows(
    fn: int,
    model: int,
    data: int,
    xpos: Array,
    xmat: Array,
    aabb: Array,
    rbound: Array,
    g1: IntArray,
    g2: IntArray,
    detect: float,
    near: IntArray,
    dist: Array,
    fromto: Array,
    b1: IntArray,
    b2: IntArray,
    moves: NDArray[np.bool_],
    col_body: IntArray,
    col_jnt: IntArray,
    col_slide: NDArray[np.bool_],
    xanchor: Array,
    xaxis: Array,
    margin: float,
    scale: float,
    G: Array,
    h: Array,
) -> tuple[int, int]:  # pragma: no cover - compiled
    """:func:`_broad_phase`, the distances by MuJoCo's C function and :func:`_damper_rows`.

    One compiled call instead of three (each call's arguments cost about 0.14 us apiece);
    the same functions on the same arrays, so the same rows. ``fn``, ``model``, ``data``: as
    for :func:`dualarm.robot.mj_native._geom_distances` (nothing is checked). Returns
    ``(rows written, pairs the broad phase passed)``.
    """
    cnt = _broad_phase(xpos, xmat, aabb, rbound, g1, g2, detect, near)
    hits = mj_native._geom_distances(fn, model, data, near, cnt, g1, g2, detect, dist, fromto)
    if hits == 0:
        return 0, cnt
    r = _damper_rows(near, cnt, dist, fromto, xpos, g1, g2, b1, b2, moves, col_body, col_jnt,
                     col_slide, xanchor, xaxis, detect, margin, scale, G, h)
    return r, cnt


BOUND_SLACK = 1e-9
"""m: how far below its computed value a pair's distance bound is used (the bound's and
MuJoCo's rounding differ by about 1e-16 m at 1 m)."""


@njit(cache=True, nogil=True)
def _lower_bounds(
    xpos: Array,
    xmat: Array,
    aabb: Array,
    rbound: Array,
    g1: IntArray,
    g2: IntArray,
    out: Array,
) -> None:  # pragma: no cover - compiled
    """``out[i]``: a lower bound (m) of pair ``i``'s distance where it is positive, else ``-inf``.

    (:data:`BOUND_SLACK` below the bounds, so that rounding never puts one above the
    distance.)

    The bounds of :func:`_broad_phase` (bounding spheres, then each geom's bounding box
    against the other's sphere), the largest of them. Where it is not positive the bounding
    volumes overlap, and the signed distance of penetrating geoms is not bounded by them:
    ``-inf`` (no bound). A plane (``rbound == 0``) has no bound either.
    """
    for i in range(g1.shape[0]):
        a = g1[i]
        b = g2[i]
        ra = rbound[a]
        rb = rbound[b]
        lb = -math.inf
        if ra > 0.0 and rb > 0.0:
            dx = xpos[b, 0] - xpos[a, 0]
            dy = xpos[b, 1] - xpos[a, 1]
            dz = xpos[b, 2] - xpos[a, 2]
            lb = math.sqrt(dx * dx + dy * dy + dz * dz) - ra - rb
            lb = max(lb, _box_gap(xpos, xmat, aabb, a, xpos[b, 0], xpos[b, 1], xpos[b, 2]) - rb)
            lb = max(lb, _box_gap(xpos, xmat, aabb, b, xpos[a, 0], xpos[a, 1], xpos[a, 2]) - ra)
            # 1 nm below: a tight bound computed in floating point can come out an ulp or
            # so above the distance MuJoCo computes for the same pair (seen with boxes
            # corner to corner and capsules end to end)
            lb -= BOUND_SLACK
            if lb <= 0.0:
                lb = -math.inf
        out[i] = lb


class CollisionModel:
    """Distances and velocity-damper rows for a fixed set of geom pairs.

    Every method reads ``data`` as it is: run ``mujoco.mj_kinematics`` (or a step) on it
    first so that ``geom_xpos``/``geom_xmat`` and the body frames match ``data.qpos``.
    All work buffers are allocated here; :meth:`rows` allocates nothing per call except
    MuJoCo's Python binding overhead.

    Args:
        dm: The two-arm model.
        geom_pairs: The monitored pairs (default: :func:`default_pairs`).
        detection_distance: Pairs farther than this (m) write no row, > 0.

    """

    def __init__(
        self,
        dm: DualArmModel,
        geom_pairs: GeomPairs | None = None,
        detection_distance: float = 0.10,
    ) -> None:
        if not (math.isfinite(detection_distance) and detection_distance > 0.0):
            raise InvalidInputError(
                f"detection_distance must be a finite distance > 0 (m), got {detection_distance!r}"
            )
        self.dm = dm
        self.model = dm.model
        self.pairs = default_pairs(dm) if geom_pairs is None else geom_pairs
        self.detection_distance = float(detection_distance)
        ids = self.pairs.ids
        if ids.size and (ids.min() < 0 or ids.max() >= self.model.ngeom):
            raise InvalidInputError(
                f"geom ids must be in [0, {self.model.ngeom}) for model {dm.name!r}, "
                f"got pairs with {ids.min()}..{ids.max()}"
            )
        m = self.model
        self.g1 = np.ascontiguousarray(ids[:, 0], dtype=np.intp)
        self.g2 = np.ascontiguousarray(ids[:, 1], dtype=np.intp)
        self.b1 = np.ascontiguousarray(m.geom_bodyid[self.g1], dtype=np.intp)
        self.b2 = np.ascontiguousarray(m.geom_bodyid[self.g2], dtype=np.intp)
        self._rbound = np.ascontiguousarray(m.geom_rbound, dtype=np.float64)
        self._aabb = np.ascontiguousarray(m.geom_aabb, dtype=np.float64)
        # moves[a, b]: body a is body b or one of its ancestors (a's joints move b)
        nb = int(m.nbody)
        moves = np.zeros((nb, nb), dtype=np.bool_)
        for b in range(nb):
            a = b
            while True:
                moves[a, b] = True
                if a == 0:
                    break
                a = int(m.body_parentid[a])
        self._moves = moves
        k, nv = len(self.pairs), int(m.nv)
        self.n_pairs = k
        self._near = np.zeros(k, dtype=np.intp)
        self._dist = np.zeros(k)
        self._fromto = np.zeros((k, 6))
        self._ft = np.zeros(6)
        self._jac1 = np.zeros((3, nv))
        self._jac2 = np.zeros((3, nv))
        self._dj = np.zeros((3, nv))
        self._row = np.zeros(nv)
        self._normal = np.zeros(3)
        #: Whether the distances take the compiled path (:mod:`dualarm.robot.mj_native`):
        #: every pair of primitive geoms.
        self._native = all(int(m.geom_type[g]) in mj_native.PRIMITIVE_GEOMS
                           for g in (*self.g1.tolist(), *self.g2.tolist()))
        self._g1l = self.g1.tolist()
        self._g2l = self.g2.tolist()
        self._b1l = self.b1.tolist()
        self._b2l = self.b2.tolist()
        self._cols_key: bytes = b""
        self._cols: tuple[IntArray, IntArray, IntArray, NDArray[np.bool_]] | None = None
        self._columns(dm.dof_idx)
        self._cols_default = True  # the cache holds dm.dof_idx's columns
        #: Number of pairs the broad phase passed on the last :meth:`rows` call.
        self.last_near = 0

    def _columns(
        self, dof_idx: ArrayLike
    ) -> tuple[IntArray, IntArray, IntArray, NDArray[np.bool_]] | None:
        """``(dofs, dof bodies, dof joints, is-slide)`` of the columns, cached by value.

        ``None`` if a column is a ball/free dof (then :meth:`rows` uses ``mj_jac``).
        """
        cols = np.ascontiguousarray(dof_idx, dtype=np.intp).reshape(-1)
        key = cols.tobytes()
        if key == self._cols_key:
            return self._cols
        m = self.model
        bad = cols[(cols < 0) | (cols >= m.nv)]
        if bad.size:
            raise InvalidInputError(f"dof_idx must be in [0, {m.nv}), got {bad.tolist()}")
        jnt = np.ascontiguousarray(m.dof_jntid[cols], dtype=np.intp)
        types = m.jnt_type[jnt]
        hinge, slide = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
        if np.all((types == hinge) | (types == slide)):
            body = np.ascontiguousarray(m.dof_bodyid[cols], dtype=np.intp)
            self._cols = (cols, body, jnt, np.ascontiguousarray(types == slide))
        else:
            self._cols = None
        self._cols_key = key
        self._cols_idx = cols
        return self._cols

    # ---------------------------------------------------------------- distances

    def distances(self, data: mujoco.MjData, distmax: float = FAR_DISTANCE) -> tuple[Array, Array]:
        """Signed distance (m) and nearest points of every pair.

        Returns:
            ``(dist, fromto)``: ``dist`` of shape ``(k,)`` (``distmax`` for pairs farther
            than ``distmax``) and ``fromto`` of shape ``(k, 6)``: nearest point on geom 1
            then on geom 2 (world, m; zeros for pairs beyond ``distmax``). New arrays.

        """
        k = self.n_pairs
        dist = np.empty(k)
        fromto = np.zeros((k, 6))
        m = self.model
        for i in range(k):
            dist[i] = mujoco.mj_geomDistance(
                m, data, self._g1l[i], self._g2l[i], distmax, fromto[i]
            )
        return dist, fromto

    def normal(self, data: mujoco.MjData, i: int, d: float, fromto: Array) -> Array | None:
        """Unit separating normal ``n`` (from geom 1 to geom 2) of pair ``i``.

        ``n = sign(d) (x2 - x1) / |x2 - x1|``; if ``|x2 - x1| < DEGENERATE_FROMTO`` (touching
        or a degenerate fromto) the geom-centre direction ``(c2 - c1) / |c2 - c1|``. Returns
        ``None`` if that is degenerate too. Writes into an internal buffer.
        """
        n = self._normal
        np.subtract(fromto[3:6], fromto[0:3], out=n)
        norm = math.sqrt(float(n @ n))
        if norm < DEGENERATE_FROMTO:
            np.subtract(data.geom_xpos[self._g2l[i]], data.geom_xpos[self._g1l[i]], out=n)
            norm = math.sqrt(float(n @ n))
            if norm < DEGENERATE_FROMTO:
                return None
        elif d < 0.0:
            norm = -norm
        n /= norm
        return n

    def jacobian_row(self, data: mujoco.MjData, i: int, d: float, fromto: Array) -> Array | None:
        """``n^T (J_p(x2) - J_p(x1))`` of pair ``i`` over all ``nv`` dofs (m per joint unit).

        ``J_p(x)`` is the translational Jacobian of the world point ``x`` attached to the
        geom's body (``mujoco.mj_jac``, which reads ``data.cdof`` and
        ``data.subtree_com``: run ``mujoco.mj_comPos`` after ``mj_kinematics`` first).
        ``None`` if the normal is degenerate. Writes into an internal buffer. This is the
        reference implementation; :meth:`rows` forms the same row in a compiled kernel.
        """
        n = self.normal(data, i, d, fromto)
        if n is None:
            return None
        m = self.model
        mujoco.mj_jac(m, data, self._jac1, None, fromto[0:3], self._b1l[i])
        mujoco.mj_jac(m, data, self._jac2, None, fromto[3:6], self._b2l[i])
        np.subtract(self._jac2, self._jac1, out=self._dj)
        np.dot(n, self._dj, out=self._row)
        return self._row

    # ---------------------------------------------------------------- damper rows

    def near_pairs(self, data: mujoco.MjData) -> IntArray:
        """Indices of the pairs the broad phase cannot rule out within the detection distance.

        A view of an internal buffer, valid until the next call.
        """
        cnt = _broad_phase(
            data.geom_xpos,
            data.geom_xmat,
            self._aabb,
            self._rbound,
            self.g1,
            self.g2,
            self.detection_distance,
            self._near,
        )
        return self._near[:cnt]

    def rows(
        self,
        data: mujoco.MjData,
        dof_idx: ArrayLike | None,
        margin: float,
        gain: float,
        dt: float,
        G_out: Array,
        h_out: Array,
    ) -> int:
        """Write the velocity-damper rows ``G qdot <= h`` of every pair with ``d < d_i``.

        For each such pair (``d`` signed distance in m, ``d_i`` the detection distance):
        ``G[r] = -n^T (J_p(x2) - J_p(x1))[:, dof_idx]`` and ``h[r] = gain (d - margin) / dt``
        (m/s), i.e. ``d_dot >= -gain (d - margin) / dt``. Rows are written from row 0 in
        pair order; rows past the returned count are left untouched. For hinge and slide
        columns the Jacobian columns are formed in a compiled kernel from ``data.xanchor``
        and ``data.xaxis`` (identical to ``mj_jac``); other dof types go through ``mj_jac``.

        Args:
            data: MjData after ``mj_kinematics``.
            dof_idx: The ``n`` dof (qvel) columns of ``qdot``; ``None`` for ``dm.dof_idx``.
            margin: Safety distance ``d_s`` (m), may be 0.
            gain: Damper gain in (0, 1] (dimensionless).
            dt: Control step (s), > 0.
            G_out: float64 output of shape ``(>= k, n)``.
            h_out: float64 output of shape ``(>= k,)``.

        Returns:
            Number of rows written (at most ``k``; pairs with a degenerate normal are skipped).

        Raises:
            InvalidInputError: ``dt`` or ``gain`` not > 0, outputs too small or of the wrong
                width, ``dof_idx`` out of range, ``data`` not of this model (its geom count).

        """
        # (the model's own columns, computed once, unless others were asked for since)
        cols = (self._cols if dof_idx is None and self._cols_default
                else self._columns(self.dm.dof_idx if dof_idx is None else dof_idx))
        self._cols_default = dof_idx is None
        ncols = self._cols_idx.shape[0]
        if not (dt > 0.0 and gain > 0.0):
            raise InvalidInputError(f"dt and gain must be > 0, got dt={dt!r}, gain={gain!r}")
        if (
            G_out.ndim != 2
            or G_out.shape[0] < self.n_pairs
            or G_out.shape[1] != ncols
            or h_out.shape[0] < self.n_pairs
        ):
            raise InvalidInputError(
                f"G_out must have shape (>= {self.n_pairs}, {ncols}) and h_out "
                f"(>= {self.n_pairs},), got {G_out.shape} and {h_out.shape}"
            )
        if data.geom_xpos.shape[0] != self.model.ngeom:  # (compiled reads follow)
            raise InvalidInputError(f"data has {data.geom_xpos.shape[0]} geoms; this "
                                    f"collision model's MuJoCo model has {self.model.ngeom}")
        m = self.model
        detect = self.detection_distance
        dist, fromto = self._dist, self._fromto
        fn = mj_native.GEOM_DISTANCE
        if fn and self._native and cols is not None:  # all in one compiled call
            r, cnt = _native_rows(fn, m._address, data._address, data.geom_xpos, data.geom_xmat,
                                  self._aabb, self._rbound, self.g1, self.g2, detect,
                                  self._near, dist, fromto, self.b1, self.b2, self._moves,
                                  cols[1], cols[2], cols[3], data.xanchor, data.xaxis,
                                  float(margin), gain / dt, G_out, h_out)
            self.last_near = int(cnt)
            return int(r)
        near = self.near_pairs(data)
        cnt = int(near.shape[0])
        self.last_near = cnt
        g1l, g2l = self._g1l, self._g2l
        if fn and self._native:  # one compiled loop over MuJoCo's C function (mj_native)
            hits = int(mj_native._geom_distances(fn, m._address, data._address, near, cnt,
                                                 self.g1, self.g2, detect, dist, fromto))
        else:
            hits = 0
            for k, i in enumerate(near.tolist()):
                d = mujoco.mj_geomDistance(m, data, g1l[i], g2l[i], detect, fromto[k])
                dist[k] = d
                hits += d < detect
        if hits == 0:
            return 0
        if cols is not None:
            return int(
                _damper_rows(
                    near,
                    cnt,
                    dist,
                    fromto,
                    data.geom_xpos,
                    self.g1,
                    self.g2,
                    self.b1,
                    self.b2,
                    self._moves,
                    cols[1],
                    cols[2],
                    cols[3],
                    data.xanchor,
                    data.xaxis,
                    detect,
                    float(margin),
                    gain / dt,
                    G_out,
                    h_out,
                )
            )
        mujoco.mj_comPos(m, data)  # mj_jac needs cdof and subtree_com
        r = 0
        scale = gain / dt
        colidx = self._cols_idx
        for k in range(cnt):
            d = float(dist[k])
            if d >= detect:
                continue
            row = self.jacobian_row(data, int(near[k]), d, fromto[k])
            if row is None:
                continue
            np.negative(row[colidx], out=G_out[r])
            h_out[r] = scale * (d - margin)
            r += 1
        return r


# ----------------------------------------------------------------------------- trajectories


@dataclass(frozen=True)
class Clearance:
    """Result of :func:`trajectory_clearance`.

    Attributes:
        per_tick: Minimum signed distance over the pairs at each tick (m), shape ``(T,)``.
        min_distance: The overall minimum (m).
        tick: Tick of the overall minimum.
        pair: ``(name1, name2)`` of the pair achieving it.
        pair_index: Its row in the pair set.

    """

    per_tick: Array
    min_distance: float
    tick: int
    pair: tuple[str, str]
    pair_index: int


def trajectory_clearance(
    dm: DualArmModel,
    qs: ArrayLike,
    geom_pairs: GeomPairs | None = None,
    distmax: float = FAR_DISTANCE,
) -> Clearance:
    """Minimum signed distance per tick of a joint trajectory over a pair set.

    For every row ``q`` of ``qs`` (shape ``(T, n)``; rad or m), a fresh MjData gets
    ``qpos = dm.qpos_home`` with ``qpos[qpos_idx] = q`` and ``mj_kinematics``; the distance
    of each pair comes from ``mj_geomDistance`` (capped at ``distmax``, m). The result is
    that of measuring every pair at every tick (the same values, the same first pair on a
    tie), but a pair is measured only if the positive lower bound of its distance (bounding
    spheres and boxes, as in :meth:`CollisionModel.rows`) is not above the tick's smallest
    distance found so far: about 16 of the default model's 132 pairs a tick on the robot
    demo's runs. Pairs of primitive geoms take MuJoCo's C function in one compiled call a
    tick (:func:`dualarm.robot.mj_native._closest`), others the Python bindings.

    Raises:
        InvalidInputError: ``qs`` is not ``(T, n)`` with ``T >= 1``, is not finite, the
            pair set is empty or names a geom the model does not have, or ``distmax`` is
            not a finite distance > 0.

    """
    q = np.asarray(qs, dtype=np.float64)
    if q.ndim != 2 or q.shape[0] < 1 or q.shape[1] != dm.n_joints:
        raise InvalidInputError(
            f"qs must have shape (T, {dm.n_joints}) with T >= 1 for model {dm.name!r}, "
            f"got {q.shape}"
        )
    if not np.all(np.isfinite(q)):
        raise InvalidInputError("qs must be finite")
    gp = default_pairs(dm) if geom_pairs is None else geom_pairs
    if len(gp) == 0:
        raise InvalidInputError("trajectory_clearance needs at least one geom pair")
    m = dm.model
    ids = gp.ids
    if ids.min() < 0 or ids.max() >= m.ngeom:  # the compiled search reads without checks
        raise InvalidInputError(
            f"geom ids must be in [0, {m.ngeom}) for model {dm.name!r}, got pairs with "
            f"{ids.min()}..{ids.max()}")
    if isinstance(distmax, bool) or not (isinstance(distmax, numbers.Real)
                                         and math.isfinite(distmax) and distmax > 0.0):
        raise InvalidInputError(
            f"distmax must be a finite distance > 0 (m), got {distmax!r}")
    data = mujoco.MjData(m)
    data.qpos[:] = dm.qpos_home
    g1 = np.ascontiguousarray(gp.ids[:, 0], dtype=np.intp)
    g2 = np.ascontiguousarray(gp.ids[:, 1], dtype=np.intp)
    g1l, g2l = g1.tolist(), g2.tolist()
    rbound = np.ascontiguousarray(m.geom_rbound, dtype=np.float64)
    aabb = np.ascontiguousarray(m.geom_aabb, dtype=np.float64)
    lb = np.empty(len(g1l))
    fn = mj_native.GEOM_DISTANCE
    native = bool(fn) and all(int(m.geom_type[g]) in mj_native.PRIMITIVE_GEOMS
                              for g in (*g1l, *g2l))
    distmax = float(distmax)
    per_tick = np.empty(q.shape[0])
    best, best_t, best_i = math.inf, 0, 0
    for t in range(q.shape[0]):
        data.qpos[dm.qpos_idx] = q[t]
        mujoco.mj_kinematics(m, data)
        _lower_bounds(data.geom_xpos, data.geom_xmat, aabb, rbound, g1, g2, lb)
        if native:
            lo, lo_i = mj_native._closest(fn, m._address, data._address, lb, g1, g2, distmax)
        else:  # the same search through the bindings
            lo_i = int(np.argmin(lb))
            lo = mujoco.mj_geomDistance(m, data, g1l[lo_i], g2l[lo_i], distmax, None)
            for i in np.flatnonzero(lb <= lo).tolist():
                if i == lo_i or lb[i] > lo:
                    continue
                d = mujoco.mj_geomDistance(m, data, g1l[i], g2l[i], distmax, None)
                if d < lo or (d == lo and i < lo_i):
                    lo, lo_i = d, i
        if lo >= distmax:  # every pair is capped: all equal distmax, the first is pair 0
            lo_i = 0
        per_tick[t] = lo
        if lo < best:
            best, best_t, best_i = lo, t, lo_i
    return Clearance(per_tick, float(best), best_t, gp.names[best_i], best_i)


__all__ = [
    "Clearance",
    "CollisionModel",
    "GeomPairs",
    "collision_geoms",
    "default_pairs",
    "geom_name",
    "geoms_of",
    "pairs",
    "trajectory_clearance",
]
