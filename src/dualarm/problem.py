"""A task-space scenario: a :class:`Controller`, an initial :class:`PairState` and a plant.

Plants: ``"points"`` (two holonomic points in ``R^n``, ``n <= 3``, paper ``point_system``)
or ``"frames"`` (two rigid frames moving with their commanded world twists).
"""

from __future__ import annotations

import difflib
import math
from typing import Any, Literal

import numpy as np

from dualarm.controller import Controller, floats, unit_quaternion
from dualarm.core.frames import shortest_branch_rows
from dualarm.core.types import STATE_SIZE
from dualarm.errors import InvalidInputError
from dualarm.laws import CooperationLaw, symmetric
from dualarm.relative import PairState, RelativeFeedback, RelativeTask

PLANTS: tuple[str, ...] = ("points", "frames")
_IDENTITY = (1.0, 0.0, 0.0, 0.0)


class TaskSpaceProblem:
    """A closed-loop task-space scenario (immutable).

    Build it from parts, ``TaskSpaceProblem("frames", controller=Controller(...),
    initial=PairState(p1, q1, p2, q2), duration=10.0)``, or from the flat fields
    (``TaskSpaceProblem("frames", p1, p2, p_d, law_p=..., q1=..., ...)``), which are the
    controller's and the initial state's. Inputs are validated and copied; quaternions are
    normalised.

    Attributes:
        plant: ``"points"`` or ``"frames"``.
        controller: the :class:`~dualarm.controller.Controller`.
        initial: the initial :class:`~dualarm.relative.PairState` (``q1 = q2 = None`` for
            points).
        duration: horizon ``T`` (s).

    """

    __slots__ = ("plant", "controller", "initial", "duration")
    plant: Literal["points", "frames"]
    controller: Controller
    initial: PairState
    duration: float

    def __init__(
        self,
        plant: Literal["points", "frames"],
        p1: Any = None,
        p2: Any = None,
        p_d: Any = None,
        law_p: CooperationLaw | None = None,
        law_w: CooperationLaw | None = None,
        relative: RelativeTask | None = None,
        kp: Any = 1.0,
        kw: Any = 1.0,
        q1: Any = None,
        q2: Any = None,
        q_d: Any = None,
        duration: float = 10.0,
        *,
        controller: Controller | None = None,
        initial: PairState | None = None,
        compensate_p: bool = False,
        compensate_w: bool = False,
        exact_rotation: bool = False,
        reference: Any = None,
        feedforward: bool = True,
    ) -> None:
        if plant not in PLANTS:
            close = difflib.get_close_matches(str(plant), PLANTS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise InvalidInputError(f"plant must be 'points' or 'frames', got {plant!r}{hint}")
        frames = plant == "frames"
        if controller is None:
            if p_d is None:
                raise InvalidInputError("a problem needs p_d (or a controller)")
            controller = Controller(
                p_d=p_d, q_d=_IDENTITY if q_d is None else q_d,
                law_p=symmetric() if law_p is None else law_p,
                law_w=symmetric() if law_w is None else law_w,
                kp=kp, kw=kw, relative=RelativeFeedback() if relative is None else relative,
                compensate_p=compensate_p, compensate_w=compensate_w,
                exact_rotation=exact_rotation, reference=reference, feedforward=feedforward)
        if initial is None:
            if p1 is None or p2 is None:
                raise InvalidInputError("a problem needs p1 and p2 (or an initial PairState)")
            initial = PairState(p1, q1, p2, q2)
        n = controller.dim
        if frames and n != 3:
            raise InvalidInputError(f"p_d must be 3 finite numbers for frames, got {p_d!r}")
        a = np.array(floats(initial.p1, "p1", n))
        b = np.array(floats(initial.p2, "p2", n))
        if frames:
            qa = np.array(unit_quaternion(_IDENTITY if initial.q1 is None else initial.q1, "q1"))
            qb = np.array(unit_quaternion(_IDENTITY if initial.q2 is None else initial.q2, "q2"))
            initial = PairState(a, qa, b, qb)
        else:
            initial = PairState(a, None, b, None)
        if isinstance(duration, bool) or not (isinstance(duration, (int, float))
                                              and math.isfinite(duration) and duration > 0):
            raise InvalidInputError(f"duration must be > 0 s, got {duration!r}")
        object.__setattr__(self, "plant", plant)
        object.__setattr__(self, "controller", controller)
        object.__setattr__(self, "initial", initial)
        object.__setattr__(self, "duration", float(duration))

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("TaskSpaceProblem is immutable; use .replace(...)")

    def __repr__(self) -> str:
        return (f"TaskSpaceProblem(plant={self.plant!r}, controller={self.controller!r}, "
                f"initial={self.initial!r}, duration={self.duration!r})")

    def replace(self, **changes: Any) -> TaskSpaceProblem:
        """A copy with some flat fields (``p1``, ``law_p``, ``duration`` ...) changed."""
        fields = {k: getattr(self, k) for k in (
            "p1", "p2", "p_d", "law_p", "law_w", "relative", "kp", "kw", "q1", "q2", "q_d",
            "duration", "compensate_p", "compensate_w", "exact_rotation", "reference",
            "feedforward")}
        unknown = set(changes) - set(fields)
        if unknown:
            raise InvalidInputError(f"unknown fields {sorted(unknown)}; valid: {sorted(fields)}")
        fields.update(changes)
        return TaskSpaceProblem(self.plant, **fields)

    # -- flat views of the parts ------------------------------------------------------
    @property
    def dim(self) -> int:
        """Spatial dimension ``n`` of the positions."""
        return self.controller.dim

    @property
    def p1(self) -> np.ndarray:
        """Initial position of end effector 1 (m)."""
        return self.initial.p1.copy()

    @property
    def p2(self) -> np.ndarray:
        """Initial position of end effector 2 (m)."""
        return self.initial.p2.copy()

    @property
    def q1(self) -> np.ndarray | None:
        """Initial orientation of end effector 1 (frames)."""
        return None if self.initial.q1 is None else self.initial.q1.copy()

    @property
    def q2(self) -> np.ndarray | None:
        """Initial orientation of end effector 2 (frames)."""
        return None if self.initial.q2 is None else self.initial.q2.copy()

    @property
    def p_d(self) -> np.ndarray:
        """Desired absolute position (m)."""
        return np.array(self.controller.p_d)

    @property
    def q_d(self) -> np.ndarray | None:
        """Desired absolute orientation (frames)."""
        return np.array(self.controller.q_d) if self.plant == "frames" else None

    @property
    def kp(self) -> np.ndarray:
        """Diagonal absolute position gain (1/s)."""
        return np.array(self.controller.kp)

    @property
    def kw(self) -> np.ndarray:
        """Diagonal absolute orientation gain (1/s)."""
        return np.array(self.controller.kw)

    @property
    def law_p(self) -> CooperationLaw:
        """Translation cooperation law."""
        return self.controller.law_p

    @property
    def law_w(self) -> CooperationLaw:
        """Rotation cooperation law."""
        return self.controller.law_w

    @property
    def relative(self) -> RelativeTask:
        """The relative task."""
        return self.controller.relative

    @property
    def compensate_p(self) -> bool:
        """Whether the translation command compensates the split."""
        return self.controller.compensate_p

    @property
    def compensate_w(self) -> bool:
        """Whether the rotation command compensates the split."""
        return self.controller.compensate_w

    @property
    def reference(self) -> Any:
        """The goal's reference trajectory (:mod:`dualarm.references`), or ``None``."""
        return self.controller.reference

    @property
    def feedforward(self) -> bool:
        """Whether the reference's twist is fed forward."""
        return self.controller.feedforward

    @property
    def exact_rotation(self) -> bool:
        """Whether the rotation channel is resolved through the exact CTS map."""
        return self.controller.exact_rotation

    # -- what the kernels read --------------------------------------------------------
    def record(self) -> np.void:
        """The :data:`dualarm.core.types.SCENARIO` record of this problem."""
        return self.controller.record(self.plant == "frames")

    def state_vector(self, p1: Any, q1: Any, p2: Any, q2: Any, z_p: float,
                     z_w: float = 0.5) -> np.ndarray:
        """The closed-loop state ``[p1, q1, p2, q2, z_p, z_w]`` (16) of this plant.

        Points use the first ``n`` position entries and keep identity quaternions.
        """
        x = np.zeros(STATE_SIZE)
        n = self.dim
        x[0:n] = np.asarray(p1, dtype=np.float64)
        x[7:7 + n] = np.asarray(p2, dtype=np.float64)
        x[3] = x[10] = 1.0
        if self.plant == "frames":
            x[3:7] = np.asarray(q1, dtype=np.float64)
            x[10:14] = np.asarray(q2, dtype=np.float64)
        x[14] = z_p
        x[15] = z_w
        return x

    def initial_vector(self) -> np.ndarray:
        """The state ``[p1, q1, p2, q2, z_p, z_w]`` (16) at ``t = 0``.

        The first-tick rule of the carried branch (``docs/math.md#branch``): ``q2`` is
        flipped if ``q1 . q2 < 0``, so that the run starts on the shortest path. (A state
        built with :meth:`state_vector` is taken as given: a sample past pi stays there.)
        """
        i = self.initial
        x = self.state_vector(i.p1, i.q1, i.p2, i.q2, self.controller.law_p.initial_state(),
                              self.controller.law_w.initial_state())
        if self.plant == "frames":
            x = shortest_branch_rows(x[None, :])[0]
        return x

    def pair_state(self, x: np.ndarray) -> PairState:
        """The :class:`PairState` of a state vector (what a relative task receives)."""
        n = self.dim
        if self.plant == "frames":
            return PairState(x[0:3].copy(), x[3:7].copy(), x[7:10].copy(), x[10:14].copy())
        return PairState(x[0:n].copy(), None, x[7:7 + n].copy(), None)
