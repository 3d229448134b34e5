"""dualarm: cooperative control of dual-arm robots with online-adapted cooperation.

The task-space layer (frames, laws, closed loops, the paper's experiments) is re-exported
here; the robot layer (MuJoCo models, QP differential IK, closed loops, video) lives in
:mod:`dualarm.robot` and its modules.
"""

from dualarm.config import Scenario, load_scenario, parse_scenario
from dualarm.errors import (
    DualArmError,
    InvalidInputError,
    ModelError,
    RenderError,
    ScenarioError,
    SolverError,
)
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
    CooperationLaw,
    compensated,
    constant,
    law1,
    law2,
    law3,
    law4,
    symmetric,
)
from dualarm.relative import PairState, PeriodicRelative, RelativeFeedback
from dualarm.sim import TaskSpaceProblem, Trajectory, simulate

__version__ = "0.1.0"

__all__ = [
    "CooperationLaw",
    "DualArmError",
    "InvalidInputError",
    "ModelError",
    "PairState",
    "PeriodicRelative",
    "RelativeFeedback",
    "RenderError",
    "Scenario",
    "ScenarioError",
    "SolverError",
    "TaskSpaceProblem",
    "Trajectory",
    "__version__",
    "absolute_frame",
    "compensated",
    "constant",
    "cooperation_matrix",
    "disturbance",
    "extended_absolute_frame",
    "extended_absolute_twist",
    "law1",
    "law2",
    "law3",
    "law4",
    "load_scenario",
    "parse_scenario",
    "relative_frame",
    "resolve",
    "simulate",
    "symmetric",
]
