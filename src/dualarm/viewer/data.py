"""A finished robot run read back from its output folder, for the viewer.

``dualarm robot --out DIR`` leaves ``DIR/metrics.json`` (with the whole experiment under
``"config"``) and one ``DIR/<variant>.npz`` per variant (a :class:`~dualarm.control.Record`).
:func:`load_run_dir` reads exactly those files and nothing else: variant names must be the
package's own (:data:`~dualarm.experiments.robot.schema.VARIANTS`), so a doctored
``metrics.json`` cannot name a file outside ``DIR``, and an npz that resolves (through a link)
outside ``DIR`` is refused. The model is rebuilt from the saved configuration.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dualarm.errors import DualArmError

if TYPE_CHECKING:  # pragma: no cover
    from dualarm.control.record import Record
    from dualarm.experiments.robot.schema import RobotExperiment
    from dualarm.robot.model import DualArmModel


class RunDataError(DualArmError):
    """An output folder holds no finished, readable robot run (missing or damaged files)."""


class ViewerDependencyError(DualArmError):
    """The viewer's optional dependency (viser, the ``view`` extra) is not installed."""


@dataclass(frozen=True)
class RunData:
    """What the viewer shows of one run.

    Attributes:
        directory: the run's folder (resolved).
        metrics: the content of ``metrics.json``.
        cfg: the experiment (:class:`~dualarm.experiments.robot.schema.RobotExperiment`).
        dm: the two-arm model (:class:`~dualarm.robot.model.DualArmModel`).
        records: one :class:`~dualarm.control.Record` per variant, in run order.
        goal: ``(p_d, Q_d)`` of the absolute task (m, ``(w, x, y, z)``, world frame).

    """

    directory: Path
    metrics: dict[str, Any]
    cfg: RobotExperiment
    dm: DualArmModel
    records: dict[str, Record]
    goal: tuple[np.ndarray, np.ndarray]

    @property
    def variants(self) -> list[str]:
        """Variant names, in the order they were run."""
        return list(self.records)


def _hint(d: Path) -> str:
    return f"run `dualarm robot --out {d}` first"


def _read_metrics(d: Path) -> dict[str, Any]:
    path = d / "metrics.json"
    if not path.is_file():
        raise RunDataError(f"no finished robot run in {str(d)!r}: metrics.json is missing; "
                           f"{_hint(d)}")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunDataError(f"{str(path)!r} is damaged ({exc}); {_hint(d)}") from None
    if not isinstance(data, dict) or not isinstance(data.get("config"), dict) \
            or not isinstance(data.get("variants"), dict) or not data["variants"]:
        raise RunDataError(f"{str(path)!r} is not the metrics of a `dualarm robot` run (it "
                           f"needs 'config' and 'variants'); {_hint(d)}")
    return data


def _goal(metrics: dict[str, Any], path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        p = np.asarray(metrics["goal"]["p_d"], dtype=np.float64)
        q = np.asarray(metrics["goal"]["q_d"], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise RunDataError(f"{str(path)!r} has no valid 'goal' (p_d, q_d)") from None
    if p.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(p))
                                                 and np.all(np.isfinite(q))):
        raise RunDataError(f"{str(path)!r}: goal p_d must be 3 and q_d 4 finite numbers")
    return p, q / np.linalg.norm(q)


def load_run_dir(directory: str | Path) -> RunData:
    """Read the run in ``directory`` (``metrics.json`` and its variants' npz files).

    Raises:
        RunDataError: the folder does not exist, has no ``metrics.json``, or a file is
            damaged, names an unknown variant, or does not fit the model.
        DualArmError: the saved configuration's model cannot be loaded (e.g. its optional
            package is not installed): :class:`~dualarm.errors.ModelError`.

    """
    from dualarm.experiments.robot.runs import load_run
    from dualarm.experiments.robot.schema import VARIANTS, parse_experiment
    from dualarm.experiments.robot.setup import load_experiment_model

    d = Path(directory)
    if not d.is_dir():
        what = "does not exist" if not d.exists() else "is not a directory"
        raise RunDataError(f"run folder {str(d)!r} {what}; give the --out folder of a "
                           "finished `dualarm robot` run")
    d = d.resolve()
    metrics = _read_metrics(d)
    try:
        cfg = parse_experiment(metrics["config"])
    except DualArmError as exc:
        raise RunDataError(f"the configuration saved in {str(d / 'metrics.json')!r} is not "
                           f"valid any more ({exc}); {_hint(d)} again") from None
    goal = _goal(metrics, d / "metrics.json")
    if cfg.parts is not None:  # the scene's model: the parts are bodies of it
        from dualarm.experiments.robot.setup import build

        dm = build(cfg).dm
    else:
        dm = load_experiment_model(cfg.model)
    records: dict[str, Record] = {}
    for name in metrics["variants"]:
        if name not in VARIANTS:
            raise RunDataError(f"metrics.json names an unknown variant {name!r}; valid: "
                               f"{', '.join(VARIANTS)}")
        path = d / f"{name}.npz"
        if path.exists() and not path.resolve().is_relative_to(d):
            raise RunDataError(f"{str(path)!r} points outside the run folder; refusing it")
        stored = load_run(path) if path.is_file() else None
        if stored is None:
            raise RunDataError(f"{str(path)!r} is missing or damaged; {_hint(d)} again")
        rec = stored[0]
        q = np.asarray(rec.q)
        if q.ndim != 2 or q.shape[0] < 1 or q.shape[1] != dm.n_joints or \
                not np.all(np.isfinite(q)):
            raise RunDataError(f"{str(path)!r} does not fit model {dm.name!r}: q has shape "
                               f"{q.shape}, expected (ticks >= 1, {dm.n_joints}), finite")
        records[name] = rec
    return RunData(d, metrics, cfg, dm, records, goal)


__all__ = ["RunData", "RunDataError", "ViewerDependencyError", "load_run_dir"]
