"""Cooperation laws: how the cooperation parameter ``alpha`` of one channel evolves.

One small frozen type per kind; ``alpha`` itself is **state** that the caller carries
explicitly, in the law's own coordinate ``z`` (:meth:`CooperationLaw.initial_state`,
:meth:`~CooperationLaw.step`):

* :class:`Symmetric` (alpha = 1/2) and :class:`Constant` (any fixed alpha; 1 or 0 is
  master-slave): ``z = alpha``, never changes;
* :class:`Asymmetric` (paper laws 1 and 3): ``alpha_dot = gamma s``,
  ``s = c - (alpha - 1/2) d``, ``z = alpha``; Lyapunov term ``(alpha - 1/2)^2 / (2 gamma)``;
* :class:`Barrier` (laws 2 and 4): ``alpha_dot = gamma alpha (1 - alpha) s``, integrated in
  ``z = logit(alpha)`` where it is exactly ``z_dot = gamma s``, so ``alpha = sigmoid(z)`` is in
  ``(0, 1)`` for any step; term ``-log(4 alpha (1 - alpha)) / (2 gamma)``.

With the coupling ``c`` (``e_p . p_rd`` for translation, ``eps_e . omega_rd`` for rotation),
``d = k + |c|`` for the translation laws (``use_abs=True``) and ``d = k`` for the rotation
laws. Along the closed loop with ``v_ad = K e`` the terms in ``c`` cancel and
``V_dot = -e^T K e - d (alpha - 1/2)^2`` (:func:`expected_vdot_translation`).

The paper's "compensated" controller (``trivial``) is not a law: it is a constant law with
the absolute command's compensation switched on (``Controller(compensate_p=True)``).

Every method evaluates the compiled core (:mod:`dualarm.core.laws`); the array methods are
the same functions broadcast as numpy ufuncs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from dualarm.core import laws as _core
from dualarm.errors import InvalidInputError
from dualarm.ufuncs import lazy_ufunc

Array = np.ndarray[Any, np.dtype[np.float64]]

LAW_KINDS: tuple[str, ...] = ("symmetric", "constant", "asymmetric", "barrier")


def _check(name: str, value: Any, allow_zero: bool = False) -> float:
    try:  # a flag (True) or a string ("1") is not taken for a number
        v = math.nan if isinstance(value, (bool, np.bool_, str, bytes)) else float(value)
    except (TypeError, ValueError):
        v = math.nan
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        rng = ">= 0" if allow_zero else "> 0"
        raise InvalidInputError(f"{name} must be a finite number {rng}, got {value!r}")
    return v


# numpy faces of the core functions (built on first use)
@lazy_ufunc(["f8(i8, f8)"])
def _alpha_u(kind, z):  # type: ignore[no-untyped-def]
    return _core.alpha_of(kind, z)


@lazy_ufunc(["f8(i8, f8, f8, b1, f8, f8)"])
def _zrate_u(kind, gamma, k, use_abs, z, c):  # type: ignore[no-untyped-def]
    return _core.z_rate(kind, gamma, k, use_abs, z, c)


@lazy_ufunc(["f8(i8, f8, f8, b1, f8, f8)"])
def _zrate_at_u(kind, gamma, k, use_abs, alpha, c):  # type: ignore[no-untyped-def]
    return _core.z_rate_at(kind, gamma, k, use_abs, alpha, c)


@lazy_ufunc(["f8(i8, f8, f8, b1, f8, f8)"])
def _alpha_rate_u(kind, gamma, k, use_abs, z, c):  # type: ignore[no-untyped-def]
    return _core.alpha_rate(kind, gamma, k, use_abs, z, c)


@lazy_ufunc(["f8(i8, f8, f8)"])
def _lyap_u(kind, gamma, z):  # type: ignore[no-untyped-def]
    return _core.lyapunov(kind, gamma, z)


@lazy_ufunc(["f8(i8, f8, b1, f8, f8)"])
def _vdot_u(kind, k, use_abs, z, c):  # type: ignore[no-untyped-def]
    return _core.lyapunov_rate_expected(kind, k, use_abs, z, c)


@lazy_ufunc(["f8(i8, f8, f8, b1, f8, f8, f8)"])
def _step_u(kind, gamma, k, use_abs, z, c, dt):  # type: ignore[no-untyped-def]
    return _core.step(kind, gamma, k, use_abs, z, c, dt)


@lazy_ufunc(["f8(f8, b1, f8)"])
def _damping_u(k, use_abs, c):  # type: ignore[no-untyped-def]
    return _core.damping(k, use_abs, c)


@lazy_ufunc(["f8(f8)"])
def _sigmoid_u(z):  # type: ignore[no-untyped-def]
    return _core.sigmoid(z)


@lazy_ufunc(["f8(f8)"])
def _logit_u(a):  # type: ignore[no-untyped-def]
    return _core.logit(a)


def sigmoid(z: ArrayLike) -> Array:
    """Logistic function ``1 / (1 + exp(-z))``, overflow-free."""
    return np.asarray(_sigmoid_u(np.asarray(z, dtype=np.float64)), dtype=np.float64)


def logit(alpha: ArrayLike) -> Array:
    """``log(alpha / (1 - alpha))`` for ``alpha`` in ``(0, 1)``."""
    return np.asarray(_logit_u(np.asarray(alpha, dtype=np.float64)), dtype=np.float64)


@dataclass(frozen=True)
class CooperationLaw:
    """Base of the cooperation laws of one channel (translation or rotation).

    Attributes:
        alpha0: initial (or fixed) cooperation parameter.
        gamma: adaptation gain ``gamma > 0`` (1/s); adaptive kinds only.
        k: damping ``k >= 0``; ``k = 0`` drops the guarantee ``alpha -> 1/2``.
        use_abs: ``True`` for the translation laws (``d = k + |c|``), ``False`` for the
            rotation laws (``d = k``).

    """

    alpha0: float = 0.5
    gamma: float = 100.0
    k: float = 0.25
    use_abs: bool = True

    kind: ClassVar[str] = ""
    code: ClassVar[int] = _core.FIXED

    def __post_init__(self) -> None:
        try:
            a0 = float(self.alpha0)
        except (TypeError, ValueError):
            a0 = math.nan
        if not math.isfinite(a0):
            raise InvalidInputError(f"alpha0 must be a finite number, got {self.alpha0!r}")
        object.__setattr__(self, "alpha0", a0)
        if self.adaptive:
            object.__setattr__(self, "gamma", _check("gamma", self.gamma))
            object.__setattr__(self, "k", _check("k", self.k, allow_zero=True))
        object.__setattr__(self, "use_abs", bool(self.use_abs))

    # -- classification ---------------------------------------------------------------
    @property
    def adaptive(self) -> bool:
        """Whether alpha changes over time."""
        return self.code != _core.FIXED

    def record(self) -> np.void:
        """This law as a :data:`dualarm.core.types.LAW` record (what the kernels read)."""
        from dualarm.core.types import LAW

        r = np.zeros((), LAW)
        r["kind"] = self.code
        r["alpha0"] = self.alpha0
        r["gamma"] = self.gamma
        r["k"] = self.k
        r["use_abs"] = self.use_abs
        return r[()]  # type: ignore[no-any-return,return-value]

    # -- coordinates ------------------------------------------------------------------
    def initial_state(self) -> float:
        """Law state ``z`` at ``t0`` (``logit(alpha0)`` for a barrier law)."""
        return float(_core.state_of(self.code, self.alpha0))

    def alpha(self, z: ArrayLike) -> Array:
        """Cooperation parameter from the law state."""
        return np.asarray(_alpha_u(self.code, np.asarray(z, dtype=np.float64)))

    def damping(self, c: ArrayLike) -> Array:
        """``d = k + |c|`` (translation laws) or ``d = k`` (rotation laws)."""
        return np.asarray(_damping_u(self.k, self.use_abs, np.asarray(c, dtype=np.float64)))

    def drive(self, alpha: ArrayLike, c: ArrayLike) -> Array:
        """``s(alpha, c) = c - (alpha - 1/2) d``, the common factor of laws 1-4."""
        return np.asarray(_zrate_at_u(self.code if self.adaptive else _core.ASYMMETRIC, 1.0,
                                      self.k, self.use_abs, np.asarray(alpha, dtype=np.float64),
                                      np.asarray(c, dtype=np.float64)))

    # -- continuous time --------------------------------------------------------------
    def z_rate(self, z: ArrayLike, c: ArrayLike) -> Array:
        """Time derivative of the law state (1/s)."""
        return np.asarray(_zrate_u(self.code, self.gamma, self.k, self.use_abs,
                                   np.asarray(z, dtype=np.float64),
                                   np.asarray(c, dtype=np.float64)))

    def alpha_rate(self, z: ArrayLike, c: ArrayLike) -> Array:
        """``alpha_dot`` of the paper's law (1/s)."""
        return np.asarray(_alpha_rate_u(self.code, self.gamma, self.k, self.use_abs,
                                        np.asarray(z, dtype=np.float64),
                                        np.asarray(c, dtype=np.float64)))

    def lyapunov(self, z: ArrayLike) -> Array:
        """The law's Lyapunov term, already divided by gamma (0 for fixed laws)."""
        return np.asarray(_lyap_u(self.code, self.gamma, np.asarray(z, dtype=np.float64)))

    def lyapunov_rate_expected(self, z: ArrayLike, c: ArrayLike) -> Array:
        """The law's part of ``V_dot`` in the proofs: ``-d (alpha - 1/2)^2`` (0 if fixed)."""
        return np.asarray(_vdot_u(self.code, self.k, self.use_abs,
                                  np.asarray(z, dtype=np.float64),
                                  np.asarray(c, dtype=np.float64)))

    # -- discrete time ----------------------------------------------------------------
    def step(self, z: ArrayLike, c: ArrayLike, dt: float) -> Array:
        """Advance ``z`` by ``dt`` seconds holding ``c`` constant (zero-order hold)."""
        return np.asarray(_step_u(self.code, self.gamma, self.k, self.use_abs,
                                  np.asarray(z, dtype=np.float64),
                                  np.asarray(c, dtype=np.float64), float(dt)))

    # -- scalar paths (one float, no array allocation: the robot tick's per-tick calls) --
    def alpha_scalar(self, z: float) -> float:
        """:meth:`alpha` for one float."""
        return float(_core.alpha_of(self.code, float(z)))

    def lyapunov_scalar(self, z: float) -> float:
        """:meth:`lyapunov` for one float."""
        return float(_core.lyapunov(self.code, self.gamma, float(z)))

    def step_scalar(self, z: float, c: float, dt: float) -> float:
        """:meth:`step` for floats."""
        return float(_core.step(self.code, self.gamma, self.k, self.use_abs, float(z),
                                float(c), float(dt)))


@dataclass(frozen=True)
class Symmetric(CooperationLaw):
    """The classic CTS split, ``alpha = 1/2`` fixed."""

    kind: ClassVar[str] = "symmetric"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.alpha0 != 0.5:
            raise InvalidInputError(f"the symmetric law has alpha0 = 0.5, got {self.alpha0!r}")


@dataclass(frozen=True)
class Constant(CooperationLaw):
    """A fixed split ``alpha = alpha0`` (1 or 0: master-slave)."""

    kind: ClassVar[str] = "constant"


@dataclass(frozen=True)
class Asymmetric(CooperationLaw):
    """Laws 1 (translation, ``use_abs``) and 3 (rotation): ``alpha_dot = gamma s``."""

    kind: ClassVar[str] = "asymmetric"
    code: ClassVar[int] = _core.ASYMMETRIC


@dataclass(frozen=True)
class Barrier(CooperationLaw):
    """Laws 2 and 4: ``alpha_dot = gamma alpha (1 - alpha) s``, ``alpha`` in ``(0, 1)``."""

    kind: ClassVar[str] = "barrier"
    code: ClassVar[int] = _core.BARRIER

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0.0 < self.alpha0 < 1.0:
            raise InvalidInputError(
                f"a barrier law needs alpha0 strictly inside (0, 1), got {self.alpha0!r}")


_TYPES: dict[str, type[CooperationLaw]] = {
    "symmetric": Symmetric, "constant": Constant, "asymmetric": Asymmetric, "barrier": Barrier,
}


def make_law(kind: str, alpha0: float = 0.5, gamma: float = 100.0, k: float = 0.25,
             use_abs: bool = True) -> CooperationLaw:
    """The law of the named kind (``symmetric``, ``constant``, ``asymmetric``, ``barrier``)."""
    cls = _TYPES.get(kind)
    if cls is None:
        import difflib

        near = difflib.get_close_matches(str(kind), LAW_KINDS, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise InvalidInputError(f"law kind must be one of {LAW_KINDS}, got {kind!r}{hint}")
    return cls(alpha0, gamma, k, use_abs)


def symmetric() -> CooperationLaw:
    """The classic CTS split, alpha = 1/2 fixed."""
    return Symmetric()


def constant(alpha: float = 1.0) -> CooperationLaw:
    """A fixed split (alpha = 1 or 0: master-slave)."""
    return Constant(alpha0=alpha)


def law1(gamma: float = 100.0, k: float = 0.25, alpha0: float = 0.5) -> CooperationLaw:
    """Translation, asymmetric: ``a_p' = g (c - (a_p - 1/2)(k + |c|))``."""
    return Asymmetric(alpha0, gamma, k, use_abs=True)


def law2(gamma: float = 100.0, k: float = 0.25, alpha0: float = 0.5) -> CooperationLaw:
    """Translation, barrier: ``a_p' = g a_p (1 - a_p)(c - (a_p - 1/2)(k + |c|))``."""
    return Barrier(alpha0, gamma, k, use_abs=True)


def law3(gamma: float = 100.0, k: float = 0.25, alpha0: float = 0.5) -> CooperationLaw:
    """Rotation, asymmetric: ``a_w' = g (c - k (a_w - 1/2))``."""
    return Asymmetric(alpha0, gamma, k, use_abs=False)


def law4(gamma: float = 100.0, k: float = 0.25, alpha0: float = 0.5) -> CooperationLaw:
    """Rotation, barrier: ``a_w' = g a_w (1 - a_w)(c - k (a_w - 1/2))``."""
    return Barrier(alpha0, gamma, k, use_abs=False)


def expected_vdot_translation(
    e_p: ArrayLike, kp: ArrayLike, law: CooperationLaw, z: ArrayLike, c: ArrayLike
) -> Array:
    """``V_dot = -e_p^T Kp e_p - d (a_p - 1/2)^2`` (theorem 1, lemma 1); ``kp`` scalar or matrix."""
    e = np.asarray(e_p, dtype=np.float64)
    k = np.asarray(kp, dtype=np.float64)
    ke = k * e if k.ndim <= 1 else np.einsum("ij,...j->...i", k, e)
    return -np.sum(e * ke, -1) + law.lyapunov_rate_expected(z, c)


def expected_vdot_rotation(
    eps_e: ArrayLike, kw: ArrayLike, law: CooperationLaw, z: ArrayLike, c: ArrayLike
) -> Array:
    """``V_dot = -eps_e^T Kw eps_e - k (a_w - 1/2)^2`` (theorem 2, lemma 2)."""
    return expected_vdot_translation(eps_e, kw, law, z, c)
