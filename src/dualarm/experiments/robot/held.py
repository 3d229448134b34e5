"""Metrics of a run with held parts: insertion, forces, squeeze, grasp, the part's pose.

Units: N, N m, m, rad, s. ``parts_metrics`` reads a :class:`~dualarm.control.Record` of
:func:`dualarm.control.run_dynamic` with a scene (its held-parts columns) and returns a
JSON-ready mapping; :data:`PEG_HEADER` / :data:`BOX_HEADER` and :func:`parts_rows` make the
table the CLI prints under the robot table.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dualarm.control.record import Record
from dualarm.robot.parts import HeldParts, PegInHole
from dualarm.rotations import quat_conj, quat_mul, quat_rotate
from dualarm.style import FORMATS, law_style

if TYPE_CHECKING:  # pragma: no cover
    from dualarm.experiments.robot.setup import Setup

INSERTED_TOL = 1e-3
"""A peg within this of the hole's full depth (m) counts as inserted."""
REST_WINDOW = 0.2
"""The last seconds of a run over which the weight check averages (the part at rest)."""


def _angle(q: np.ndarray) -> np.ndarray:
    return 2.0 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(q[..., 0]))


def _desired_part_pose(rec: Record, start: Mapping[str, Any], p_d: np.ndarray,
                       q_d: np.ndarray, part0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The part's desired pose per tick.

    The goal composed with the part's start offset from the absolute frame (the part rides
    with the absolute frame).
    """
    pa0, qa0 = np.asarray(start["p_a"]), np.asarray(start["q_a"])
    rel_p = quat_rotate(quat_conj(qa0), part0[:3] - pa0)
    rel_q = quat_mul(quat_conj(qa0), part0[3:])
    n = rec.t.shape[0]
    gp = rec.p_d if rec.p_d is not None else np.tile(p_d, (n, 1))
    gq = rec.q_d if rec.q_d is not None else np.tile(q_d, (n, 1))
    want_p = gp + np.array([quat_rotate(q, rel_p) for q in gq])
    want_q = np.array([quat_mul(q, rel_q) for q in gq])
    return want_p, want_q


def parts_metrics(rec: Record, held: HeldParts, start: Mapping[str, Any], p_d: np.ndarray,
                  q_d: np.ndarray, part0: np.ndarray, mass: float, gravity: float,
                  settle: float = 0.5, bound: float | None = None) -> dict[str, Any]:
    """The held-parts metrics of one run (see the module's docstring).

    ``part0``: the (first) part's start pose; ``mass``: the part held by both hands (kg);
    ``gravity``: ``|g|`` (m/s^2); ``settle``: when the carry starts (s; the squeeze over the
    carry is taken from there); ``bound``: the compliant task's squeeze bound (N), if any.
    """
    assert rec.wrench is not None and rec.contact is not None and rec.grasp_error is not None
    assert rec.part_pose is not None and rec.internal is not None and rec.insertion is not None
    t = rec.t
    w = rec.wrench
    fmax = np.linalg.norm(w[:, :, :3], axis=2).max(axis=0)
    tmax = np.linalg.norm(w[:, :, 3:], axis=2).max(axis=0)
    out: dict[str, Any] = {
        "scene": held.kind,
        "event": rec.event,
        "wrist_force_max": [float(v) for v in fmax],
        "wrist_torque_max": [float(v) for v in tmax],
        "grasp_error_max": float(rec.grasp_error[:, :, 0].max()),
        "grasp_rotation_max": float(rec.grasp_error[:, :, 1].max()),
        "penetration_max": float(rec.contact[:, 2].max()),
        "contact_force_max": float(rec.contact[:, 0].max()),
        "world_contact_force_max": float(rec.contact[:, 1].max()),
        "absolute_error_final": float(rec.error_p[-1]),
    }
    scene = held.scene
    if isinstance(scene, PegInHole):
        depth = rec.insertion[:, 0]
        full = ((depth >= scene.depth - INSERTED_TOL)
                & (rec.insertion[:, 1] <= scene.half_width + INSERTED_TOL))
        out.update({
            "inserted": bool(full[-1]) and rec.event is None,
            "time_to_full_depth": float(t[int(np.argmax(full))]) if full.any() else None,
            "depth_final": float(depth[-1]),
            "lateral_final": float(rec.insertion[-1, 1]),
            "jammed": rec.event is not None and rec.event.startswith("jammed"),
        })
        return out
    sq = rec.internal[:, 6]
    carry = t >= settle
    want_p, want_q = _desired_part_pose(rec, start, p_d, q_d, part0)
    pe = np.linalg.norm(rec.part_pose[:, 0, :3] - want_p, axis=1)
    dq = np.array([quat_mul(quat_conj(a), b) for a, b in zip(want_q, rec.part_pose[:, 0, 3:],
                                                             strict=True)])
    re = _angle(dq)
    rest = t >= t[-1] - REST_WINDOW
    fz = w[rest, :, 2].sum(axis=1).mean()
    out.update({
        "squeeze_max": float(np.abs(sq).max()),
        "squeeze_carry_max": float(np.abs(sq[carry]).max()) if carry.any() else None,
        "squeeze_carry_rms": float(np.sqrt(np.mean(sq[carry] ** 2))) if carry.any() else None,
        "internal_force_max": float(np.linalg.norm(rec.internal[:, :3], axis=1).max()),
        "internal_torque_max": float(np.linalg.norm(rec.internal[:, 3:6], axis=1).max()),
        "settle": settle,
        "bound": bound,
        "within_bound": (None if bound is None or not carry.any()
                         else bool(np.abs(sq[carry]).max() <= bound)),
        "box_position_error_max": float(pe.max()),
        "box_position_error_rms": float(np.sqrt(np.mean(pe ** 2))),
        "box_rotation_error_max": float(re.max()),
        "weight_held": float(fz),
        "weight": float(mass * gravity),
        "weight_ratio": float(fz / (mass * gravity)),
        "shift_max": float(np.linalg.norm(rec.shift, axis=1).max()) if rec.shift is not None
        else 0.0,
    })
    return out


PEG_HEADER = ["law", "inserted", "t full (s)", "peak F (N)", "|f| wrist 1/2 (N)",
              "|τ| wrist 1/2 (N·m)", "grasp (mm)", "abs e (mm)", "stop"]
"""Columns of the peg-in-hole table."""
BOX_HEADER = ["law", "squeeze max (N)", "carry max / rms (N)", "|f_int| (N)", "|τ_int| (N·m)",
              "box e p (mm)", "box e θ (°)", "weight (%)", "grasp (mm)"]
"""Columns of the carried-box table."""


def _pair(v: list[float], fmt: str = ".1f") -> str:
    return " / ".join(format(x, fmt) for x in v)


def parts_rows(metrics: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    """The header and rows of the held-parts table, one row per variant."""
    rows: list[list[str]] = []
    header = PEG_HEADER
    for v, m in metrics["variants"].items():
        p = m.get("parts")
        if p is None:
            continue
        if p["scene"] == "peg_in_hole":
            tf = p["time_to_full_depth"]
            rows.append([v, "yes" if p["inserted"] else "no",
                         "-" if tf is None else f"{tf:.2f}", f"{p['contact_force_max']:.1f}",
                         _pair(p["wrist_force_max"]), _pair(p["wrist_torque_max"], ".2f"),
                         f"{1e3 * p['grasp_error_max']:.2f}",
                         f"{1e3 * p['absolute_error_final']:.2f}",
                         "jam" if p["jammed"] else (p["event"] or "-")])
        else:
            header = BOX_HEADER
            cm, cr = p["squeeze_carry_max"], p["squeeze_carry_rms"]
            rows.append([v, f"{p['squeeze_max']:.2f}",
                         "-" if cm is None else f"{cm:.2f} / {cr:.2f}",
                         f"{p['internal_force_max']:.2f}", f"{p['internal_torque_max']:.3f}",
                         f"{1e3 * p['box_position_error_max']:.2f}",
                         f"{np.degrees(p['box_rotation_error_max']):.2f}",
                         f"{100 * p['weight_ratio']:.1f}",
                         f"{1e3 * p['grasp_error_max']:.3f}"])
    return header, rows


def build_parts_figure(setup: Setup, records: Mapping[str, Record]) -> Any:
    """The held-parts figure of a run (a matplotlib ``Figure``), one line per variant.

    Peg: insertion depth (mm), contact force between the parts (N), each wrist's force (N),
    the grasp error (mm). Box: the squeeze (N), the box's position error from its path (mm),
    the vertical wrist forces' sum against ``m g`` (N), the grasp error (mm).
    """
    from dualarm import plots

    plt = plots.plt
    held = setup.held
    assert held is not None
    width, height = 13.0, 7.4
    fig, axes = plt.subplots(2, 2, figsize=(width, height))
    ax = axes.ravel()
    peg = isinstance(held.scene, PegInHole)
    for v, rec in records.items():
        if not rec.held:
            continue
        assert rec.wrench is not None and rec.contact is not None
        assert rec.grasp_error is not None and rec.internal is not None
        kw = plots.line_kwargs(law_style(v), 1.3)
        t = rec.t
        if peg:
            assert rec.insertion is not None
            ax[0].plot(t, 1e3 * rec.insertion[:, 0], **kw)
            ax[1].plot(t, rec.contact[:, 0], **kw)
            ax[2].plot(t, np.linalg.norm(rec.wrench[:, 0, :3], axis=1), **kw)
            ax[2].plot(t, np.linalg.norm(rec.wrench[:, 1, :3], axis=1),
                       **{**kw, "lw": 0.8, "label": None, "alpha": 0.6})
        else:
            assert rec.part_pose is not None and setup.cfg.parts is not None
            want_p, _ = _desired_part_pose(rec, setup.start, setup.p_d, setup.q_d,
                                           held.start_pose(setup.dm))
            ax[0].plot(t, rec.internal[:, 6], **kw)
            ax[1].plot(t, 1e3 * np.linalg.norm(rec.part_pose[:, 0, :3] - want_p, axis=1), **kw)
            ax[2].plot(t, rec.wrench[:, :, 2].sum(axis=1), **kw)
        ax[3].plot(t, 1e3 * rec.grasp_error[:, :, 0].max(axis=1), **kw)
    if peg:
        scene = held.scene
        assert isinstance(scene, PegInHole)
        ax[0].axhline(1e3 * scene.depth, color="0.5", lw=0.8, ls=":")
        labels = ("insertion depth of the peg's tip (mm)", "contact force between the parts (N)",
                  "wrist force |f|, arm 1 (thick) and arm 2 (thin) (N)",
                  "largest grasp error (mm)")
    else:
        assert setup.cfg.parts is not None
        c = setup.cfg.mating.compliance
        if c is not None:
            ax[0].axhline(c.bound, color="0.5", lw=0.8, ls=":")
            ax[0].axhline(-c.bound, color="0.5", lw=0.8, ls=":")
        weight = setup.cfg.parts.mass * float(np.linalg.norm(setup.dm.model.opt.gravity))
        ax[2].axhline(weight, color="0.5", lw=0.8, ls=":")
        labels = ("squeeze: internal force along the grasp line (N)",
                  "box position error from its path (mm)",
                  "vertical wrist forces, summed (N; dotted: m g)", "largest grasp error (mm)")
    for a, label in zip(ax, labels, strict=True):
        plots.style_axes(a, plots.TIME_LABEL, label)
    handles, names = plots.law_handles([v for v, r in records.items() if r.held])
    ncol, rows = plots.legend_rows(len(handles), width - 1.0)
    plots.legend_strip(fig, handles, names, 1 - 0.42 / height, ncol)
    fig.suptitle(f"{setup.cfg.name}: held parts ({held.kind}), model {setup.dm.name}",
                 y=1 - 0.08 / height, va="top")
    fig.subplots_adjust(left=0.7 / width, right=1 - 0.3 / width, bottom=0.6 / height,
                        top=1 - (0.55 + 0.3 * rows) / height, wspace=0.25, hspace=0.35)
    return fig


def make_parts_figure(setup: Setup, records: Mapping[str, Record], stem: str | Path,
                      formats: Sequence[str] = FORMATS) -> list[Path]:
    """Draw :func:`build_parts_figure` and save it as ``stem.png`` / ``stem.svg``."""
    from dualarm import plots

    return plots.save(build_parts_figure(setup, records), stem, formats)


__all__ = ["BOX_HEADER", "INSERTED_TOL", "PEG_HEADER", "build_parts_figure",
           "make_parts_figure", "parts_metrics", "parts_rows"]
