"""The project's exception hierarchy.

Every error raised for bad user input derives from :class:`DualArmError`, itself a
:class:`ValueError`, so ``except ValueError`` keeps working for callers that do not know
this package. Messages name the bad value and what would be valid.
"""

from __future__ import annotations

from typing import Any


class DualArmError(ValueError):
    """Root of all dualarm errors (a ``ValueError``)."""


class InvalidInputError(DualArmError):
    """An argument has the wrong shape, a non-finite value or is outside its valid range."""


class DivergenceError(InvalidInputError):
    """A closed-loop run diverged (non-finite or unbounded state): the step was too large."""


class ScenarioError(DualArmError):
    """A scenario file or scenario field is invalid (unknown key, bad value, bad law)."""


class ModelError(DualArmError):
    """A robot model is missing, lacks a named site or joint, or cannot be compiled."""


class RenderError(DualArmError):
    """No offscreen OpenGL backend (EGL or OSMesa) is available for video rendering."""


class SolverError(DualArmError):
    """A QP was infeasible or the solver failed; ``problem`` holds the QP for inspection."""

    def __init__(self, message: str, problem: Any = None) -> None:
        super().__init__(message)
        self.problem = problem
