"""Cooperation laws: how the cooperation parameter ``alpha`` evolves.

Each law is a frozen configuration object; ``alpha`` itself is **state** that the caller
carries explicitly, in the law's own internal coordinate ``z``:

* fixed, compensated and asymmetric laws use ``z = alpha``;
* barrier laws use ``z = logit(alpha)``, so ``alpha = sigmoid(z)`` is in ``(0, 1)`` for any
  step size. The factor ``alpha (1 - alpha)`` of laws 2 and 4 cancels exactly:
  ``z_dot = gamma s(alpha, c)``.

With the coupling ``c`` (``c = e_p . p_rd`` for translation, ``c = eps_e . omega_rd`` for
rotation) and damping ``d = k + |c|`` (laws 1, 2: ``use_abs=True``) or ``d = k`` (laws 3, 4):

* asymmetric (laws 1, 3): ``alpha_dot = gamma s``, ``s = c - (alpha - 1/2) d``;
  Lyapunov term ``V_asym / gamma = (alpha - 1/2)^2 / (2 gamma)``;
* barrier (laws 2, 4): ``alpha_dot = gamma alpha (1 - alpha) s``; Lyapunov term
  ``V_barrier / gamma = -log(4 alpha (1 - alpha)) / (2 gamma)``.

Along the closed loop with ``p_ad = Kp e_p`` the terms in ``c`` cancel and
``V_dot = -e_p^T Kp e_p - d (alpha - 1/2)^2`` (see :func:`expected_vdot_translation`).

Discrete steps (:meth:`CooperationLaw.step`) hold ``c`` constant over ``dt``: the asymmetric
laws use the exact exponential solution of the then-linear ODE, the barrier laws one
backward-Euler step in ``z`` (monotone and unconditionally stable). Explicit Euler is not
used: it diverges once ``gamma d dt > 2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from dualarm.errors import InvalidInputError
from dualarm.rotations import Array

LawKind = Literal["symmetric", "constant", "compensated", "asymmetric", "barrier"]
LAW_KINDS: tuple[str, ...] = ("symmetric", "constant", "compensated", "asymmetric", "barrier")
_LN2 = math.log(2.0)


def _check_pos(name: str, value: float, allow_zero: bool = False) -> float:
    v = float(value)
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        rng = ">= 0" if allow_zero else "> 0"
        raise InvalidInputError(f"{name} must be a finite number {rng}, got {value!r}")
    return v


def sigmoid(z: ArrayLike) -> Array:
    """Logistic function ``1 / (1 + exp(-z))``, overflow-free."""
    z = np.asarray(z, dtype=np.float64)
    e = np.exp(-np.abs(z))
    return np.where(z >= 0.0, 1.0 / (1.0 + e), e / (1.0 + e))


def logit(alpha: ArrayLike) -> Array:
    """``log(alpha / (1 - alpha))`` for ``alpha`` in ``(0, 1)``."""
    a = np.asarray(alpha, dtype=np.float64)
    return np.log(a) - np.log1p(-a)


@dataclass(frozen=True)
class CooperationLaw:
    """A cooperation law for one channel (translation or rotation).

    Attributes:
        kind: ``symmetric`` (alpha = 1/2), ``constant`` (fixed alpha), ``compensated``
            (fixed alpha, absolute command cancels its effect: paper ``trivial``),
            ``asymmetric`` (laws 1/3) or ``barrier`` (laws 2/4).
        alpha0: initial (or fixed) cooperation parameter; in ``(0, 1)`` for the barrier.
        gamma: adaptation gain ``gamma > 0`` (1/s), adaptive kinds only.
        k: damping ``k >= 0``; ``k = 0`` drops the guarantee ``alpha -> 1/2``.
        use_abs: ``True`` for the translation laws (``d = k + |c|``), ``False`` for the
            rotation laws (``d = k``).

    """

    kind: LawKind = "symmetric"
    alpha0: float = 0.5
    gamma: float = 100.0
    k: float = 0.25
    use_abs: bool = True

    def __post_init__(self) -> None:
        if self.kind not in LAW_KINDS:
            raise InvalidInputError(f"law kind must be one of {LAW_KINDS}, got {self.kind!r}")
        a0 = float(self.alpha0)
        if not math.isfinite(a0):
            raise InvalidInputError(f"alpha0 must be finite, got {self.alpha0!r}")
        if self.kind == "symmetric" and a0 != 0.5:
            raise InvalidInputError(f"the symmetric law has alpha0 = 0.5, got {self.alpha0!r}")
        if self.kind == "barrier" and not 0.0 < a0 < 1.0:
            raise InvalidInputError(
                f"a barrier law needs alpha0 strictly inside (0, 1), got {self.alpha0!r}"
            )
        if self.adaptive:
            _check_pos("gamma", self.gamma)
            _check_pos("k", self.k, allow_zero=True)

    # -- classification ---------------------------------------------------------------
    @property
    def adaptive(self) -> bool:
        """Whether alpha changes over time."""
        return self.kind in ("asymmetric", "barrier")

    @property
    def compensates(self) -> bool:
        """Whether the absolute command adds ``-(alpha - 1/2) v_rd`` (paper ``trivial``)."""
        return self.kind == "compensated"

    # -- coordinates ------------------------------------------------------------------
    def initial_state(self) -> float:
        """Internal coordinate ``z`` at ``t0``."""
        if self.kind == "barrier":
            return float(logit(self.alpha0))
        return float(self.alpha0)

    def alpha(self, z: ArrayLike) -> Array:
        """Cooperation parameter from the internal coordinate."""
        return sigmoid(z) if self.kind == "barrier" else np.asarray(z, dtype=np.float64)

    def damping(self, c: ArrayLike) -> Array:
        """``d = k + |c|`` (translation laws) or ``d = k`` (rotation laws)."""
        c = np.asarray(c, dtype=np.float64)
        return self.k + np.abs(c) if self.use_abs else np.full_like(c, self.k)

    def drive(self, alpha: ArrayLike, c: ArrayLike) -> Array:
        """``s(alpha, c) = c - (alpha - 1/2) d``, the common factor of laws 1-4."""
        return np.asarray(c) - (np.asarray(alpha) - 0.5) * self.damping(c)

    # -- continuous time --------------------------------------------------------------
    def z_rate(self, z: ArrayLike, c: ArrayLike) -> Array:
        """Time derivative of the internal coordinate (1/s)."""
        if not self.adaptive:
            return np.zeros(np.broadcast(np.asarray(z), np.asarray(c)).shape)
        return self.gamma * self.drive(self.alpha(z), c)

    def alpha_rate(self, z: ArrayLike, c: ArrayLike) -> Array:
        """``alpha_dot`` of the paper's law (1/s)."""
        rate = self.z_rate(z, c)
        if self.kind == "barrier":
            a = self.alpha(z)
            return a * (1.0 - a) * rate
        return rate

    def lyapunov(self, z: ArrayLike) -> Array:
        """The law's Lyapunov term, already divided by gamma (0 for fixed laws).

        Barrier: ``-log(4 a (1 - a)) / (2 gamma)`` evaluated from ``z`` with ``logaddexp``
        (accurate where ``alpha`` is within 1e-16 of the boundary).
        """
        z = np.asarray(z, dtype=np.float64)
        if self.kind == "asymmetric":
            return 0.5 * (z - 0.5) ** 2 / self.gamma
        if self.kind == "barrier":
            v = 0.5 * (np.logaddexp(0.0, z) + np.logaddexp(0.0, -z)) - math.log(2.0)
            return v / self.gamma
        return np.zeros_like(z)

    def lyapunov_rate_expected(self, z: ArrayLike, c: ArrayLike) -> Array:
        """The law's part of ``V_dot`` in the proofs: ``-d (alpha - 1/2)^2`` (0 if fixed)."""
        if not self.adaptive:
            return np.zeros(np.broadcast(np.asarray(z), np.asarray(c)).shape)
        return -self.damping(c) * (self.alpha(z) - 0.5) ** 2

    # -- scalar fast paths (pure ``math``, about a microsecond: used by the control tick) --
    def alpha_scalar(self, z: float) -> float:
        """:meth:`alpha` for one float."""
        if self.kind != "barrier":
            return z
        if z >= 0.0:
            return 1.0 / (1.0 + math.exp(-z))
        e = math.exp(z)
        return e / (1.0 + e)

    def lyapunov_scalar(self, z: float) -> float:
        """:meth:`lyapunov` for one float."""
        if self.kind == "asymmetric":
            return 0.5 * (z - 0.5) ** 2 / self.gamma
        if self.kind == "barrier":
            az = abs(z)  # 1/2 (softplus(z) + softplus(-z)) - log 2, overflow-free
            return (0.5 * (az + 2.0 * math.log1p(math.exp(-az))) - _LN2) / self.gamma
        return 0.0

    def step_scalar(self, z: float, c: float, dt: float) -> float:
        """:meth:`step` for floats: the same zero-order-hold formulas in pure ``math``."""
        kind = self.kind
        if kind != "asymmetric" and kind != "barrier":
            return z
        d = self.k + abs(c) if self.use_abs else self.k
        g = self.gamma
        if kind == "asymmetric":
            gd = g * d * dt
            gain = -math.expm1(-gd) / d if gd > 1e-12 else g * dt
            return 0.5 + (z - 0.5) * math.exp(-gd) + c * gain
        h = g * dt
        lo = z + h * (c - 0.5 * d)
        hi = z + h * (c + 0.5 * d)
        y = min(max(z + h * (c - (self.alpha_scalar(z) - 0.5) * d), lo), hi)
        for _ in range(60):
            a = self.alpha_scalar(y)
            gy = y - z - h * (c - (a - 0.5) * d)
            y_new = min(max(y - gy / (1.0 + h * d * a * (1.0 - a)), lo), hi)
            if abs(y_new - y) <= 1e-13 * (1.0 + abs(y)):
                return y_new
            y = y_new
        return y

    # -- discrete time ----------------------------------------------------------------
    def step(self, z: ArrayLike, c: ArrayLike, dt: float) -> Array:
        """Advance ``z`` by ``dt`` seconds holding ``c`` constant (zero-order hold).

        Scalars take :meth:`step_scalar`; arrays the vectorised form of the same formulas.
        """
        if np.ndim(z) == 0 and np.ndim(c) == 0:
            return np.asarray(self.step_scalar(float(z), float(c), float(dt)))  # type: ignore[arg-type]
        z = np.asarray(z, dtype=np.float64)
        c = np.asarray(c, dtype=np.float64)
        if not self.adaptive:
            return np.broadcast_to(z, np.broadcast(z, c).shape).copy()
        d = self.damping(c)
        if self.kind == "asymmetric":
            # exact solution of alpha' = gamma (c - (alpha - 1/2) d) for frozen c
            gd = self.gamma * d * dt
            with np.errstate(divide="ignore", invalid="ignore"):
                decay = np.exp(-gd)
                # (1 - exp(-g d dt)) / d -> g dt as d -> 0
                gain = np.where(gd > 1e-12, -np.expm1(-gd) / np.where(d > 0, d, 1.0),
                                self.gamma * dt)
            return 0.5 + (z - 0.5) * decay + c * gain
        # barrier: backward Euler y = z + dt gamma (c - (sigmoid(y) - 1/2) d), Newton in y
        h = self.gamma * dt
        lo = z + h * (c - 0.5 * d)
        hi = z + h * (c + 0.5 * d)
        y = np.clip(z + h * self.drive(sigmoid(z), c), lo, hi)
        for _ in range(60):
            a = sigmoid(y)
            g = y - z - h * (c - (a - 0.5) * d)
            dg = 1.0 + h * d * a * (1.0 - a)
            y_new = np.clip(y - g / dg, lo, hi)
            if np.all(np.abs(y_new - y) <= 1e-13 * (1.0 + np.abs(y))):
                return y_new
            y = y_new
        return y


def symmetric() -> CooperationLaw:
    """The classic CTS split, alpha = 1/2 fixed."""
    return CooperationLaw("symmetric")


def constant(alpha: float = 1.0) -> CooperationLaw:
    """A fixed split (alpha = 1 or 0: master-slave)."""
    return CooperationLaw("constant", alpha0=alpha)


def compensated(alpha: float) -> CooperationLaw:
    """A fixed split whose absolute command cancels its effect (paper ``trivial``)."""
    return CooperationLaw("compensated", alpha0=alpha)


def law1(gamma: float = 100.0, k: float = 0.25, alpha0: float = 0.5) -> CooperationLaw:
    """Translation, asymmetric: ``a_p' = g (c - (a_p - 1/2)(k + |c|))``."""
    return CooperationLaw("asymmetric", alpha0, gamma, k, use_abs=True)


def law2(gamma: float = 100.0, k: float = 0.25, alpha0: float = 0.5) -> CooperationLaw:
    """Translation, barrier: ``a_p' = g a_p (1 - a_p)(c - (a_p - 1/2)(k + |c|))``."""
    return CooperationLaw("barrier", alpha0, gamma, k, use_abs=True)


def law3(gamma: float = 100.0, k: float = 0.25, alpha0: float = 0.5) -> CooperationLaw:
    """Rotation, asymmetric: ``a_w' = g (c - k (a_w - 1/2))``."""
    return CooperationLaw("asymmetric", alpha0, gamma, k, use_abs=False)


def law4(gamma: float = 100.0, k: float = 0.25, alpha0: float = 0.5) -> CooperationLaw:
    """Rotation, barrier: ``a_w' = g a_w (1 - a_w)(c - k (a_w - 1/2))``."""
    return CooperationLaw("barrier", alpha0, gamma, k, use_abs=False)


def expected_vdot_translation(
    e_p: ArrayLike, kp: ArrayLike, law: CooperationLaw, z: ArrayLike, c: ArrayLike
) -> Array:
    """``V_dot = -e_p^T Kp e_p - d (a_p - 1/2)^2`` (theorem 1, lemma 1); ``kp`` scalar or matrix."""
    e = np.asarray(e_p, dtype=np.float64)
    k = np.asarray(kp, dtype=np.float64)
    ke = k * e if k.ndim == 0 else np.einsum("ij,...j->...i", k, e)
    return -np.sum(e * ke, -1) + law.lyapunov_rate_expected(z, c)


def expected_vdot_rotation(
    eps_e: ArrayLike, kw: ArrayLike, law: CooperationLaw, z: ArrayLike, c: ArrayLike
) -> Array:
    """``V_dot = -eps_e^T Kw eps_e - k (a_w - 1/2)^2`` (theorem 2, lemma 2)."""
    return expected_vdot_translation(eps_e, kw, law, z, c)
