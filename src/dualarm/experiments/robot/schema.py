"""The robot experiment's configuration: pydantic models of a TOML file, and the built-ins.

A :class:`RobotExperiment` names the two-arm model, the duration and control rate, the
mode (kinematic or MuJoCo dynamics), the variants to run (:data:`VARIANTS`), the start
configuration, the absolute goal, the mating (relative) task, the absolute gains, the
parameters of the adaptive laws and the weights of the joint-velocity QP
(``examples/robot_mating.toml``). Unknown keys and invalid values are a
:class:`~dualarm.errors.ScenarioError` naming the field.

Reading and validating a file imports neither the task-space integrators nor the robot
control loop; checking a registry model name imports :mod:`dualarm.robot.model` (MuJoCo).
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from dualarm.errors import ScenarioError
from dualarm.validation import (
    Flag,
    Number,
    check_file_kind,
    check_kind_keys,
    check_quaternion,
    read_toml,
    validate,
)

if TYPE_CHECKING:  # pragma: no cover
    from dualarm.control.config import IKConfig

VariantName = Literal["symmetric", "constant", "asymmetric", "barrier", "qp", "manipulability"]
"""The name of a cooperation variant (how alpha is chosen), as experiment files spell it."""
VARIANTS: tuple[VariantName, ...] = ("symmetric", "constant", "asymmetric", "barrier", "qp",
                                     "manipulability")
"""The cooperation variants, in display order: the paper's four (symmetric, master-slave, laws
1+3, laws 2+4), alpha chosen by the QP, and the manipulability-ratio baseline."""
_STRICT = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
Vector = list[Number]
"""A vector as an experiment file gives it: a list of floats (m, rad or rad/s by field)."""


def _available_models() -> tuple[str, ...]:
    """The model registry's names (imports :mod:`dualarm.robot.model`, hence MuJoCo)."""
    from dualarm.robot.model import available_models

    return available_models()


class ModelSpec(BaseModel):
    """Which two-arm model: a registry name, or an MJCF/URDF path with site and joint names."""

    model_config = _STRICT
    name: str = Field("default", description="registry name (default, panda_pair, yumi)")
    path: str | None = Field(None, description="MJCF/URDF file; overrides name")
    sites: list[str] | None = Field(None, description="tool sites of arm 1 and arm 2")
    joints: list[list[str]] | None = Field(None, description="joint names of arm 1, arm 2")

    @model_validator(mode="after")
    def _check(self) -> ModelSpec:
        if self.path is None:
            names = _available_models()
            if self.name not in names:
                close = difflib.get_close_matches(self.name, names, n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                raise ValueError(f"unknown model {self.name!r}; {hint}valid names: "
                                 f"{', '.join(names)} (or give 'path')")
            if self.sites is not None or self.joints is not None:
                raise ValueError("'sites' and 'joints' apply to a model given by 'path' only")
        else:
            if self.sites is None or len(self.sites) != 2:
                raise ValueError("a model file needs 'sites' = [tool site of arm 1, of arm 2]")
            if self.joints is None or len(self.joints) != 2 or not all(self.joints):
                raise ValueError("a model file needs 'joints' = [[arm 1 joints], [arm 2 joints]]")
        return self


class StartSpec(BaseModel):
    """Start configuration: home + ``offset`` + spread + wrist twist, or explicit ``q0`` (rad)."""

    model_config = _STRICT
    q0: Vector | None = Field(None, description="explicit start joints (rad); overrides the rest")
    offset: Vector | None = Field(None, description="added to the home configuration (rad)")
    wrist_twist: Number = Field(0.6, description="+w on arm 1's last joint, -w on arm 2's (rad)")
    spread: Number = Field(0.3, description="+s on arm 1's first joint, -s on arm 2's (rad)")


def _check_waypoints(t: Vector | None, position: Any, rotation: Any, where: str) -> None:
    if t is None or len(t) < 2:
        raise ValueError(f"{where}: waypoints need 't' with at least 2 increasing times (s), "
                         "the first 0")
    if t[0] != 0.0 or any(b <= a for a, b in zip(t, t[1:], strict=False)):
        raise ValueError(f"{where}: 't' must increase from 0, got {t}")
    for name, rows in (("position", position), ("rotation", rotation)):
        if rows is None:
            continue
        if (not isinstance(rows, list) or len(rows) != len(t)
                or not all(isinstance(r, list) and len(r) == 3 for r in rows)):
            raise ValueError(f"{where}: '{name}' must be {len(t)} rows of 3 numbers (one per "
                             f"time in 't'), got {rows}")


class GoalSpec(BaseModel):
    """Absolute goal: an offset of the start's CTS absolute pose, absolute values, or a path.

    ``kind = "waypoints"``: ``t`` (s), ``position`` (one offset of the start's absolute
    position per time, m, world frame), ``rotation`` (rotation vectors ``r``: ``Q_d =
    Exp(r) Q_a0``, rad), ``interpolation`` (``minimum-jerk`` or ``spline``). ``kind =
    "periodic"``: ``amplitude`` (3 m, or 6: then rad), ``frequency`` (Hz), ``phase`` (rad)
    about the start pose. ``feedforward = false`` tracks a moving goal with feedback only.
    """

    model_config = _STRICT
    kind: Literal["offset", "absolute", "waypoints", "periodic"] = "offset"
    position: Vector | list[Vector] = Field(
        default_factory=lambda: [0.0, -0.15, 0.0],
        description="dp (offset) or p_d (absolute), m, world frame; waypoints: one per time")
    rotation: Vector | list[Vector] = Field(
        default_factory=lambda: [0.0, 0.0, 0.3],
        description="rotation vector (rad, world frame): dr or Q_d; waypoints: one per time")
    quaternion: Vector | None = Field(None, description="Q_d (w, x, y, z) for kind 'absolute'")
    t: Vector | None = Field(None, description="waypoint times (s), increasing, the first 0")
    interpolation: Literal["minimum-jerk", "spline"] = "minimum-jerk"
    amplitude: Vector | None = Field(None, description="periodic: 3 (m) or 6 (m, rad)")
    frequency: Number = Field(0.25, gt=0, description="periodic (Hz)")
    phase: Vector | Number = Field(0.0, description="periodic: rad, one or per component")
    feedforward: Flag = Field(True, description="feed the goal's twist forward")

    @model_validator(mode="after")
    def _check(self) -> GoalSpec:
        check_kind_keys(self, self.kind, {
            "offset": {"position", "rotation"},
            "absolute": {"position", "rotation", "quaternion"},
            "waypoints": {"t", "position", "rotation", "interpolation"},
            "periodic": {"amplitude", "frequency", "phase"}}, "[goal]")
        if self.kind == "waypoints":
            if "rotation" not in self.model_fields_set and self.t is not None:
                object.__setattr__(self, "rotation", [[0.0, 0.0, 0.0] for _ in self.t])
            _check_waypoints(self.t, self.position, self.rotation, "[goal]")
            return self
        if self.t is not None:
            raise ValueError("'t' applies to kind = 'waypoints' only")
        if self.kind == "periodic":
            if self.amplitude is None or len(self.amplitude) not in (3, 6):
                raise ValueError("kind = 'periodic' needs 'amplitude' with 3 (m) or 6 (m, rad) "
                                 "numbers")
            return self
        if self.amplitude is not None:
            raise ValueError("'amplitude' applies to kind = 'periodic' only")
        if (len(self.position) != 3 or len(self.rotation) != 3
                or any(isinstance(v, list) for v in (*self.position, *self.rotation))):
            raise ValueError("position and rotation must have 3 components each")
        if self.quaternion is not None:
            if self.kind != "absolute":
                raise ValueError("'quaternion' applies to kind = 'absolute' only")
            check_quaternion("quaternion", self.quaternion)
        return self


class RelativePathSpec(BaseModel):
    """A relative pose trajectory of the mating task (``[mating.trajectory]``).

    Waypoints of the offset (m, added to the mating offset) and rotation vectors ``r``
    (rad: ``Q_rd(t) = Exp(r) Q_rd``), both in ``frame``: ``"tool1"`` (tool 1's axes) or
    ``"mating"`` (axes whose z is the mating axis, from hand 1 to hand 2: a rotation about
    z turns hand 2 about the line between the hands, as screwing a cap).
    """

    model_config = _STRICT
    t: Vector = Field(description="times (s), increasing, the first 0")
    position: list[Vector] | None = Field(None, description="offset displacements (m)")
    rotation: list[Vector] | None = Field(None, description="rotation vectors (rad)")
    interpolation: Literal["minimum-jerk", "spline"] = "minimum-jerk"
    frame: Literal["tool1", "mating"] = "tool1"

    @model_validator(mode="after")
    def _check(self) -> RelativePathSpec:
        _check_waypoints(self.t, self.position, self.rotation, "[mating.trajectory]")
        return self


class ComplianceSpec(BaseModel):
    """A compliant relative task (``[mating.compliance]``, a part held by both hands).

    The relative position reference gives way to the measured internal force
    (:class:`dualarm.control.compliance.RelativeAdmittance`).
    """

    gain: Number = Field(0.004, gt=0, description="admittance (m/s per N)")
    leak: Number | None = Field(None, gt=0, description="return to the nominal reference (s); "
                               "none by default")
    max_shift: Number = Field(0.01, gt=0, description="largest shift of the reference (m)")
    bound: Number = Field(5.0, gt=0, description="the squeeze it must stay under (N)")
    model_config = _STRICT


class MatingSpec(BaseModel):
    """Relative (mating) task: target relative pose and feedback gain."""

    model_config = _STRICT
    kr: Number = Field(3.0, gt=0, description="relative feedback gain Kr (1/s), > 0")
    gap: Number = Field(0.22, ge=0, description="final hand distance along the home line (m)")
    offset: Vector | Literal["start"] | None = Field(
        None, description="desired p2 - p1 in frame 1 (m), or 'start' (the start's); "
                          "overrides gap")
    q_rd: Vector | Literal["start"] | None = Field(
        None, description="desired Q1^-1 Q2 (w, x, y, z), or 'start' (the start's); "
                          "default: the home relative orientation")
    feedforward: Flag = Field(True, description="feed forward tool 1's turning: p_rd += "
                              "omega_1 x R1 offset (docs/math.md#feedforward)")
    trajectory: RelativePathSpec | None = Field(None, description="a relative pose path")
    compliance: ComplianceSpec | None = Field(None, description="admittance on the reference")

    @model_validator(mode="after")
    def _check(self) -> MatingSpec:
        if self.offset not in (None, "start") and len(self.offset) != 3:
            raise ValueError("offset must have 3 components")
        if self.q_rd != "start":
            check_quaternion("q_rd", self.q_rd)
        return self


class GainsSpec(BaseModel):
    """Absolute feedback gains ``Kp`` (1/s) and ``Kw`` (1/s)."""

    model_config = _STRICT
    kp: Number = Field(1.0, gt=0, description="absolute position gain (1/s), > 0")
    kw: Number = Field(2.0, gt=0, description="absolute orientation gain (1/s), > 0")


class LawSpec(BaseModel):
    """Parameters of the adaptive laws (laws 1-4).

    ``k_p`` has the units of ``c_p = e_p . p_rd`` (m^2/s); the paper's 0.25 is for a 1 m
    task, the default 0.1 suits errors of ~0.15 m. ``k_w`` (1/s) as in the paper.
    """

    model_config = _STRICT
    gamma: Number = Field(100.0, gt=0, description="adaptation gain (1/s), > 0")
    k_p: Number = Field(0.1, ge=0, description="translation damping, >= 0")
    k_w: Number = Field(0.25, ge=0, description="rotation damping, >= 0")


class IKSpec(BaseModel):
    """The joint-velocity QP (:class:`dualarm.control.config.IKConfig`).

    Unlike the API's ``IKConfig``, collision avoidance is on by default here (the demo and
    every robot experiment).
    """

    model_config = _STRICT
    relative_weight: Number = Field(1e3, ge=0)
    absolute_weight: Number = Field(1.0, ge=0)
    damping: Number = Field(1e-6, ge=0)
    posture_weight: Number = Field(0.0, ge=0)
    posture_gain: Number = Field(1.0, ge=0)
    null_posture_weight: Number = Field(
        1e-4, ge=0, description="posture in the null space of the cooperative tasks")
    limit_gain: Number = Field(0.95, gt=0, le=1)
    hard_relative: Flag = False
    hierarchical: Flag = Field(False, description="strict priorities (else weighted)")
    level_damping: list[Number] = Field([0.1, 1e-3], min_length=1,
                                       description="damping of a blocked hierarchy level")
    solver: str = Field("daqp", description="daqp, or a qpsolvers backend (weighted only)")
    collision: Flag = Field(True, description="arm-arm and arm-table collision avoidance")
    collision_margin: Number = Field(0.01, ge=0, description="distance kept (m)")
    collision_detection: Number = Field(0.10, gt=0, description="pairs closer get a row (m)")
    collision_gain: Number = Field(0.05, gt=0, le=1)
    acceleration_limit: Number | None = Field(None, gt=0, description="rad/s^2")

    def build(self) -> IKConfig:
        """The :class:`IKConfig`."""
        from dualarm.control.config import IKConfig
        from dualarm.errors import InvalidInputError

        try:
            return IKConfig(**self.model_dump())
        except InvalidInputError as exc:
            raise ScenarioError(f"invalid [ik]: {exc}") from None


class PartsSpec(BaseModel):
    """Held parts (``[parts]``, MuJoCo physics; :mod:`dualarm.robot.parts`). m, kg, s.

    ``scene = "peg_in_hole"``: hand 1 holds a peg, hand 2 a block with a hole; the relative
    task first aligns the peg ``approach`` above the hole's mouth (by ``align_time``), then
    inserts it to the bottom over ``insert_time``. ``scene = "carry_box"``: both hands hold one
    box; the relative task holds the grasp. ``jam``: stop a peg run at a jam.
    """

    model_config = _STRICT
    scene: Literal["peg_in_hole", "carry_box"]
    peg_radius: Number = Field(0.010, gt=0)
    peg_length: Number = Field(0.10, gt=0, description="beyond tool 1's point")
    clearance: Number = Field(0.0008, description="radial, peg to the hole's walls")
    chamfer: Number = Field(0.003, ge=0)
    depth: Number = Field(0.04, gt=0, description="of the hole")
    reach: Number = Field(0.22, gt=0, description="tool 2's point to the hole's axis")
    misplacement: list[Number] = Field([0.0012, 0.0], min_length=2, max_length=2,
                                      description="the real hole against the task's (m)")
    peg_mass: Number = Field(0.1, gt=0)
    block_mass: Number = Field(0.4, gt=0)
    approach: Number = Field(0.02, ge=0, description="the tip's stand-off above the mouth")
    align_time: Number = Field(3.0, gt=0, description="when the insertion starts (s)")
    insert_time: Number = Field(2.0, gt=0, description="how long it takes (s)")
    jam: Flag = Field(True, description="stop the run at a jam")
    width: Number = Field(0.08, gt=0, description="the box's cross-section")
    overlap: Number = Field(0.01, ge=0, description="the box's ends inside the hands")
    misfit: Number = Field(0.004, description="the relative task was taught on a box shorter "
                          "by this (m): the hands squeeze the real one")
    mass: Number = Field(1.0, gt=0, description="the box's mass")
    settle: Number = Field(0.5, ge=0, description="when the carry starts (s): the squeeze "
                          "over the carry is taken from there")
    friction: Number = Field(0.3, ge=0)
    grasp_time_constant: Number = Field(0.004, gt=0, description="the weld's solref (s)")
    contact_time_constant: Number = Field(0.004, gt=0, description="the contacts' solref (s)")

    @model_validator(mode="after")
    def _check(self) -> PartsSpec:
        peg = {"peg_radius", "peg_length", "clearance", "chamfer", "depth", "reach", "misplacement",
               "peg_mass", "block_mass", "approach", "align_time", "insert_time", "jam"}
        box = {"width", "overlap", "misfit", "mass", "settle"}
        check_kind_keys(self, self.scene, {"peg_in_hole": peg, "carry_box": box}, "[parts]",
                        kind_field="scene")
        return self


class PhysicsSpec(BaseModel):
    """How the joints are driven under MuJoCo physics (``[physics]``, ``mode = "dynamic"``)."""

    model_config = _STRICT
    servo: Literal["velocity", "position"] = Field(
        "velocity", description="velocity servos (ctrl = qdot) or position servos")
    gravity: Flag = Field(True, description="gravity on (the arms are compensated)")


class RobotExperiment(BaseModel):
    """A complete robot experiment (see :mod:`dualarm.experiments.robot`)."""

    model_config = _STRICT
    name: str = "mating"
    model: ModelSpec = Field(default_factory=ModelSpec)  # validated (MuJoCo) on use only
    duration: Number = Field(6.0, gt=0, le=600, description="simulated time (s)")
    rate_hz: Number = Field(500.0, ge=10, le=10000, description="control rate (Hz)")
    mode: Literal["kinematic", "dynamic"] = "kinematic"
    physics_dt: Number = Field(1e-3, gt=0, description="MuJoCo step in dynamic mode (s)")
    variants: list[VariantName] = Field(default_factory=lambda: list(VARIANTS))
    start: StartSpec = StartSpec()
    goal: GoalSpec = GoalSpec()
    mating: MatingSpec = MatingSpec()
    gains: GainsSpec = GainsSpec()
    laws: LawSpec = LawSpec()
    ik: IKSpec = IKSpec()
    parts: PartsSpec | None = None
    physics: PhysicsSpec = PhysicsSpec()

    @model_validator(mode="after")
    def _check(self) -> RobotExperiment:
        if self.parts is not None:
            if self.mode != "dynamic":
                raise ValueError("[parts] needs mode = 'dynamic' (held parts are simulated "
                                 "under MuJoCo physics)")
            if self.model.path is not None or self.model.name not in ("default", "panda_pair"):
                raise ValueError("[parts] scenes are built on the models 'default' and "
                                 f"'panda_pair', got {self.model.path or self.model.name!r}")
            m = self.mating
            if self.parts.scene == "peg_in_hole" and (m.offset is not None or m.q_rd is not None
                                                      or m.trajectory is not None):
                raise ValueError("the peg_in_hole scene sets the relative task itself (align, "
                                 "then insert): remove [mating] offset, q_rd and trajectory")
            if self.parts.scene == "carry_box" and (m.offset not in (None, "start")
                                                    or m.q_rd not in (None, "start")):
                raise ValueError("the carry_box scene holds the grasp: [mating] offset and "
                                 "q_rd must be 'start' or left out")
        if self.parts is None and self.physics != PhysicsSpec():
            raise ValueError("[physics] applies to held-parts scenes only (add [parts]); the "
                             "models' own actuators drive a run without parts")
        if self.mating.compliance is not None and (self.parts is None
                                                   or self.parts.scene != "carry_box"):
            raise ValueError("[mating.compliance] needs a part held by both hands: [parts] "
                             "scene = 'carry_box'")
        if not self.variants:
            raise ValueError(f"variants must name at least one of {', '.join(VARIANTS)}")
        if len(set(self.variants)) != len(self.variants):
            raise ValueError("variants must not repeat")
        if self.mode == "dynamic" and self.physics_dt > 1.0 / self.rate_hz:
            raise ValueError(f"physics_dt must be <= 1/rate_hz = {1.0 / self.rate_hz:g} s")
        ratio = 1.0 / (self.rate_hz * self.physics_dt)
        if self.mode == "dynamic" and abs(ratio - round(ratio)) > 1e-6 * ratio:
            raise ValueError(f"1/rate_hz = {1.0 / self.rate_hz:g} s must be a whole number of "
                             f"physics steps of {self.physics_dt:g} s")
        return self


def parse_experiment(data: Mapping[str, Any]) -> RobotExperiment:
    """Validate an experiment mapping; raise :class:`ScenarioError` with one clear line."""
    return validate(RobotExperiment, data)


def load_experiment(path: str | Path) -> RobotExperiment:
    """Load and validate an experiment TOML file (see ``examples/robot_mating.toml``)."""
    data = read_toml(path, "experiment")
    check_file_kind(data, path, "robot experiment")
    return parse_experiment(data)


def _with(cfg: RobotExperiment, **changes: Any) -> RobotExperiment:
    """A validated copy of ``cfg`` with top-level (or dotted ``a.b``) fields replaced."""
    data = cfg.model_dump()
    for key, value in changes.items():
        cur = data
        *head, last = key.split(".")
        for h in head:
            cur = cur[h]
        cur[last] = value
    return parse_experiment(data)


def builtin_experiment(model: str = "default") -> RobotExperiment:
    """The built-in nominal demo tuned for ``model`` (``default``, ``panda_pair``, ``yumi``).

    The Panda models use the defaults of :class:`RobotExperiment`; YuMi (smaller, hands 0.64 m
    apart at home) uses the same design with its own numbers (``examples/robot_yumi.toml``).
    """
    if model in ("default", "panda_pair"):
        return parse_experiment({"name": "mating", "model": {"name": model}})
    if model == "yumi":
        return parse_experiment({
            "name": "mating_yumi", "model": {"name": "yumi"},
            "start": {"wrist_twist": 0.3, "spread": 0.0},
            "goal": {"position": [0.0, -0.15, 0.0], "rotation": [0.0, 0.0, 0.3]},
            "mating": {"gap": 0.22},
        })
    close = difflib.get_close_matches(str(model), _available_models(), n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    raise ScenarioError(f"no built-in experiment for model {model!r}; {hint}valid: "
                        f"{', '.join(_available_models())}")


def far_goal_experiment() -> RobotExperiment:
    """The limit-pushing scenario: the goal lies 0.39 m back, right and down.

    Arm 2 (right) folds into its shoulder (joint 2) and elbow (joint 4) limits and the goal
    is not reachable; the joint limits, not the cooperation law, decide the final error.
    """
    return _with(builtin_experiment("default"), name="far_goal",
                 **{"goal.position": [-0.25, -0.15, -0.25]})


__all__ = [
    "VARIANTS", "ComplianceSpec", "GainsSpec", "GoalSpec", "IKSpec", "LawSpec", "MatingSpec",
    "ModelSpec", "PartsSpec", "PhysicsSpec", "RobotExperiment", "StartSpec", "VariantName",
    "Vector", "builtin_experiment",
    "far_goal_experiment", "load_experiment", "parse_experiment",
]
