"""The robot experiment's nine-panel figure (``robot.png`` / ``robot.svg``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dualarm.rotations import Array
from dualarm.style import ARM_LABELS, ARM_LINESTYLES, FORMATS, JOINT_CMAP, law_style

if TYPE_CHECKING:  # pragma: no cover
    from dualarm.control import Record
    from dualarm.experiments.robot.setup import Setup
    from dualarm.robot.model import DualArmModel

_MAX_POINTS = 1000


def normalised_joints(dm: DualArmModel, q: Array) -> Array:
    """``(q - q_min) / (q_max - q_min)``: 0 at the lower limit, 1 at the upper one."""
    return (np.asarray(q) - dm.q_min) / (dm.q_max - dm.q_min)


def make_figure(setup: Setup, records: Mapping[str, Record], stem: str | Path,
                formats: Sequence[str] = FORMATS) -> list[Path]:
    """Draw :func:`build_figure` and save it as ``stem.png`` and ``stem.svg`` (or ``formats``)."""
    from dualarm import plots

    return plots.save(build_figure(setup, records), stem, formats)


def build_figure(setup: Setup, records: Mapping[str, Record]) -> Any:
    """The nine-panel figure of a run (a matplotlib ``Figure``).

    Panels: absolute position and orientation errors, relative errors (log), ``alpha_p``,
    ``alpha_w``, ``V`` (log), the closest normalised approach to a joint limit per variant,
    and the joints of one run normalised to their limits (arm 1 solid, arm 2 dashed; joint
    ``j`` of both arms in the same colour). Variants are drawn in their
    :func:`dualarm.style.law_style`; the legends sit outside the axes.
    """
    from dualarm import plots  # matplotlib (Agg) on first use only

    plt = plots.plt
    width, height = 16.8, 10.4
    fig, axes = plt.subplots(3, 3, figsize=(width, height))
    ax = axes.ravel()
    panels = (
        ("error_p", "absolute position error ‖e_p‖ (m)", False),
        ("angle", "absolute orientation error angle (rad)", False),
        ("rel_pos", "relative position error, log scale (m)", True),
        ("rel_rot", "relative rotation error, log scale (rad)", True),
        ("alpha_p", "α_p (-)", False),
        ("alpha_w", "α_ω (-)", False),
        ("V", plots.V_LABEL + ", log (SI units)", True),
    )
    sts = {v: law_style(v) for v in records}
    for k, (key, label, log) in enumerate(panels):
        for v, rec in records.items():
            step = max(1, len(rec.t) // _MAX_POINTS)
            y = np.asarray(getattr(rec, key))[::step]
            if log:
                y = np.maximum(y, 1e-12)
            ax[k].plot(rec.t[::step], y, **plots.line_kwargs(sts[v], 1.3))
        plots.style_axes(ax[k], plots.TIME_LABEL, label, log)
    for v, r in records.items():
        step = max(1, len(r.t) // _MAX_POINTS)
        qn_v = normalised_joints(setup.dm, r.q[::step])
        ax[7].plot(r.t[::step], np.minimum(qn_v, 1.0 - qn_v).min(axis=1),
                   **plots.line_kwargs(sts[v], 1.3))
    plots.style_axes(ax[7], plots.TIME_LABEL, "closest joint to a limit, share of range (-)")
    ax[7].set_ylim(bottom=0.0)
    show = "asymmetric" if "asymmetric" in records else next(iter(records))
    _joint_panel(plt, ax[8], setup, records[show], show)
    handles, labels = plots.law_handles(records)
    ncol, rows = plots.legend_rows(len(records), width - 2.0)
    head = 0.55 + 0.3 * rows
    plots.legend_strip(fig, handles, labels, 1 - 0.42 / height, ncol)
    cfg = setup.cfg
    fig.suptitle(f"{cfg.name}: model {setup.dm.name}, {cfg.mode}, {cfg.rate_hz:g} Hz",
                 y=1 - 0.08 / height, va="top")
    fig.subplots_adjust(left=0.75 / width, right=1 - 2.0 / width, bottom=0.55 / height,
                        top=1 - head / height, wspace=0.3, hspace=0.4)
    return fig


def _joint_panel(plt: Any, ax: Any, setup: Setup, rec: Record, name: str) -> None:
    """Joints of ``rec`` over their limits: colour = joint index, dashes = arm.

    The legend (joint colours, then the arms' dash patterns) sits right of the panel.
    """
    from matplotlib.lines import Line2D

    from dualarm import plots

    step = max(1, len(rec.t) // _MAX_POINTS)
    qn = normalised_joints(setup.dm, rec.q[::step])
    n1 = setup.dm.n_arm1
    n_max = max(n1, qn.shape[1] - n1)
    cmap = plt.get_cmap(JOINT_CMAP)
    colors = [cmap(0.9 * j / max(1, n_max - 1)) for j in range(n_max)]
    for j in range(qn.shape[1]):
        arm, idx = (0, j) if j < n1 else (1, j - n1)
        ax.plot(rec.t[::step], qn[:, j], lw=1.0, color=colors[idx], ls=ARM_LINESTYLES[arm])
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_ylim(-0.05, 1.05)
    plots.style_axes(ax, plots.TIME_LABEL, f"joints of {name}, (q − q_min)/range (-)")
    handles = [Line2D([], [], color=c, lw=2.0) for c in colors]
    labels = [f"joint {j + 1}" for j in range(n_max)]
    handles += [Line2D([], [], color="k", lw=1.2, ls=ls) for ls in ARM_LINESTYLES]
    labels += list(ARM_LABELS)
    ax.legend(handles, labels, loc="center left", bbox_to_anchor=(1.03, 0.5), frameon=False,
              fontsize=9, handlelength=2.6, title=f"{name} joints", title_fontsize=9)


__all__ = ["build_figure", "make_figure", "normalised_joints"]
