"""The robot experiment's nine-panel figure (``robot.png`` / ``robot.svg``)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dualarm.rotations import Array

if TYPE_CHECKING:  # pragma: no cover
    from dualarm.experiments.robot.setup import Setup
    from dualarm.robot.loop import Record
    from dualarm.robot.model import DualArmModel

_MAX_POINTS = 1000
_COLORS = {"symmetric": "tab:blue", "constant": "tab:gray", "asymmetric": "tab:red",
           "barrier": "tab:green", "qp": "tab:purple", "manipulability": "tab:brown"}


def normalised_joints(dm: DualArmModel, q: Array) -> Array:
    """``(q - q_min) / (q_max - q_min)``: 0 at the lower limit, 1 at the upper one."""
    return (np.asarray(q) - dm.q_min) / (dm.q_max - dm.q_min)


def make_figure(setup: Setup, records: Mapping[str, Record], stem: str | Path) -> list[Path]:
    """Draw the nine-panel figure of a run and save it as ``stem.png`` and ``stem.svg``.

    Panels: absolute position and orientation errors, relative errors, ``alpha_p``,
    ``alpha_w``, ``V`` (log), the joints of one run normalised to their limits and the
    closest normalised approach to a limit per variant. Saved as ``stem.png`` and ``.svg``.
    """
    from dualarm import plots  # matplotlib (Agg) on first use only

    plt = plots.plt
    fig, axes = plt.subplots(3, 3, figsize=(15.0, 9.6))
    ax = axes.ravel()
    panels = (
        ("error_p", "absolute position error |e_p| (m)", False),
        ("angle", "absolute orientation error angle (rad)", False),
        ("rel_pos", "relative position error (m)", True),
        ("rel_rot", "relative rotation error (rad)", True),
        ("alpha_p", "α_p (-)", False),
        ("alpha_w", "α_ω (-)", False),
        ("V", "Lyapunov function V (-)", True),
    )
    for k, (key, label, log) in enumerate(panels):
        for v, rec in records.items():
            step = max(1, len(rec.t) // _MAX_POINTS)
            y = np.asarray(getattr(rec, key))[::step]
            if log:
                y = np.maximum(y, 1e-12)
            ax[k].plot(rec.t[::step], y, lw=1.3, label=v, color=_COLORS.get(v))
        ax[k].set_ylabel(label)
        if log:
            ax[k].set_yscale("log")
    show = "asymmetric" if "asymmetric" in records else next(iter(records))
    rec = records[show]
    step = max(1, len(rec.t) // _MAX_POINTS)
    qn = normalised_joints(setup.dm, rec.q[::step])
    names = [n for arm in setup.dm.joint_names for n in arm]
    cmap = plt.get_cmap("tab20")
    for j in range(qn.shape[1]):
        ax[7].plot(rec.t[::step], qn[:, j], lw=1.0, color=cmap(j % 20),
                   ls="-" if j < setup.dm.n_arm1 else "--", label=names[j])
    ax[7].axhline(0.0, color="k", lw=0.8)
    ax[7].axhline(1.0, color="k", lw=0.8)
    ax[7].set_ylim(-0.05, 1.05)
    ax[7].set_ylabel(f"joints / limits, {show} (-)")
    for v, r in records.items():
        qn_v = normalised_joints(setup.dm, r.q[::step])
        ax[8].plot(r.t[::step], np.minimum(qn_v, 1.0 - qn_v).min(axis=1), lw=1.3,
                   label=v, color=_COLORS.get(v))
    ax[8].set_ylim(bottom=0.0)
    ax[8].set_ylabel("closest joint to a limit (fraction of range)")
    for a in ax:
        a.set_xlabel("time (s)")
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    ax[7].legend(fontsize=5, ncol=2, loc="upper right")
    cfg = setup.cfg
    fig.suptitle(f"{cfg.name}: model {setup.dm.name}, {cfg.mode}, {cfg.rate_hz:g} Hz "
                 f"(solid: arm 1, dashed: arm 2)")
    fig.subplots_adjust(left=0.06, right=0.985, bottom=0.06, top=0.93, wspace=0.28,
                        hspace=0.38)
    return plots.save(fig, stem)


__all__ = ["make_figure", "normalised_joints"]
