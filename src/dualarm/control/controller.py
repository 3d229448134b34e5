"""The cooperative controller on a robot: the task-space controller plus its joint-space QP.

:class:`Controller` adds to :class:`dualarm.controller.Controller` what the joint-velocity QP
needs: its weights and options (:class:`~dualarm.control.config.IKConfig`), and optionally the
user's own task levels and limits and a robot-only way of choosing alpha
(:mod:`dualarm.control.alpha`). :func:`task_levels` and :func:`limit_list` turn it into what
the :class:`~dualarm.control.qp.Assembler` takes.

Defaults (from ``IKConfig``): weighted QP ``[[RelativeTask(w_r), AbsoluteTask(w_a),
PostureTask(k_q, w_q), NullSpacePostureTask(k_q, null_posture_weight)]]`` (each posture
task only if its weight is > 0; by default the null-space one, weight 1e-4), or with
``hierarchical=True`` the levels ``[[RelativeTask],
[AbsoluteTask], [PostureTask]]`` (the posture level only if ``w_q > 0``); limits: joint
position (gain ``g``) and velocity, acceleration if ``acceleration_limit`` is set, and
collision avoidance on the model's default geom pairs if ``collision`` is on.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from dualarm.control.alpha import ManipulabilityRatio, QPAlpha
from dualarm.control.config import IKConfig
from dualarm.control.limits import (
    CollisionLimit,
    JointAccelerationLimit,
    JointPositionLimit,
    JointVelocityLimit,
    Limit,
)
from dualarm.control.tasks import (
    AbsoluteTask,
    NullSpacePostureTask,
    PostureTask,
    RelativeTask,
    Task,
)
from dualarm.controller import Controller as TaskController
from dualarm.errors import InvalidInputError

Levels = tuple[tuple[Task, ...], ...]


def _as_levels(tasks: Any) -> Levels:
    if isinstance(tasks, Task):
        return ((tasks,),)
    try:
        items = list(tasks)
    except TypeError:
        raise InvalidInputError(
            f"tasks must be a list of Task or a list of levels (lists of Task), got {tasks!r}"
        ) from None
    if all(isinstance(t, Task) for t in items):
        return (tuple(items),)
    levels = []
    for lvl in items:
        lv = (lvl,) if isinstance(lvl, Task) else tuple(lvl)
        for t in lv:
            if not isinstance(t, Task):
                raise InvalidInputError(
                    f"every task must be a dualarm.control.tasks.Task, got {t!r}")
        levels.append(lv)
    if not levels:
        raise InvalidInputError("tasks must not be empty")
    return tuple(levels)


@dataclass(frozen=True)
class Controller(TaskController):
    """The cooperative controller on a robot (see the module docstring).

    All the attributes of the task-space controller (``p_d`` must be 3-D), and:

    Attributes:
        ik: QP weights, solver and limit options.
        tasks: the task levels (highest priority first), or one list of tasks; ``None``
            for the defaults from ``ik``. Include a :class:`RelativeTask` and an
            :class:`AbsoluteTask` to run the cooperative method.
        limits: the limits; ``None`` for the defaults from ``ik``.
        cooperation: :class:`QPAlpha` or :class:`ManipulabilityRatio` to choose alpha on the
            robot (the laws must then be fixed ones); ``None`` for the laws.
    """

    ik: IKConfig = field(default_factory=IKConfig)
    tasks: Any = None
    limits: Sequence[Limit] | None = None
    cooperation: QPAlpha | ManipulabilityRatio | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.dim != 3:
            raise InvalidInputError(
                f"a robot controller needs a 3-D p_d (m, world frame), got {self.p_d!r}")
        if not isinstance(self.ik, IKConfig):
            raise InvalidInputError(f"ik must be an IKConfig, got {self.ik!r}")
        if self.tasks is not None:
            object.__setattr__(self, "tasks", _as_levels(self.tasks))
        if self.limits is not None:
            lims = tuple(self.limits)
            for lim in lims:
                if not isinstance(lim, Limit):
                    raise InvalidInputError(
                        f"every limit must be a dualarm.control.limits.Limit, got {lim!r}")
            object.__setattr__(self, "limits", lims)
        if self.cooperation is not None:
            if not isinstance(self.cooperation, (QPAlpha, ManipulabilityRatio)):
                raise InvalidInputError(
                    "cooperation must be QPAlpha(), ManipulabilityRatio() or None, got "
                    f"{self.cooperation!r}")
            if self.law_p.adaptive or self.law_w.adaptive:
                raise InvalidInputError(
                    f"cooperation={self.cooperation.name!r} chooses alpha itself: use fixed "
                    "laws (e.g. dualarm.laws.symmetric()), not adaptive ones")
            if self.compensate_p or self.compensate_w:
                raise InvalidInputError(
                    f"cooperation={self.cooperation.name!r} cannot be combined with "
                    "compensate_p/compensate_w (the compensation would use the previous "
                    "tick's alpha); set both to False")


def task_levels(controller: TaskController) -> Levels:
    """The controller's task levels (its own, or the defaults from its ``ik``)."""
    tasks = getattr(controller, "tasks", None)
    if tasks is not None:
        return tasks  # type: ignore[no-any-return]
    ik = getattr(controller, "ik", None) or IKConfig()
    rel = RelativeTask(weight=ik.relative_weight if ik.relative_weight > 0 else 1e3,
                       hard=ik.hard_relative and not ik.hierarchical)
    ab = AbsoluteTask(weight=ik.absolute_weight)
    post = (PostureTask(gain=ik.posture_gain, weight=ik.posture_weight)
            if ik.posture_weight > 0 else None)
    if ik.hierarchical:
        levels: list[tuple[Task, ...]] = [(RelativeTask(),), (AbsoluteTask(),)]
        if post is not None:
            levels.append((post,))
        return tuple(levels)
    extra: tuple[Task, ...] = (post,) if post is not None else ()
    if ik.null_posture_weight > 0:
        extra += (NullSpacePostureTask(gain=ik.posture_gain, weight=ik.null_posture_weight),)
    return ((rel, ab) + extra,)


def limit_list(controller: TaskController, joint_limits: Any = None) -> tuple[Limit, ...]:
    """The controller's limits (its own, or the defaults from its ``ik``).

    ``joint_limits`` (a :class:`~dualarm.control.config.JointLimits`) replaces the model's
    position and velocity limits in the defaults.
    """
    lims = getattr(controller, "limits", None)
    if lims is not None:
        return lims  # type: ignore[no-any-return]
    ik = getattr(controller, "ik", None) or IKConfig()
    if joint_limits is None:
        out: list[Limit] = [JointPositionLimit(gain=ik.limit_gain), JointVelocityLimit()]
    else:
        out = [JointPositionLimit(gain=ik.limit_gain, q_min=tuple(joint_limits.q_min),
                                  q_max=tuple(joint_limits.q_max)),
               JointVelocityLimit(v_max=tuple(joint_limits.v_max))]
    if ik.acceleration_limit is not None:
        out.append(JointAccelerationLimit(a_max=ik.acceleration_limit))
    if ik.collision:
        out.append(CollisionLimit(margin=ik.collision_margin,
                                  detection=ik.collision_detection, gain=ik.collision_gain))
    return tuple(out)
