"""The robot experiment: two hands mate two parts while the pair moves to a goal pose.

Four cooperation variants run side by side on a two-arm MuJoCo model through the joint-space
QP of :mod:`dualarm.control`:

* ``symmetric``: CTS, ``alpha_p = alpha_w = 1/2`` fixed;
* ``constant``: master-slave, ``alpha_p = alpha_w = 1`` fixed (arm 1 leads, arm 2 performs
  the whole relative motion);
* ``asymmetric``: paper laws 1 (translation) and 3 (rotation);
* ``barrier``: paper laws 2 and 4.

The tasks (relative mating, absolute goal) are described in
:mod:`~dualarm.experiments.robot.setup`.

**Why the cooperation law matters here.** The absolute frame moves with
``v_a = (Lambda - I/2) v_r + v_ad`` (``vr_disturbance``); the adaptive laws grow
``|alpha - 1/2|`` in proportion to the couplings ``c_p = e_p . v_rd[:3]`` and
``c_w = eps_e . v_rd[3:]``. The default scenario makes both large and negative: the hands
close a 0.27 m gap along ``y`` and untwist 0.6 rad about ``z`` while the goal lies 0.15 m
along ``-y`` and 0.3 rad about ``+z``. The adaptive laws then let arm 1 perform most of the
relative motion, which carries the absolute frame toward the goal; master-slave
(``alpha = 1``) makes arm 2 do it, which carries the absolute frame away from the goal.

Modules, one job each:

* :mod:`~dualarm.experiments.robot.schema`: the configuration (pydantic models, TOML,
  built-in experiments);
* :mod:`~dualarm.experiments.robot.setup`: the model, start, goal and mating task;
* :mod:`~dualarm.experiments.robot.runs`: the runs, their config hash and cache, and
  :func:`run_experiment` (outputs and caching are described there);
* :mod:`~dualarm.experiments.robot.metrics`: metrics and the comparison table;
* :mod:`~dualarm.experiments.robot.figure`: the figure;
* the video is drawn by :mod:`dualarm.render.video` (its frames:
  :mod:`~dualarm.render.grid_video`).

Every public name of those modules is available here, imported on first use (PEP 562), so
reading an experiment file does not load the robot control loop.
"""

from importlib import import_module
from typing import TYPE_CHECKING, Any

_SCHEMA = ("VARIANTS", "ComplianceSpec", "GainsSpec", "GoalSpec", "IKSpec", "LawSpec",
           "MatingSpec", "ModelSpec", "PartsSpec", "PhysicsSpec", "RobotExperiment",
           "StartSpec", "VariantName", "Vector",
           "builtin_experiment", "far_goal_experiment", "load_experiment", "parse_experiment")
_SETUP = ("Setup", "build", "load_experiment_model", "part_scene", "start_configuration")
_RUNS = ("ExperimentResult", "config_hash", "held_metrics", "load_run", "model_digest",
         "qp_comparison",
         "run_experiment",
         "run_variant", "save_run")
_METRICS = ("TABLE_HEADER", "TABLE_UNITS", "comparison", "limit_activity", "table_rows",
            "variant_metrics")
_FIGURE = ("build_figure", "make_figure", "normalised_joints")
_PARTS = ("BOX_HEADER", "INSERTED_TOL", "PEG_HEADER", "build_parts_figure",
          "make_parts_figure", "parts_metrics", "parts_rows")
_LAZY = {
    name: f"{__name__}.{module}"
    for module, names in (("schema", _SCHEMA), ("setup", _SETUP), ("runs", _RUNS),
                          ("metrics", _METRICS), ("figure", _FIGURE),
                          ("held", _PARTS))
    for name in names
}

if TYPE_CHECKING:  # pragma: no cover
    from dualarm.experiments.robot.figure import build_figure, make_figure, normalised_joints
    from dualarm.experiments.robot.held import (
        BOX_HEADER,
        INSERTED_TOL,
        PEG_HEADER,
        build_parts_figure,
        make_parts_figure,
        parts_metrics,
        parts_rows,
    )
    from dualarm.experiments.robot.metrics import (
        TABLE_HEADER,
        TABLE_UNITS,
        comparison,
        limit_activity,
        table_rows,
        variant_metrics,
    )
    from dualarm.experiments.robot.runs import (
        ExperimentResult,
        config_hash,
        held_metrics,
        load_run,
        model_digest,
        qp_comparison,
        run_experiment,
        run_variant,
        save_run,
    )
    from dualarm.experiments.robot.schema import (
        VARIANTS,
        ComplianceSpec,
        GainsSpec,
        GoalSpec,
        IKSpec,
        LawSpec,
        MatingSpec,
        ModelSpec,
        PartsSpec,
        PhysicsSpec,
        RobotExperiment,
        StartSpec,
        VariantName,
        Vector,
        builtin_experiment,
        far_goal_experiment,
        load_experiment,
        parse_experiment,
    )
    from dualarm.experiments.robot.setup import (
        Setup,
        build,
        load_experiment_model,
        part_scene,
        start_configuration,
    )


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "BOX_HEADER", "INSERTED_TOL", "PEG_HEADER", "ComplianceSpec", "PartsSpec", "PhysicsSpec",
    "build_parts_figure", "held_metrics", "make_parts_figure", "part_scene", "parts_metrics",
    "parts_rows",
    "TABLE_HEADER", "TABLE_UNITS", "VARIANTS", "ExperimentResult", "GainsSpec", "GoalSpec",
    "build_figure",
    "IKSpec", "LawSpec", "MatingSpec", "ModelSpec", "RobotExperiment", "Setup", "StartSpec",
    "VariantName", "Vector", "build", "builtin_experiment", "comparison", "config_hash",
    "far_goal_experiment", "limit_activity", "load_experiment", "load_experiment_model",
    "load_run", "make_figure", "model_digest", "normalised_joints", "parse_experiment",
    "qp_comparison", "run_experiment", "run_variant",
    "save_run",
    "start_configuration",
    "table_rows", "variant_metrics",
]
