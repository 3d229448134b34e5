"""The setup of a robot experiment: the model, the start, the goal and the mating task.

**Tasks** (world frame, m, rad, quaternions ``(w, x, y, z)``):

* relative (the mating): :class:`~dualarm.relative.RelativeFeedback`
  ``v_rd = Kr [p1 + R1 o - p2; eps(Q1 Q_rd Q2^-1)]``. By default the target is derived from the
  model's home: ``o = R1h^T g u`` with ``u`` the unit vector from hand 1 to hand 2 at home
  and ``g`` the mating gap (m), ``Q_rd = Q1h^-1 Q2h`` (the hands' home relative
  orientation). The start is the home plus joint offsets, by default a twist ``+w`` of arm
  1's last joint and ``-w`` of arm 2's, so the hands start apart **and** misaligned;
* absolute: ``p_d = p_a0 + dp``, ``Q_d = Exp(dr) (x) Q_a0`` (an offset of the CTS absolute
  pose at the start) or given absolute values.

:meth:`Setup.controller` builds the :class:`~dualarm.control.Controller` of a variant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from dualarm import laws
from dualarm.control.alpha import ManipulabilityRatio, QPAlpha
from dualarm.control.compliance import RelativeAdmittance
from dualarm.control.controller import Controller
from dualarm.control.jam import JamDetector
from dualarm.errors import InvalidInputError, ScenarioError
from dualarm.experiments.robot.schema import (
    VARIANTS,
    GoalSpec,
    ModelSpec,
    PartsSpec,
    RelativePathSpec,
    RobotExperiment,
    Vector,
)
from dualarm.frames import absolute_frame
from dualarm.references import PeriodicPath, Reference, Waypoints
from dualarm.relative import RelativeFeedback
from dualarm.robot.kinematics import Kinematics, KinState
from dualarm.robot.model import DualArmModel, from_file, load_model
from dualarm.robot.parts import (
    CarriedBox,
    ContactModel,
    GraspModel,
    HeldParts,
    PartScene,
    PegInHole,
    build_scene,
)
from dualarm.rotations import (
    Array,
    quat_conj,
    quat_from_rotvec,
    quat_mul,
    quat_positive,
    quat_rotate,
)


@lru_cache(maxsize=8)
def _load(name: str, path: str | None, sites: tuple[str, ...] | None,
          joints: tuple[tuple[str, ...], ...] | None) -> DualArmModel:
    if path is None:
        return load_model(name)
    if sites is None or joints is None:
        raise ScenarioError("a model file needs 'sites' and 'joints'")
    return from_file(path, (sites[0], sites[1]), (joints[0], joints[1]))


def load_experiment_model(spec: ModelSpec) -> DualArmModel:
    """The :class:`DualArmModel` of ``spec`` (cached per process; models are read-only)."""
    return _load(spec.name, spec.path, tuple(spec.sites) if spec.sites else None,
                 tuple(tuple(j) for j in spec.joints) if spec.joints else None)


@dataclass(frozen=True)
class Setup:
    """Everything derived from a :class:`RobotExperiment` and its model.

    Attributes:
        cfg: the experiment.
        dm: the two-arm model.
        q0: start joints (rad), inside the limits.
        p_d: desired absolute position (m, world).
        q_d: desired absolute orientation ``(w, x, y, z)``.
        relative: the mating task.
        start: start poses ``p1, q1, p2, q2, p_a, q_a`` (m, quaternions).
        reference: the goal's path (``[goal] kind = "waypoints"`` or ``"periodic"``), about
            ``(p_d, q_d)`` = the start's absolute pose; ``None`` for a fixed goal.

    """

    cfg: RobotExperiment
    dm: DualArmModel
    q0: Array
    p_d: Array
    q_d: Array
    relative: RelativeFeedback
    start: dict[str, Array] = field(repr=False)
    reference: Reference | None = None
    held: HeldParts | None = None

    def admittance(self) -> RelativeAdmittance | None:
        """A fresh compliant relative task of ``[mating.compliance]`` (``None`` without)."""
        c = self.cfg.mating.compliance
        if c is None:
            return None
        return RelativeAdmittance(gain=c.gain, leak=math.inf if c.leak is None else c.leak,
                                  max_shift=c.max_shift, bound=c.bound)

    def jam_detector(self) -> JamDetector | None:
        """A fresh jam detector for a peg run with ``[parts] jam = true`` (else ``None``)."""
        p = self.cfg.parts
        if p is None or p.scene != "peg_in_hole" or not p.jam:
            return None
        return JamDetector(depth=p.depth, capture=p.peg_radius + p.clearance + p.chamfer)

    def law_pair(self, variant: str) -> tuple[laws.CooperationLaw, laws.CooperationLaw]:
        """Translation and rotation laws of ``variant``."""
        lp = self.cfg.laws
        if variant == "symmetric":
            return laws.symmetric(), laws.symmetric()
        if variant == "constant":
            return laws.constant(1.0), laws.constant(1.0)
        if variant == "asymmetric":
            return laws.law1(lp.gamma, lp.k_p), laws.law3(lp.gamma, lp.k_w)
        if variant == "barrier":
            return laws.law2(lp.gamma, lp.k_p), laws.law4(lp.gamma, lp.k_w)
        if variant in ("qp", "manipulability"):
            return laws.symmetric(), laws.symmetric()
        raise InvalidInputError(f"unknown variant {variant!r}; valid: {', '.join(VARIANTS)}")

    def controller(self, variant: str) -> Controller:
        """The :class:`Controller` of ``variant``."""
        law_p, law_w = self.law_pair(variant)
        g = self.cfg.gains
        coop = (QPAlpha() if variant == "qp"
                else ManipulabilityRatio() if variant == "manipulability" else None)
        return Controller(p_d=tuple(self.p_d), q_d=tuple(self.q_d), law_p=law_p, law_w=law_w,
                          kp=g.kp, kw=g.kw, relative=self.relative, ik=self.cfg.ik.build(),
                          cooperation=coop, reference=self.reference,
                          feedforward=self.cfg.goal.feedforward)


def _n_vec(v: Vector, n: int, name: str, model: str) -> Array:
    if len(v) != n:
        raise ScenarioError(f"invalid '{name}': model {model!r} has {n} controlled joints, "
                            f"got {len(v)} values")
    return np.array(v, dtype=np.float64)


def start_configuration(cfg: RobotExperiment, dm: DualArmModel) -> Array:
    """Start joints ``q0`` (rad): ``start.q0``, else home + ``offset`` + wrist twist.

    Raises:
        ScenarioError: wrong length, or ``q0`` outside the joint limits (names the joint).

    """
    s = cfg.start
    n = dm.n_joints
    if s.q0 is not None:
        q0 = _n_vec(s.q0, n, "start.q0", dm.name)
    else:
        q0 = np.array(dm.q_home, dtype=np.float64)
        if s.offset is not None:
            q0 = q0 + _n_vec(s.offset, n, "start.offset", dm.name)
        q0[dm.n_arm1 - 1] += s.wrist_twist
        q0[n - 1] -= s.wrist_twist
        q0[0] += s.spread
        q0[dm.n_arm1] -= s.spread
    bad = dm.limit_violations(q0)
    if bad:
        raise ScenarioError(f"start configuration outside the joint limits of {dm.name!r}: "
                            + "; ".join(bad))
    return q0


def build(cfg: RobotExperiment, dm: DualArmModel | None = None) -> Setup:
    """Load the model (unless given) and derive ``q0``, the goal and the mating task."""
    dm = load_experiment_model(cfg.model) if dm is None else dm
    q0 = start_configuration(cfg, dm)
    held: HeldParts | None = None
    if cfg.parts is not None:
        try:
            dm, held = build_scene(part_scene(cfg.parts), q0, cfg.model.name,
                                   cfg.physics.servo, cfg.physics.gravity)
        except InvalidInputError as exc:
            raise ScenarioError(f"invalid [parts]: {exc}") from None
    kin = Kinematics(dm)
    home = kin.update(dm.q_home)
    ks = kin.update(q0)
    p_a, q_a = absolute_frame(ks.p1, ks.q1, ks.p2, ks.q2)
    g = cfg.goal
    reference: Reference | None = None
    if g.kind in ("waypoints", "periodic"):
        p_d, q_d = p_a, q_a
        reference = _goal_reference(g)
    elif g.kind == "offset":
        p_d = p_a + np.asarray(g.position)
        q_d = quat_mul(quat_from_rotvec(np.asarray(g.rotation)), q_a)
    else:
        p_d = np.asarray(g.position, dtype=np.float64)
        q_d = (np.asarray(g.quaternion, dtype=np.float64) if g.quaternion is not None
               else quat_from_rotvec(np.asarray(g.rotation)))
    q_d = quat_positive(q_d / np.linalg.norm(q_d))
    m = cfg.mating
    offset, q_rd, trajectory = _relative_target(cfg, held, ks, home)
    rel = RelativeFeedback(kr=m.kr, offset=tuple(float(v) for v in offset),
                           q_rd=(float(q_rd[0]), float(q_rd[1]), float(q_rd[2]), float(q_rd[3])),
                           feedforward=m.feedforward, trajectory=trajectory)
    start = {"p1": ks.p1, "q1": ks.q1, "p2": ks.p2, "q2": ks.q2, "p_a": p_a, "q_a": q_a}
    return Setup(cfg, dm, q0, np.asarray(p_d, dtype=np.float64), q_d, rel, start, reference,
                 held)


def _relative_target(cfg: RobotExperiment, held: HeldParts | None, ks: KinState,
                     home: KinState) -> tuple[Array, Array, Reference | None]:
    """The mating task's offset (m, frame 1), ``Q_rd`` and relative path.

    A peg scene's are the scene's (inserted, aligned, the insertion path); a box is held
    where the start holds it, less ``[parts] misfit`` along the grasp line; else
    ``[mating]``'s (default: the gap along the home line and the home relative orientation).
    """
    m = cfg.mating
    if held is not None and held.inserted_offset is not None:
        assert cfg.parts is not None
        o0 = quat_rotate(quat_conj(ks.q1), ks.p2 - ks.p1)
        return (held.inserted_offset, np.array([1.0, 0.0, 0.0, 0.0]),
                _insertion_path(cfg.parts, o0 - held.inserted_offset))
    keep = held is not None  # a box: the start's relative pose is the grasp
    if keep or m.offset == "start":
        offset = quat_rotate(quat_conj(ks.q1), ks.p2 - ks.p1)
        if keep and cfg.parts is not None and cfg.parts.misfit:  # taught on a shorter box
            n = float(np.linalg.norm(offset))
            if not abs(cfg.parts.misfit) < 0.5 * n:
                raise ScenarioError(f"[parts] misfit = {cfg.parts.misfit} m must be smaller "
                                    f"in size than half the hands' gap, {0.5 * n:.4g} m")
            offset = offset * (1.0 - cfg.parts.misfit / n)
    elif m.offset is not None:
        offset = np.asarray(m.offset, dtype=np.float64)
    else:
        line = home.p2 - home.p1
        dist = float(np.linalg.norm(line))
        if dist < 1e-9:
            raise ScenarioError("the tools coincide at home; give 'mating.offset' explicitly")
        offset = quat_rotate(quat_conj(home.q1), line * (m.gap / dist))
    if keep or m.q_rd == "start":
        q_rd = quat_mul(quat_conj(ks.q1), ks.q2)
    elif m.q_rd is not None:
        q_rd = np.asarray(m.q_rd, dtype=np.float64)
    else:
        q_rd = quat_mul(quat_conj(home.q1), home.q2)
    q_rd = quat_positive(q_rd / np.linalg.norm(q_rd))
    return offset, q_rd, _relative_reference(m.trajectory, offset)


def part_scene(p: PartsSpec) -> PartScene:
    """The :mod:`dualarm.robot.parts` scene of a ``[parts]`` table."""
    contact = ContactModel(friction=p.friction, solref=(p.contact_time_constant, 1.0))
    grasp = GraspModel(solref=(p.grasp_time_constant, 1.0))
    if p.scene == "peg_in_hole":
        return PegInHole(peg_radius=p.peg_radius, peg_length=p.peg_length,
                         clearance=p.clearance, chamfer=p.chamfer, depth=p.depth,
                         reach=p.reach, misplacement=(p.misplacement[0], p.misplacement[1]),
                         peg_mass=p.peg_mass, block_mass=p.block_mass,
                         contact=contact, grasp=grasp)
    return CarriedBox(width=p.width, overlap=p.overlap, mass=p.mass, contact=contact,
                      grasp=grasp)


def _insertion_path(p: PartsSpec, start: Array) -> Reference:
    """The peg's relative path: displacements (m, frame 1) of the inserted offset.

    From the start (``start``: the start's offset less the inserted one), minimum-jerk
    segments: lift the tip to ``approach`` above the mouth's level (``z_1``) by a third of
    ``align_time``, move over the hole by ``align_time``, then insert to the bottom over
    ``insert_time``.
    """
    back = p.approach + p.depth
    t1, t2 = p.align_time / 3.0, p.align_time
    pts = [list(start), [start[0], start[1], max(back, float(start[2]))], [0.0, 0.0, back],
           [0.0, 0.0, 0.0]]
    return Waypoints([0.0, t1, t2, t2 + p.insert_time], pts)


def _goal_reference(g: GoalSpec) -> Reference:
    """The goal's path of a ``waypoints`` or ``periodic`` goal."""
    try:
        if g.kind == "waypoints":
            return Waypoints(g.t, g.position, g.rotation, g.interpolation)
        return PeriodicPath(g.amplitude, g.frequency, g.phase)
    except InvalidInputError as exc:
        raise ScenarioError(f"invalid [goal]: {exc}") from None


def _mating_axes(offset: Array) -> Array:
    """Rotation matrix (frame 1 <- mating axes) whose z axis is the unit ``offset``."""
    z = offset / np.linalg.norm(offset)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _relative_reference(spec: RelativePathSpec | None, offset: Array) -> Reference | None:
    """The mating task's relative pose path, in frame 1."""
    if spec is None:
        return None
    n = len(spec.t)
    pos = np.zeros((n, 3)) if spec.position is None else np.asarray(spec.position, float)
    rot = np.zeros((n, 3)) if spec.rotation is None else np.asarray(spec.rotation, float)
    if spec.frame == "mating":
        if float(np.linalg.norm(offset)) < 1e-9:
            raise ScenarioError("[mating.trajectory] frame = 'mating' needs a non-zero offset")
        r = _mating_axes(offset)
        pos, rot = pos @ r.T, rot @ r.T
    try:
        return Waypoints(spec.t, pos, rot, spec.interpolation)
    except InvalidInputError as exc:
        raise ScenarioError(f"invalid [mating.trajectory]: {exc}") from None


__all__ = ["Setup", "build", "load_experiment_model", "part_scene", "start_configuration"]
