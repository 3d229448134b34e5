"""Two-arm robot models (MuJoCo), their kinematics and cooperative Jacobians, video rendering."""

from dualarm.robot.kinematics import (
    CooperativeState,
    Kinematics,
    KinState,
    absolute_jacobian,
    compute_state,
    cooperative_state,
    extended_absolute_jacobian,
    relative_jacobian,
    twist_matrices_fast,
)
from dualarm.robot.model import (
    DualArmModel,
    available_models,
    from_file,
    from_mjmodel,
    load_default,
    load_model,
    load_panda_pair,
    load_yumi,
)
from dualarm.robot.render import FrameRenderer, gl_backend, render_video

__all__ = [
    "CooperativeState",
    "DualArmModel",
    "FrameRenderer",
    "KinState",
    "Kinematics",
    "absolute_jacobian",
    "available_models",
    "compute_state",
    "cooperative_state",
    "extended_absolute_jacobian",
    "from_file",
    "from_mjmodel",
    "gl_backend",
    "load_default",
    "load_model",
    "load_panda_pair",
    "load_yumi",
    "relative_jacobian",
    "render_video",
    "twist_matrices_fast",
]
