"""dualarm: cooperative control of dual-arm robots with online-adapted cooperation."""

from dualarm.errors import (
    DualArmError,
    InvalidInputError,
    ModelError,
    RenderError,
    ScenarioError,
    SolverError,
)

__version__ = "0.1.0"

__all__ = [
    "DualArmError",
    "InvalidInputError",
    "ModelError",
    "RenderError",
    "ScenarioError",
    "SolverError",
    "__version__",
]
