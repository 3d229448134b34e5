"""Scenario files: a pydantic model of a task-space scenario, loaded from TOML.

Unknown keys are rejected with a suggestion; every value is checked (finite numbers,
positive gains, ``k >= 0``, barrier ``alpha0`` in ``(0, 1)``, vector lengths matching the
plant, ``duration > 0``). Every failure is a :class:`dualarm.errors.ScenarioError` naming
the field and the valid range. Slightly non-unit quaternions are normalised; a zero one is
rejected.

Example (``examples/pose_asymmetric.toml``)::

    plant = "frames"
    duration = 10.0
    [initial]
    p1 = [1.0, 0.0, -0.2]
    p2 = [0.0, 0.2, 0.25]
    q1 = [0.9, 0.261, 0.0, 0.348]
    q2 = [0.9, -0.195, -0.389, 0.0]
    [target]
    p = [0.0, 0.0, 0.0]
    q = [0.921, 0.275, 0.0, 0.275]
    [law.translation]
    kind = "asymmetric"
    [law.rotation]
    kind = "asymmetric"
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from dualarm.errors import InvalidInputError, ScenarioError
from dualarm.laws import CooperationLaw, make_law
from dualarm.problem import TaskSpaceProblem
from dualarm.references import PeriodicPath, Reference, Waypoints
from dualarm.relative import PeriodicRelative, RelativeFeedback
from dualarm.validation import (
    Flag,
    Number,
    check_file_kind,
    check_kind_keys,
    check_quaternion,
    read_toml,
    validate,
)

_STRICT = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

Vector = list[Number]


class LawConfig(BaseModel):
    """One channel's cooperation law (paper laws 1-4 or a fixed split)."""

    model_config = _STRICT
    kind: Literal["symmetric", "constant", "compensated", "asymmetric", "barrier"] = "symmetric"
    gamma: Number = Field(100.0, gt=0, description="adaptation gain (1/s), > 0")
    k: Number = Field(0.25, ge=0, description="damping, >= 0")
    alpha0: Number = Field(0.5, description="initial or fixed alpha")

    @model_validator(mode="after")
    def _alpha0(self) -> LawConfig:
        if self.kind == "barrier" and not 0.0 < self.alpha0 < 1.0:
            raise ValueError(f"alpha0 of a barrier law must be in (0, 1), got {self.alpha0}")
        if self.kind == "symmetric" and self.alpha0 != 0.5:
            raise ValueError(f"the symmetric law has alpha0 = 0.5, got {self.alpha0}")
        return self

    def build(self, use_abs: bool) -> CooperationLaw:
        """The :class:`CooperationLaw` (``use_abs``: translation laws use ``k + |c|``).

        ``compensated`` is a constant law whose absolute command compensates the split
        (:attr:`compensates`).
        """
        kind = "constant" if self.kind == "compensated" else self.kind
        return make_law(kind, self.alpha0, self.gamma, self.k, use_abs)

    @property
    def compensates(self) -> bool:
        """Whether the channel's absolute command cancels the split (paper ``trivial``)."""
        return self.kind == "compensated"


class LawsConfig(BaseModel):
    """Laws per channel."""

    model_config = _STRICT
    translation: LawConfig = LawConfig()
    rotation: LawConfig = LawConfig()


class InitialConfig(BaseModel):
    """Initial end-effector state."""

    model_config = _STRICT
    p1: Vector
    p2: Vector
    q1: Vector | None = None
    q2: Vector | None = None

    @model_validator(mode="after")
    def _quats(self) -> InitialConfig:
        object.__setattr__(self, "q1", check_quaternion("q1", self.q1))
        object.__setattr__(self, "q2", check_quaternion("q2", self.q2))
        return self


class TargetConfig(BaseModel):
    """Desired absolute pose, fixed or moving along a reference (:mod:`dualarm.references`).

    ``kind = "waypoints"``: ``t`` (s), ``position`` (one displacement of ``p`` per time, m),
    ``rotation`` (rotation vectors ``r``, ``Q_d = Exp(r) q``; frames), ``interpolation``.
    ``kind = "periodic"``: ``amplitude`` (3 m, or 6: then rad), ``frequency`` (Hz),
    ``phase`` (rad). ``feedforward = false`` tracks with feedback only.
    """

    model_config = _STRICT
    p: Vector
    q: Vector | None = None
    kind: Literal["fixed", "waypoints", "periodic"] = "fixed"
    t: Vector | None = None
    position: list[Vector] | None = None
    rotation: list[Vector] | None = None
    interpolation: Literal["minimum-jerk", "spline"] = "minimum-jerk"
    amplitude: Vector | None = None
    frequency: Number = Field(0.25, gt=0, description="periodic (Hz), > 0")
    phase: Number | Vector = 0.0
    feedforward: Flag = Field(True, description="feed the goal's twist forward")

    @model_validator(mode="after")
    def _quat(self) -> TargetConfig:
        object.__setattr__(self, "q", check_quaternion("q", self.q))
        if self.kind == "waypoints" and (self.t is None or self.position is None):
            raise ValueError("target kind 'waypoints' needs 't' and 'position'")
        if self.kind == "periodic" and self.amplitude is None:
            raise ValueError("target kind 'periodic' needs 'amplitude'")
        check_kind_keys(self, self.kind, {
            "fixed": set(), "waypoints": {"t", "position", "rotation", "interpolation"},
            "periodic": {"amplitude", "frequency", "phase"}}, "target")
        return self

    def reference(self, n: int) -> Reference | None:
        """The goal's reference (``None`` for a fixed goal); ``n``: the position dimension."""
        try:
            if self.kind == "waypoints":
                pos = [list(r) + [0.0] * (3 - len(r)) for r in self.position or []]
                if any(len(r) != n for r in self.position or []):
                    raise InvalidInputError(f"target.position rows must have {n} numbers")
                return Waypoints(self.t, pos, self.rotation, self.interpolation)
            if self.kind == "periodic":
                amp = list(self.amplitude or [])
                if n < 3:  # a point pair: its n position components only
                    amp = amp[:n] + [0.0] * (3 - n)
                return PeriodicPath(amp, self.frequency, self.phase)
        except InvalidInputError as exc:
            raise ScenarioError(f"invalid [target]: {exc}") from None
        return None


class GainsConfig(BaseModel):
    """Absolute feedback gains (1/s): scalars or diagonals."""

    model_config = _STRICT
    kp: Number | Vector = 1.0
    kw: Number | Vector = 1.0

    @model_validator(mode="after")
    def _positive(self) -> GainsConfig:
        for name in ("kp", "kw"):
            _check_gains(name, getattr(self, name), "scalar or one per axis")
        return self


def _check_gains(name: str, v: float | list[float], form: str) -> None:
    """``ValueError`` unless the gain ``v`` (a scalar or a list, as ``form`` says) is > 0."""
    vals = v if isinstance(v, list) else [v]
    if not vals or any(x <= 0 for x in vals):
        raise ValueError(f"{name} must be > 0 ({form}), got {v}")


class RelativeConfig(BaseModel):
    """The relative task: the paper's feedback or a periodic motion."""

    model_config = _STRICT
    kind: Literal["feedback", "periodic"] = "feedback"
    kr: Number | Vector = Field(1.0, description="relative feedback gain (1/s), > 0: a "
                               "scalar or one per component of v_rd (6 for frames)")
    offset: Vector | None = None
    q_rd: Vector | None = None
    feedforward: Flag = Field(True, description="feedback on frames: feed forward frame 1's "
                              "turning, p_rd += omega_1 x R1 offset (docs/math.md#feedforward)")
    amplitude: Vector | None = None
    frequency: Number = Field(0.5, gt=0, description="periodic frequency (Hz), > 0")
    phase: Number = 0.0

    @model_validator(mode="after")
    def _periodic(self) -> RelativeConfig:
        _check_gains("kr", self.kr, "a scalar or one per component")
        if self.kind == "periodic" and self.amplitude is None:
            raise ValueError("a periodic relative task needs 'amplitude' (one per component)")
        object.__setattr__(self, "q_rd", check_quaternion("q_rd", self.q_rd))
        return self


class IntegratorConfig(BaseModel):
    """How to integrate: compiled RK4, adaptive DOP853, or a discrete controller."""

    model_config = _STRICT
    kind: Literal["rk4", "adaptive", "discrete", "discrete-frozen"] = "rk4"
    dt: Number = Field(5e-4, gt=0, description="RK4 step (s), > 0")
    output_dt: Number = Field(1e-3, gt=0, description="sampling of the output (s), > 0")
    rtol: Number = Field(1e-10, gt=0, lt=1, description="relative tolerance, in (0, 1)")
    atol: Number = Field(1e-12, gt=0, description="absolute tolerance, > 0")
    rate_hz: Number = Field(1000.0, gt=0, description="control rate (Hz), > 0")


class Scenario(BaseModel):
    """A complete task-space scenario."""

    model_config = _STRICT
    name: str = "scenario"
    plant: Literal["points", "frames"]
    duration: Number = Field(10.0, gt=0, description="horizon T (s), > 0")
    initial: InitialConfig
    target: TargetConfig
    gains: GainsConfig = GainsConfig()
    law: LawsConfig = LawsConfig()
    relative: RelativeConfig = RelativeConfig()
    integrator: IntegratorConfig = IntegratorConfig()
    exact_rotation: Flag = Field(
        False, description="resolve the rotation channel through the exact CTS map "
        "(docs/math.md#erratum-2): V non-increasing for any relative rotation (frames)")

    @model_validator(mode="after")
    def _dims(self) -> Scenario:
        n = 3 if self.plant == "frames" else len(self.initial.p1)
        if n == 0:
            raise ValueError("initial.p1 must have at least one component")
        checks = {"initial.p1": self.initial.p1, "initial.p2": self.initial.p2,
                  "target.p": self.target.p}
        if self.relative.offset is not None:
            checks["relative.offset"] = self.relative.offset
        if isinstance(self.gains.kp, list):
            checks["gains.kp"] = self.gains.kp
        if isinstance(self.gains.kw, list) and len(self.gains.kw) != 3:
            raise ValueError(f"gains.kw must be a scalar or 3 numbers, got {len(self.gains.kw)}")
        for name, v in checks.items():
            if len(v) != n:
                raise ValueError(f"{name} must have {n} components for plant "
                                 f"'{self.plant}', got {len(v)}")
        m = 6 if self.plant == "frames" else n
        kr = self.relative.kr
        if isinstance(kr, list) and len(kr) not in (1, m):
            raise ValueError(f"relative.kr must be a scalar or {m} numbers for plant "
                             f"'{self.plant}', got {len(kr)}")
        if self.relative.amplitude is not None:
            if len(self.relative.amplitude) != m:
                raise ValueError(f"relative.amplitude must have {m} components, got "
                                 f"{len(self.relative.amplitude)}")
        if self.plant == "points" and self.law.rotation.kind != "symmetric":
            raise ValueError("law.rotation applies to plant 'frames' only")
        tg = self.target
        if self.plant == "points" and (tg.rotation is not None or (
                tg.amplitude is not None and len(tg.amplitude) != n)):
            raise ValueError(f"a moving target of plant 'points' moves its {n} position "
                             f"components only: no rotation, amplitude of {n} numbers")
        return self

    def problem(self) -> TaskSpaceProblem:
        """The :class:`TaskSpaceProblem` this scenario describes."""
        r = self.relative
        rel: RelativeFeedback | PeriodicRelative
        if r.kind == "feedback":
            kr = tuple(r.kr) if isinstance(r.kr, list) else r.kr
            rel = RelativeFeedback(kr, None if r.offset is None else tuple(r.offset),
                                   tuple(r.q_rd) if r.q_rd else (1.0, 0.0, 0.0, 0.0),  # type: ignore[arg-type]
                                   feedforward=r.feedforward)
        else:
            rel = PeriodicRelative(tuple(r.amplitude or ()), r.frequency, r.phase)
        frames = self.plant == "frames"
        return TaskSpaceProblem(
            self.plant, self.initial.p1, self.initial.p2, self.target.p,
            law_p=self.law.translation.build(True), law_w=self.law.rotation.build(False),
            relative=rel, kp=self.gains.kp, kw=self.gains.kw,
            q1=self.initial.q1 if frames else None, q2=self.initial.q2 if frames else None,
            q_d=self.target.q if frames else None, duration=self.duration,
            compensate_p=self.law.translation.compensates,
            compensate_w=self.law.rotation.compensates,
            exact_rotation=self.exact_rotation and frames,
            reference=self.target.reference(3 if frames else len(self.initial.p1)),
            feedforward=self.target.feedforward)

    def integrator_options(self) -> dict[str, float]:
        """Keyword options for :func:`dualarm.sim.simulate`."""
        i = self.integrator
        if i.kind == "rk4":
            return {"dt": i.dt, "output_dt": i.output_dt}
        if i.kind == "adaptive":
            return {"rtol": i.rtol, "atol": i.atol, "output_dt": i.output_dt}
        return {"rate_hz": i.rate_hz}


def parse_scenario(data: Mapping[str, Any]) -> Scenario:
    """Validate a scenario mapping; raise :class:`ScenarioError` with one clear line."""
    return validate(Scenario, data)


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario TOML file."""
    data = read_toml(path, "scenario")
    check_file_kind(data, path, "scenario")
    return parse_scenario(data)
