"""dualarm: cooperative control of dual-arm robots with online-adapted cooperation.

The task-space layer (frames, laws, closed loops, the paper's experiments) is re-exported
here; the robot layer (MuJoCo models, QP differential IK, closed loops, video) lives in
:mod:`dualarm.robot` and its modules.
"""

from importlib import import_module as _import_module
from typing import TYPE_CHECKING as _TYPE_CHECKING
from typing import Any as _Any

from dualarm.errors import (
    DivergenceError,
    DualArmError,
    InvalidInputError,
    ModelError,
    RenderError,
    ScenarioError,
    SolverError,
)

# The rest is imported on first use (PEP 562): `import dualarm` stays cheap, and a command
# that needs neither pydantic nor numba does not pay for them.
_LAZY = {
    "Scenario": "dualarm.config", "load_scenario": "dualarm.config",
    "parse_scenario": "dualarm.config",
    "absolute_frame": "dualarm.frames", "cooperation_matrix": "dualarm.frames",
    "disturbance": "dualarm.frames", "extended_absolute_frame": "dualarm.frames",
    "extended_absolute_twist": "dualarm.frames", "relative_frame": "dualarm.frames",
    "resolve": "dualarm.frames",
    "CooperationLaw": "dualarm.laws", "Symmetric": "dualarm.laws",
    "Constant": "dualarm.laws", "Asymmetric": "dualarm.laws", "Barrier": "dualarm.laws",
    "make_law": "dualarm.laws", "Controller": "dualarm.controller",
    "constant": "dualarm.laws", "law1": "dualarm.laws", "law2": "dualarm.laws",
    "law3": "dualarm.laws", "law4": "dualarm.laws", "symmetric": "dualarm.laws",
    "PairState": "dualarm.relative", "PeriodicRelative": "dualarm.relative",
    "RelativeFeedback": "dualarm.relative",
    "Waypoints": "dualarm.references", "PeriodicPath": "dualarm.references",
    "FunctionReference": "dualarm.references",
    "TaskSpaceProblem": "dualarm.problem", "Trajectory": "dualarm.sim",
    "simulate": "dualarm.sim", "simulate_batch": "dualarm.sim", "RunResult": "dualarm.sim",
}

if _TYPE_CHECKING:  # pragma: no cover
    from dualarm.config import Scenario, load_scenario, parse_scenario
    from dualarm.controller import Controller
    from dualarm.frames import (
        absolute_frame,
        cooperation_matrix,
        disturbance,
        extended_absolute_frame,
        extended_absolute_twist,
        relative_frame,
        resolve,
    )
    from dualarm.laws import (
        Asymmetric,
        Barrier,
        Constant,
        CooperationLaw,
        Symmetric,
        constant,
        law1,
        law2,
        law3,
        law4,
        make_law,
        symmetric,
    )
    from dualarm.problem import TaskSpaceProblem
    from dualarm.references import FunctionReference, PeriodicPath, Waypoints
    from dualarm.relative import PairState, PeriodicRelative, RelativeFeedback
    from dualarm.sim import RunResult, Trajectory, simulate, simulate_batch


def __getattr__(name: str) -> _Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'dualarm' has no attribute {name!r}")
    value = getattr(_import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The public names (``__all__``), loaded or not yet."""
    return sorted(__all__)


try:  # the installed distribution's version, one source of truth (pyproject.toml)
    from importlib.metadata import PackageNotFoundError as _NotFound
    from importlib.metadata import version as _version

    __version__ = _version("dualarm")
except _NotFound:  # pragma: no cover - running from a source tree that is not installed
    __version__ = "0.1.0"

__all__ = [
    "Asymmetric",
    "Barrier",
    "Constant",
    "Controller",
    "CooperationLaw",
    "DivergenceError",
    "DualArmError",
    "FunctionReference",
    "InvalidInputError",
    "ModelError",
    "PairState",
    "PeriodicPath",
    "PeriodicRelative",
    "RelativeFeedback",
    "RenderError",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "SolverError",
    "Symmetric",
    "TaskSpaceProblem",
    "Trajectory",
    "Waypoints",
    "__version__",
    "absolute_frame",
    "constant",
    "cooperation_matrix",
    "disturbance",
    "extended_absolute_frame",
    "extended_absolute_twist",
    "law1",
    "law2",
    "law3",
    "law4",
    "make_law",
    "load_scenario",
    "parse_scenario",
    "relative_frame",
    "resolve",
    "simulate",
    "simulate_batch",
    "symmetric",
]
