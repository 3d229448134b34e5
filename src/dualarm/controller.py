"""The cooperative controller's configuration: one frozen type for task space and robots.

The controller (world frame, twists ``[p_dot; omega]``, quaternions ``(w, x, y, z)``):

* absolute feedback ``v_ad = [Kp e_p; Kw eps_e]`` with ``e_p = p_d - p_a`` and
  ``Q_e = Q_d (x) Q_a^-1`` (``eta_e >= 0``); with ``compensate_p`` / ``compensate_w`` the
  channel's command adds ``-(alpha - 1/2) v_rd`` (the paper's ``trivial`` law: it cancels
  the effect of a constant asymmetric split, giving the CTS result);
* relative task ``v_rd = relative(t, PairState)``;
* one cooperation law per channel (``law_p``: translation, ``law_w``: rotation).

A :class:`dualarm.problem.TaskSpaceProblem` is a controller plus an initial state and a
plant; the robot loops take a controller and a model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dualarm.core.types import FRAMES, GIVEN, SCENARIO
from dualarm.errors import InvalidInputError
from dualarm.laws import CooperationLaw, symmetric
from dualarm.references import Reference
from dualarm.references import table as reference_table
from dualarm.relative import (
    PeriodicRelative,
    RelativeFeedback,
    RelativeTask,
    has_flags,
    plain_floats,
    scaled_norm,
)


def floats(x: Any, name: str, n: int | None = None, positive: bool = False,
           scalar_ok: bool = False) -> tuple[float, ...]:
    """``x`` as a tuple of finite floats (``n`` of them; a scalar is repeated if allowed)."""
    vals = plain_floats(x)
    if vals is None:  # anything else (arrays, numpy scalars, bools, nested lists): numpy
        if has_flags(x):
            raise InvalidInputError(f"{name} must be numbers, got {x!r}")
        try:
            a = np.atleast_1d(np.asarray(x, dtype=np.float64))
        except (TypeError, ValueError):
            raise InvalidInputError(f"{name} must be numbers, got {x!r}") from None
        if a.ndim != 1:
            vals = ()  # refused below
        else:
            vals = tuple(a.tolist())
    if scalar_ok and len(vals) == 1 and n is not None:
        vals = vals * n
    if ((n is not None and len(vals) != n) or not vals or not all(map(math.isfinite, vals))
            or (positive and min(vals) <= 0)):
        want = f"{n} " if n is not None else ""
        kind = "positive" if positive else "finite"
        if scalar_ok and ((n is not None and len(vals) != n) or not vals):
            raise InvalidInputError(f"{name} must be a scalar or {want}{kind} numbers, "
                                    f"got {x!r}")
        raise InvalidInputError(f"{name} must be {want}{kind} numbers, got {x!r}")
    return vals


def unit_quaternion(q: Any, name: str) -> tuple[float, float, float, float]:
    """``q / |q|``; a wrong length, zero or non-finite quaternion is an error."""
    v = floats(q, name)
    if len(v) != 4:
        raise InvalidInputError(f"{name} must be a quaternion of 4 components (w, x, y, z); "
                                f"got {len(v)}: {q!r}")
    v, n = scaled_norm(v)  # (components beyond about 1e154 are scaled first)
    if n < 1e-12:
        raise InvalidInputError(f"{name} must be a finite, non-zero quaternion (w, x, y, z); "
                                f"got {q!r}")
    return (v[0] / n, v[1] / n, v[2] / n, v[3] / n)


@dataclass(frozen=True)
class Controller:
    """Frozen configuration of the cooperative controller (no state).

    Attributes:
        p_d: desired absolute position (m, world frame): 3 numbers, or ``n <= 3`` for a
            point pair.
        q_d: desired absolute orientation, unit quaternion (normalised here).
        law_p: translation cooperation law (``alpha_p``).
        law_w: rotation cooperation law (``alpha_w``).
        kp: absolute position gain ``Kp`` (1/s), scalar or one per component.
        kw: absolute orientation gain ``Kw`` (1/s), scalar or 3 values.
        relative: relative task ``(t, PairState) -> v_rd`` (world-frame ``v2 - v1``).
        compensate_p: the translation command cancels the split (paper ``trivial``).
        compensate_w: the same for rotation.
        exact_rotation: resolve the rotation channel through the exact CTS map
            (``docs/math.md#erratum-2``), so that the absolute frame turns at
            ``(alpha_w - 1/2) w_rd + v_ad`` for any relative motion, not only about a fixed
            axis; ``False`` (default) is the paper's split. Task space only: the robot tick
            resolves the absolute task through the exact Jacobian and always predicts its
            V-safe step with the exact map.
        reference: a moving goal (:mod:`dualarm.references`): the goal is ``(p_d, Q_d)``
            displaced by it, ``p_d + P(t)``, ``Q_m(t) (x) Q_d``; ``None`` (default) keeps it
            fixed.
        feedforward: with a reference, feed its twist forward (``v_ad = v_d + Kp e_p``,
            ``omega_d + Kw eps_e``; ``docs/math.md#tracking``). ``False`` tracks with
            feedback only and lags by about ``v_d / Kp``.

    """

    p_d: tuple[float, ...]
    q_d: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0)
    law_p: CooperationLaw = field(default_factory=symmetric)
    law_w: CooperationLaw = field(default_factory=symmetric)
    kp: float | tuple[float, ...] = 1.0
    kw: float | tuple[float, ...] = 1.0
    relative: RelativeTask = field(default_factory=RelativeFeedback)
    compensate_p: bool = False
    compensate_w: bool = False
    exact_rotation: bool = False
    reference: Reference | None = None
    feedforward: bool = True

    def __post_init__(self) -> None:
        p = floats(self.p_d, "p_d")
        if len(p) > 3:
            raise InvalidInputError(f"p_d must have 1 to 3 numbers, got {self.p_d!r}")
        object.__setattr__(self, "p_d", p)
        object.__setattr__(self, "q_d", unit_quaternion(self.q_d, "q_d"))
        object.__setattr__(self, "kp", floats(self.kp, "kp", len(p), True, True))
        object.__setattr__(self, "kw", floats(self.kw, "kw", 3, True, True))
        for name in ("law_p", "law_w"):
            if not isinstance(getattr(self, name), CooperationLaw):
                raise InvalidInputError(
                    f"{name} must be a cooperation law (symmetric(), constant(a), law1() ... "
                    f"law4()), got {getattr(self, name)!r}")
        if not callable(self.relative):
            raise InvalidInputError("relative must be a callable (t, PairState) -> v_rd")
        object.__setattr__(self, "compensate_p", bool(self.compensate_p))
        object.__setattr__(self, "compensate_w", bool(self.compensate_w))
        object.__setattr__(self, "exact_rotation", bool(self.exact_rotation))
        object.__setattr__(self, "feedforward", bool(self.feedforward))
        if self.reference is not None and not isinstance(self.reference, Reference):
            raise InvalidInputError(
                f"reference must be a dualarm.references reference (Waypoints, PeriodicPath, "
                f"FunctionReference) or None, got {self.reference!r}")

    @property
    def dim(self) -> int:
        """Spatial dimension of ``p_d``."""
        return len(self.p_d)

    @property
    def compiled_relative(self) -> bool:
        """Whether the relative task runs inside the compiled kernels (a shipped task)."""
        return type(self.relative) in (RelativeFeedback, PeriodicRelative)

    @property
    def relative_trajectory(self) -> Reference | None:
        """The relative feedback's pose trajectory, if it has one."""
        if type(self.relative) is RelativeFeedback:
            return self.relative.trajectory
        return None

    @property
    def compiled_references(self) -> bool:
        """Whether the goal and relative pose run inside the compiled kernels."""
        return all(r is None or r.compiled for r in (self.reference, self.relative_trajectory))

    def references(self) -> np.ndarray:
        """The :data:`~dualarm.core.reference.REFERENCE` table :meth:`record` indexes.

        Row 0 fixed, row 1 the goal's reference, row 2 the relative trajectory (fixed
        records where there is none or it is a Python function).
        """
        return reference_table([self.reference, self.relative_trajectory])

    def record(self, frames: bool = True) -> np.void:
        """This controller as a :data:`dualarm.core.types.SCENARIO` record.

        A user callable relative task is stored as ``GIVEN`` (the caller supplies ``v_rd``).
        The record is built once per plant kind and then reused (read-only: the controller is
        frozen).
        """
        cache: dict[bool, np.void] = self.__dict__.setdefault("_records", {})
        if frames not in cache:
            cache[frames] = self._build_record(frames)
        return cache[frames]

    def _build_record(self, frames: bool) -> np.void:
        n = self.dim
        if frames and n != 3:
            raise InvalidInputError(f"a frames plant needs a 3-D p_d, got {self.p_d!r}")
        r = np.zeros((), SCENARIO)
        r["plant"] = FRAMES if frames else 0
        r["dim"] = n
        r["p_d"] = self.p_d + (0.0,) * (3 - n)
        r["q_d"] = self.q_d
        r["kp"] = tuple(self.kp) + (1.0,) * (3 - n)  # type: ignore[arg-type]
        r["kw"] = self.kw
        r["law_p"] = self.law_p.record()
        r["law_w"] = self.law_w.record()
        r["compensate_p"] = self.compensate_p
        r["compensate_w"] = self.compensate_w
        r["exact_rotation"] = self.exact_rotation and frames
        r["kr"] = 1.0
        r["q_rd"] = (1.0, 0.0, 0.0, 0.0)
        rel = self.relative
        if type(rel) in (RelativeFeedback, PeriodicRelative):  # a subclass may override __call__
            rel.fill(r, frames, n)  # type: ignore[attr-defined]
        else:
            r["relative"] = GIVEN
        r["feedforward_goal"] = self.feedforward
        for key, ref, row in (("reference", self.reference, 1),
                              ("relative_reference", self.relative_trajectory, 2)):
            r[key] = 0 if ref is None else row if ref.compiled else -1
        r.setflags(write=False)  # shared by every caller: read-only
        return r[()]  # type: ignore[no-any-return,return-value]
