"""Held parts: scenes in which the hands of a shipped two-Panda model hold parts under physics.

A scene adds free bodies (the parts) to the model's ``MjSpec``, places them at the tool
frames of a start configuration ``q0`` and holds each one to its hand with a MuJoCo **weld**
equality (the grasp): a soft constraint whose violation is the grasp error (how far the part
slipped in the hand) and whose force is what the hand exerts on the part. Contacts are on
between the parts and against the table and the floor; the arms' geoms keep theirs off (the
controller's collision rows keep the arms apart, :mod:`dualarm.robot.collision`). A
force/torque sensor pair (MuJoCo ``force`` and ``torque``) sits at each wrist, at the origin
of the body that carries the tool site, between the hand and the arm
(:mod:`dualarm.robot.wrench` turns them into the wrench on the part).

Two scenes (``q0`` is the start, tool frames ``(p_i, R_i)``, ``u`` the unit vector from tool 1
to tool 2 at ``q0``):

* :class:`PegInHole`: tool 1 holds a cylindrical peg along its ``z`` axis, protruding
  ``peg_length`` beyond the tool point; tool 2 holds a block that reaches ``reach`` along
  ``-u`` (toward hand 1) and has a square hole there, open toward ``-z_2``, with a radial
  clearance ``clearance`` to its walls, a 45-degree chamfer of ``chamfer`` at the mouth and
  ``depth`` of depth. The peg is inserted when the relative pose is
  :meth:`PegInHole.inserted_offset` with ``Q1^-1 Q2 = 1``.
* :class:`CarriedBox`: one box between the tools, each hand holding one end (the box runs
  ``overlap`` past each tool point), welded to both hands: a closed kinematic chain through
  the part, so any disagreement between the hands' motion and the box is a squeeze.

Units: m, kg, s, N; MuJoCo's ``solref = (time constant s, damping ratio)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from dualarm.errors import InvalidInputError
from dualarm.robot.kinematics import Kinematics
from dualarm.robot.model import DualArmModel, model_recipe
from dualarm.rotations import (
    Array,
    matrix_to_quat,
    quat_conj,
    quat_mul,
    quat_rotate,
    quat_to_matrix,
)

ServoKind = Literal["velocity", "position"]
"""How the joints are driven under physics: velocity servos (``ctrl = qdot``, the shipped
models' actuators) or position servos (``ctrl = q_cmd``, integrated from ``qdot``)."""

POSITION_KP = (1500.0,) * 4 + (300.0,) * 3
"""Position servo stiffness (N m / rad) of the Panda joints 1-4 and 5-7."""
POSITION_KV = (60.0,) * 4 + (8.0,) * 3
"""Position servo damping (N m s / rad)."""
PART_GROUP = 2
"""The geom group of parts (drawn by the renderer like the arms)."""


@dataclass(frozen=True)
class ContactModel:
    """Contact parameters of the parts (MuJoCo soft contacts).

    ``solref`` (s, -): a contact behaves as a spring-damper of time constant 4 ms, critically
    damped: stiff against the 1 ms physics step, so a part penetrates another by well under a
    millimetre at the forces of these scenes (the tests bound it). ``friction``: sliding
    coefficient of steel on steel, lightly greased.
    """

    friction: float = 0.3
    solref: tuple[float, float] = (0.004, 1.0)
    solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    margin: float = 0.0


@dataclass(frozen=True)
class GraspModel:
    """The weld between a hand and its part.

    ``solref = (0.004, 1)``: the grasp yields like a critically damped spring of 4 ms time
    constant, so that its violation (the grasp error) measures the load: a few tenths of a
    millimetre at the forces of these scenes. ``torquescale = 1``: rotation is held as firmly
    as translation (N m per rad as N per m).
    """

    solref: tuple[float, float] = (0.004, 1.0)
    solimp: tuple[float, float, float] = (0.99, 0.999, 0.001)
    torquescale: float = 1.0


@dataclass(frozen=True)
class PegInHole:
    """A peg held by hand 1 and a block with a square hole held by hand 2 (m, kg)."""

    peg_radius: float = 0.010
    peg_length: float = 0.10
    """How far the peg protrudes beyond tool 1's point, along ``z_1``."""
    grip: float = 0.02
    """How far the peg reaches back into hand 1, behind the tool point."""
    clearance: float = 0.0008
    """Radial clearance between the peg and the hole's walls."""
    chamfer: float = 0.003
    depth: float = 0.04
    reach: float = 0.22
    """Distance from tool 2's point to the hole's axis, toward hand 1."""
    wall: float = 0.015
    misplacement: tuple[float, float] = (0.0012, 0.0)
    """Where the hole really is against where the task thinks it is (m, the block's x and y):
    the relative task aims at the nominal hole; more than ``clearance`` and the peg meets the
    chamfer and must be guided in by the contact (within ``clearance + chamfer``)."""
    press: float = 0.001
    """How far past the hole's bottom the task aims (m): the peg is seated with a force."""
    peg_mass: float = 0.1
    block_mass: float = 0.4
    contact: ContactModel = field(default_factory=ContactModel)
    grasp: GraspModel = field(default_factory=GraspModel)
    kind: str = "peg_in_hole"

    def __post_init__(self) -> None:
        for name in ("peg_radius", "peg_length", "grip", "chamfer", "depth", "reach", "wall",
                     "peg_mass", "block_mass"):
            _positive(name, getattr(self, name), allow_zero=name == "chamfer")
        if not math.isfinite(self.clearance) or self.clearance <= -self.peg_radius:
            raise InvalidInputError(
                f"clearance must be a finite number > -peg_radius (m), got {self.clearance!r}")
        mx, my = self.misplacement
        off = math.hypot(mx, my)
        if not (math.isfinite(off) and off < self.clearance + self.chamfer):
            raise InvalidInputError(
                f"misplacement = {self.misplacement} m ({off:.4g} m off the axis) must be less "
                f"than clearance + chamfer = {self.clearance + self.chamfer:.4g} m, or the peg "
                "cannot find the hole")
        if self.reach <= self.peg_radius + self.clearance + self.wall:
            raise InvalidInputError(
                f"reach = {self.reach} m must exceed peg_radius + clearance + wall = "
                f"{self.peg_radius + self.clearance + self.wall:.4g} m (the hole's far wall)")

    @property
    def half_width(self) -> float:
        """Half the hole's width (m): ``peg_radius + clearance``."""
        return self.peg_radius + self.clearance

    @property
    def top(self) -> float:
        """The block's top face (the hole's mouth) along ``z_2`` (m; negative: above)."""
        return -0.5 * (self.depth + self.wall)

    def hole_target_block(self) -> Array:
        """Where the task puts the peg's tip in the block's frame (m).

        The nominal hole's bottom, ``press`` deeper.
        """
        return np.array([0.0, self.reach, self.top + self.depth + self.press])

    def hole_mouth_block(self) -> Array:
        """The centre of the real hole's mouth in the block's frame (m)."""
        mx, my = self.misplacement
        return np.array([mx, self.reach + my, self.top])


@dataclass(frozen=True)
class CarriedBox:
    """One box held at its two ends, one end in each hand (m, kg)."""

    width: float = 0.08
    """Side of the box's square cross-section."""
    overlap: float = 0.01
    """How far the box runs past each tool point into the hand."""
    mass: float = 1.0
    contact: ContactModel = field(default_factory=ContactModel)
    grasp: GraspModel = field(default_factory=GraspModel)
    kind: str = "carry_box"

    def __post_init__(self) -> None:
        for name in ("width", "overlap", "mass"):
            _positive(name, getattr(self, name), allow_zero=name == "overlap")


PartScene = PegInHole | CarriedBox
"""A held-parts scene."""


def _positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise InvalidInputError(f"{name} must be a finite number {bound}, got {value!r}")


@dataclass(frozen=True, eq=False)
class HeldParts:
    """Where a compiled held-parts scene keeps its parts, grasps and sensors (MuJoCo ids).

    Attributes:
        scene: the scene's parameters.
        parts: body ids of the parts (peg, block; or the box).
        part_names: their names.
        holder: for each part, the arm (0 or 1) whose hand holds it; the box is held by both.
        welds: equality ids of the grasps, one per hand (arm 1, arm 2).
        weld_parts: the part index each grasp holds.
        tool_bodies: body ids of the bodies carrying the tool sites (arm 1, arm 2).
        sensor_adr: ``(force, torque)`` sensordata addresses per wrist.
        sensor_sites: site ids of the wrist sensors.
        part_geoms: geom ids of each part.
        inserted_offset: the peg scene's relative position ``R1^T (p2 - p1)`` (m) with the
            peg at the bottom of the hole and ``R1 = R2``; ``None`` for the box.
        line: the unit vector from tool 1 to tool 2 at the start (world).
        ids: the addresses the compiled measurements read
            (:data:`dualarm.robot.wrench_kernels.IDS`).
        hand_mass: the mass (kg) of each hand's subtree, compensated in the wrist wrench.
        mouth: the hole's mouth in the block's frame (m; zeros for the box).
        q0: the start joints (rad) the parts were placed at.
        model_name: the name of the scene's model; ``sizes``: its body, site and
            sensordata counts (checked before the ids are used).
        loads: ``(2, 3)`` rows ``[part body, hand body, share of its weight]``, one per hand,
            the payload torques' input (:func:`dualarm.robot.wrench.payload_torques`; the
            share is 1/2 for a part both hands hold).

    """

    scene: PegInHole | CarriedBox
    parts: tuple[int, ...]
    part_names: tuple[str, ...]
    welds: tuple[int, int]
    weld_parts: tuple[int, int]
    tool_bodies: tuple[int, int]
    sensor_adr: tuple[tuple[int, int], tuple[int, int]]
    sensor_sites: tuple[int, int]
    part_geoms: tuple[tuple[int, ...], ...]
    line: Array
    inserted_offset: Array | None = None
    ids: NDArray[np.int64] = field(default_factory=lambda: np.zeros(16, dtype=np.int64))
    hand_mass: Array = field(default_factory=lambda: np.zeros(2))
    mouth: Array = field(default_factory=lambda: np.zeros(3))
    q0: Array = field(default_factory=lambda: np.zeros(0))
    model_name: str = ""
    sizes: tuple[int, int, int] = (0, 0, 0)
    loads: Array = field(default_factory=lambda: np.zeros((0, 3)))

    def check_model(self, dm: DualArmModel) -> None:
        """Raise unless ``dm`` is the model this scene was built into (ids index its arrays)."""
        m = dm.model
        if dm.name != self.model_name or (m.nbody, m.nsite, m.nsensordata) != self.sizes:
            raise InvalidInputError(f"these held parts belong to model {self.model_name!r}, "
                                    f"not {dm.name!r}: pass the model build_scene returned")

    def start_pose(self, dm: DualArmModel, part: int = 0) -> Array:
        """The start pose ``[p, Q]`` (7) of part ``part``, from the model's home keyframe."""
        m = dm.model
        adr = int(m.jnt_qposadr[m.body_jntadr[self.parts[part]]])
        return np.asarray(dm.qpos_home[adr:adr + 7], dtype=np.float64)

    @property
    def kind(self) -> str:
        """``"peg_in_hole"`` or ``"carry_box"``."""
        return self.scene.kind


def _box(body: mujoco.MjsBody, name: str, size: Sequence[float] | Array,
         pos: Sequence[float] | Array, contact: ContactModel, rgba: Sequence[float],
         quat: Array | None = None,
         mass: float | None = None) -> None:
    g = body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=[float(v) for v in size], pos=[float(v) for v in pos],
                      rgba=[float(v) for v in rgba])
    if quat is not None:
        g.quat = [float(v) for v in quat]
    _contact(g, contact)
    if mass is not None:
        g.mass = mass


def _contact(g: mujoco.MjsGeom, c: ContactModel) -> None:
    g.contype, g.conaffinity, g.condim = 1, 1, 3
    g.friction = [c.friction, 0.005, 0.0001]
    g.solref = list(c.solref)
    g.solimp = [*c.solimp, 0.5, 2.0]
    g.margin = c.margin
    g.group = PART_GROUP


def _frame_axes(z: Array, u: Array) -> Array:
    """Rotation whose z axis is ``z`` and whose y axis is ``u`` made orthogonal to it."""
    y = u - z * float(z @ u)
    n = float(np.linalg.norm(y))
    if n < 1e-9:
        raise InvalidInputError("the line between the tools is parallel to tool 2's z axis; "
                                "the hole cannot be placed beside tool 2")
    y = y / n
    return np.column_stack([np.cross(y, z), y, z])


def _add_free_part(spec: mujoco.MjSpec, name: str, pos: Array, quat: Array) -> mujoco.MjsBody:
    b = spec.worldbody.add_body(name=name, pos=[float(v) for v in pos],
                                quat=[float(v) for v in quat])
    b.add_freejoint(name=f"{name}_free")
    return b


def _peg_in_hole(spec: mujoco.MjSpec, s: PegInHole, poses: dict[str, Array]) -> None:
    p1, q1, p2, q2, u = poses["p1"], poses["q1"], poses["p2"], poses["q2"], poses["u"]
    c = s.contact
    # the peg: a cylinder along z_1 from -grip to peg_length (its frame is tool 1's)
    peg = _add_free_part(spec, "peg", p1, q1)
    half = 0.5 * (s.peg_length + s.grip)
    g = peg.add_geom(name="peg_shaft", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                     size=[s.peg_radius, half, 0.0], pos=[0.0, 0.0, half - s.grip],
                     rgba=[0.75, 0.77, 0.8, 1.0])
    _contact(g, c)
    g.mass = s.peg_mass
    # the block, in a frame at tool 2's point whose y axis points from the hole to tool 2
    r2 = quat_to_matrix(q2)
    axes = _frame_axes(r2[:, 2], -u)  # world axes of the block frame: y toward hand 1
    qb = matrix_to_quat(axes)
    block = _add_free_part(spec, "block", p2, qb)
    hw, w, d, ch = s.half_width, s.wall, s.depth, s.chamfer
    top = s.top
    mx, my = s.misplacement
    yc = s.reach + my  # the hole's axis along the block frame's y (x: mx)
    m = s.block_mass / 6.0
    col = [0.35, 0.55, 0.8, 1.0]
    wall_top = top + ch  # walls start below the chamfer
    hz = 0.5 * (d - ch)
    zw = wall_top + hz
    # walls at +-x of the hole, full length in y; walls at +-y between them
    for sx in (-1.0, 1.0):
        _box(block, f"block_wall_x{'+' if sx > 0 else '-'}", (0.5 * w, hw + w, hz),
             (mx + sx * (hw + 0.5 * w), yc, zw), c, col, mass=m)
    for sy in (-1.0, 1.0):
        _box(block, f"block_wall_y{'+' if sy > 0 else '-'}", (hw, 0.5 * w, hz),
             (mx, yc + sy * (hw + 0.5 * w), zw), c, col, mass=m)
    _box(block, "block_bottom", (hw + w, hw + w, 0.5 * w), (mx, yc, top + d + 0.5 * w), c,
         col, mass=m)
    # the bar from the hole to tool 2's hand
    bar_from = yc - hw - w
    bar_to = -0.02
    _box(block, "block_bar", (0.015, 0.5 * (bar_from - bar_to), 0.5 * (d + w)),
         (0.0, 0.5 * (bar_from + bar_to), top + 0.5 * (d + w)), c, col, mass=m)
    if ch > 0:  # 45-degree chamfer strips at the mouth, their inner faces on the slope
        t = 0.004  # strip thickness
        hs = ch * math.sqrt(2.0) / 2.0  # half the slope's length
        for k, (nx, ny) in enumerate(((1, 0), (-1, 0), (0, 1), (0, -1))):
            # the slope runs from (hw + ch, top) to (hw, top + ch) across the wall's inner edge
            mid = np.array([nx * (hw + 0.5 * ch), ny * (hw + 0.5 * ch), top + 0.5 * ch])
            into = np.array([nx, ny, 1.0]) / math.sqrt(2.0)  # the slope's normal, into the wall
            centre = mid + into * (0.5 * t)
            centre[0] += mx
            centre[1] += yc
            # box axes: x along the edge, y along the slope, z along -out
            edge = np.array([-ny, nx, 0.0], dtype=float)
            zax = into
            yax = np.cross(zax, edge)
            qs = matrix_to_quat(np.column_stack([edge, yax, zax]))
            _box(block, f"block_chamfer{k}", (hw + w, hs, 0.5 * t), centre, c, col, quat=qs,
                 mass=1e-3)


def _carry_box(spec: mujoco.MjSpec, s: CarriedBox, poses: dict[str, Array]) -> None:
    p1, p2, q1, u = poses["p1"], poses["p2"], poses["q1"], poses["u"]
    r1 = quat_to_matrix(q1)
    gap = float(np.linalg.norm(p2 - p1))
    axes = _frame_axes(r1[:, 2], u)  # box frame: y along the line, z along tool 1's z
    box = _add_free_part(spec, "box", 0.5 * (p1 + p2), matrix_to_quat(axes))
    half = 0.5 * gap + s.overlap
    _box(box, "box_body", (0.5 * s.width, half, 0.5 * s.width), (0.0, 0.0, 0.0), s.contact,
         [0.85, 0.62, 0.3, 1.0], mass=s.mass)


def _weld(spec: mujoco.MjSpec, name: str, hand: str, part: str, rel_pos: Array, rel_quat: Array,
          g: GraspModel) -> None:
    eq = spec.add_equality()
    eq.name = name
    eq.type = mujoco.mjtEq.mjEQ_WELD
    eq.objtype = mujoco.mjtObj.mjOBJ_BODY
    eq.name1, eq.name2 = hand, part
    data = np.zeros(mujoco.mjNEQDATA)
    data[3:6] = rel_pos
    data[6:10] = rel_quat
    data[10] = g.torquescale
    eq.data = data
    eq.solref = list(g.solref)
    eq.solimp = [*g.solimp, 0.5, 2.0]


def build_scene(
    scene: PartScene,
    q0: ArrayLike | None = None,
    model: str = "default",
    servo: ServoKind = "velocity",
    gravity: bool = True,
) -> tuple[DualArmModel, HeldParts]:
    """The shipped ``model`` with ``scene``'s parts held at the tool frames of ``q0``.

    Args:
        scene: a :class:`PegInHole` or a :class:`CarriedBox`.
        q0: start joints (rad); default the model's home. The parts are placed so that every
            grasp holds exactly at ``q0``.
        model: ``"default"`` or ``"panda_pair"`` (:func:`dualarm.robot.model.model_recipe`).
        servo: ``"velocity"`` (the shipped actuators) or ``"position"`` (each joint's
            actuator becomes a position servo, :data:`POSITION_KP`, :data:`POSITION_KV`).
        gravity: ``False`` switches gravity off (the arms are gravity compensated anyway).

    Returns:
        The scene's :class:`~dualarm.robot.model.DualArmModel` (its ``qpos_home`` holds the
        home joints and the parts' start poses) and its :class:`HeldParts`.

    Raises:
        InvalidInputError: an unknown scene or servo kind, or ``q0`` misshaped.
        ModelError: the model cannot be extended.

    """
    if not isinstance(scene, PegInHole | CarriedBox):
        raise InvalidInputError(f"scene must be a PegInHole or a CarriedBox, got {scene!r}")
    if servo not in ("velocity", "position"):
        raise InvalidInputError(f"servo must be 'velocity' or 'position', got {servo!r}")
    recipe = model_recipe(model)
    base = recipe.finish(recipe.spec.compile())
    q = base.check_q(base.q_home if q0 is None else q0, "q0")
    ks = Kinematics(base).update(q)
    u = ks.p2 - ks.p1
    if float(np.linalg.norm(u)) < 1e-6:
        raise InvalidInputError("the tools coincide at q0; the parts cannot be placed")
    u = u / np.linalg.norm(u)
    poses: dict[str, Array] = {"p1": ks.p1, "q1": ks.q1, "p2": ks.p2, "q2": ks.q2, "u": u}
    spec = model_recipe(model).spec
    if not gravity:
        spec.option.gravity = [0.0, 0.0, 0.0]
    bm = base.model
    tool_bodies = tuple(int(bm.site_bodyid[s]) for s in base.site_ids)
    hand_names = [bm.body(b).name for b in tool_bodies]
    # body poses of the hands at q0 (the weld's frames)
    d = mujoco.MjData(bm)
    d.qpos[:] = base.qpos(q)
    mujoco.mj_kinematics(bm, d)
    hand_pose = [(d.xpos[b].copy(), d.xquat[b].copy()) for b in tool_bodies]
    if isinstance(scene, PegInHole):
        _peg_in_hole(spec, scene, poses)
        names: tuple[str, ...] = ("peg", "block")
        held_by = (0, 1)
    else:
        _carry_box(spec, scene, poses)
        names = ("box",)
        held_by = (0, 0)
    # welds at q0: body2 (the part) relative to body1 (the hand)
    for arm in (0, 1):
        part = names[held_by[arm]] if len(names) > 1 else names[0]
        pb = spec.body(part)
        ph, qh = hand_pose[arm]
        rel_p = quat_rotate(quat_conj(qh), np.asarray(pb.pos) - ph)
        rel_q = quat_mul(quat_conj(qh), np.asarray(pb.quat))
        _weld(spec, f"grasp{arm + 1}", hand_names[arm], part, rel_p, rel_q, scene.grasp)
        site = spec.body(hand_names[arm]).add_site(name=f"wrist{arm + 1}_ft", size=[0.01, 0, 0])
        del site
        for kind, typ in (("force", mujoco.mjtSensor.mjSENS_FORCE),
                          ("torque", mujoco.mjtSensor.mjSENS_TORQUE)):
            sen = spec.add_sensor()
            sen.name = f"wrist{arm + 1}_{kind}"
            sen.type = typ
            sen.objtype = mujoco.mjtObj.mjOBJ_SITE
            sen.objname = f"wrist{arm + 1}_ft"
    if servo == "position":
        for i, act in enumerate(spec.actuators):
            j = i % 7
            rng = bm.jnt_range[bm.actuator_trnid[i, 0]]
            act.set_to_position(kp=POSITION_KP[j], kv=POSITION_KV[j])
            act.ctrlrange = [float(rng[0]), float(rng[1])]
    # the home keyframe: the arms' home, the parts where q0 put them
    home = list(base.qpos_home)
    for name in names:
        b = spec.body(name)
        home += [float(v) for v in b.pos] + [float(v) for v in b.quat]
    for key in spec.keys:
        key.qpos = home
        if servo == "position":
            key.ctrl = list(base.q_home)
    try:
        compiled = spec.compile()
    except ValueError as exc:  # pragma: no cover - the scenes are built to compile
        raise InvalidInputError(f"the {scene.kind} scene does not compile: {exc}") from exc
    part_ids = tuple(int(compiled.body(n).id) for n in names)
    geoms = tuple(tuple(int(g) for g in range(compiled.ngeom)
                        if int(compiled.geom_bodyid[g]) == b) for b in part_ids)
    keep = [compiled.geom(g).name for gs in geoms for g in gs]
    dm = recipe.finish(compiled, keep=keep, name=f"{model}+{scene.kind}")
    sadr = []
    for arm in (1, 2):
        f = compiled.sensor(f"wrist{arm}_force")
        t = compiled.sensor(f"wrist{arm}_torque")
        sadr.append((int(f.adr[0]), int(t.adr[0])))
    ssites = tuple(int(compiled.site(f"wrist{arm}_ft").id) for arm in (1, 2))
    welds = (int(compiled.equality("grasp1").id), int(compiled.equality("grasp2").id))
    inserted = None
    if isinstance(scene, PegInHole):
        bq = np.asarray(spec.body("block").quat)
        hb = quat_rotate(quat_conj(ks.q2), quat_rotate(bq, scene.hole_target_block()))
        inserted = np.array([0.0, 0.0, scene.peg_length]) - hb
    weld_parts = (held_by[0], held_by[1] if len(names) > 1 else 0)
    ids = np.array([dm.site_ids[0], dm.site_ids[1], ssites[0], ssites[1], sadr[0][0],
                    sadr[0][1], sadr[1][0], sadr[1][1], tool_bodies[0], tool_bodies[1],
                    welds[0], welds[1], part_ids[weld_parts[0]], part_ids[weld_parts[1]],
                    part_ids[0], part_ids[1] if len(part_ids) > 1 else -1], dtype=np.int64)
    hand_mass = np.array([compiled.body_subtreemass[b] for b in tool_bodies])
    mouth = scene.hole_mouth_block() if isinstance(scene, PegInHole) else np.zeros(3)
    loads = np.array([(part_ids[weld_parts[arm]], tool_bodies[arm],
                       1.0 / weld_parts.count(weld_parts[arm])) for arm in (0, 1)])
    held = HeldParts(scene, part_ids, names, welds, weld_parts,
                     (tool_bodies[0], tool_bodies[1]), (sadr[0], sadr[1]),
                     (ssites[0], ssites[1]), geoms, u, inserted, ids, hand_mass, mouth,
                     np.array(q, dtype=np.float64), dm.name,
                     (int(compiled.nbody), int(compiled.nsite), int(compiled.nsensordata)),
                     loads)
    return dm, held


__all__ = [
    "POSITION_KP", "POSITION_KV", "CarriedBox", "ContactModel", "GraspModel", "HeldParts",
    "PartScene", "PegInHole", "ServoKind", "build_scene",
]
