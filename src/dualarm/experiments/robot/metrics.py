"""Metrics of the robot experiment's runs and the comparison table.

:func:`variant_metrics` summarises one run (errors, IAE, settling, relative errors, alpha,
Lyapunov function, joint-limit activity, QP fallbacks); :func:`comparison` sets each variant
against ``symmetric``; :func:`table_rows` formats ``metrics.json`` for
:data:`TABLE_HEADER`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from dualarm.metrics import alpha_metrics, channel_metrics, format_value, iae

if TYPE_CHECKING:  # pragma: no cover
    from dualarm.control import Record
    from dualarm.robot.model import DualArmModel


def limit_activity(dm: DualArmModel, rec: Record, limit_gain: float) -> dict[str, Any]:
    """Joint-limit activity of a run.

    A joint is *at a position bound* in a tick when its commanded velocity equals the
    position-limit bound of the QP box, ``g (q_max - q) / dt`` or ``g (q_min - q) / dt``
    (within 1e-9 rad/s), and that bound is tighter than ``v_max``; *at a velocity bound*
    when ``|qdot| = v_max``.

    Returns:
        ``active_fraction`` (ticks with any active QP bound), ``max_joints_at_bound``,
        ``position_bound_fraction``, ``velocity_bound_fraction``, ``closest_rad`` (smallest
        distance to a position limit over the run), ``closest_joint``,
        ``max_violation_rad`` (largest excursion past a limit, 0 if none).

    """
    q = np.vstack([rec.q, rec.q_final[None, :]])
    qd = rec.qdot
    lo, hi, vmax = dm.q_min, dm.q_max, dm.v_max
    dt = 1.0 / rec.rate_hz
    qk = rec.q
    up_pos = limit_gain * (hi - qk) / dt
    lo_pos = limit_gain * (lo - qk) / dt
    tol = 1e-9
    at_pos = ((up_pos < vmax) & (np.abs(qd - up_pos) <= tol * (1 + np.abs(up_pos)))) | (
        (lo_pos > -vmax) & (np.abs(qd - lo_pos) <= tol * (1 + np.abs(lo_pos))))
    at_vel = np.abs(np.abs(qd) - vmax) <= tol * vmax
    margin = np.minimum(q - lo, hi - q)
    j = int(np.argmin(margin.min(axis=0)))
    names = [n for arm in dm.joint_names for n in arm]
    nb = rec.n_at_bound
    return {
        "active_fraction": float(np.mean(nb > 0)),
        "max_joints_at_bound": int(nb.max(initial=0)),
        "position_bound_fraction": float(np.mean(at_pos.any(axis=1))),
        "velocity_bound_fraction": float(np.mean(at_vel.any(axis=1))),
        "closest_rad": float(margin.min()),
        "closest_joint": names[j],
        "max_violation_rad": float(max(0.0, -float(margin.min()))),
    }


def variant_metrics(dm: DualArmModel, rec: Record, limit_gain: float = 0.95,
                    clearance_every: int = 1) -> dict[str, Any]:
    """Metrics of one run (errors in m and rad, IAE in m s and rad s, times in s).

    Keys: ``position`` and ``orientation`` (``settling_time`` at 2 % of the initial error or
    ``None``, ``iae``, ``final_error``, ``initial_error``; the record holds the pre-step
    values of each tick, so the IAE covers ``[0, T - 1/rate]`` and ``final_error`` is the
    error at the last tick, ``T - 1/rate``; orientation is the error angle
    ``2 atan2(|eps_e|, eta_e)``), ``relative`` (``position_final``, ``position_iae``,
    ``rotation_final``, ``rotation_iae``, ``position_initial``, ``rotation_initial``),
    ``alpha`` (min/max/final of ``alpha_p`` and ``alpha_w``), ``lyapunov`` (``V0``,
    ``V_final``, ``max_increase`` over one tick, ``monotone``), ``limits``
    (:func:`limit_activity`), ``fallbacks`` (failed QPs), ``coupling0`` (``c_p``, ``c_w`` at
    ``t = 0``), ``clearance`` (the smallest signed distance over the run between the
    model's default collision pairs, arm-arm and arm-table, in m, negative when they
    interpenetrate, the pair and the time, :func:`dualarm.robot.collision.trajectory_clearance`),
    ``qp`` (largest residuals of the relative and absolute tasks, largest number of
    inequality rows). ``clearance_every = k`` checks the clearance on every ``k``-th tick only
    (default: every tick, as the sweeps do; the check costs about 9 us a tick on the default
    model, a few percent of the closed loop).
    """
    from dualarm.robot.collision import trajectory_clearance

    step = max(1, int(clearance_every))
    cl = trajectory_clearance(dm, rec.q[::step])
    t = rec.t
    pos = channel_metrics(t, rec.error_p)
    ori = channel_metrics(t, rec.angle)
    pos["initial_error"] = float(rec.error_p[0])
    ori["initial_error"] = float(rec.angle[0])
    dv = np.diff(rec.V)
    max_inc = float(dv.max()) if dv.size else 0.0
    why = rise_reasons(rec, dv)
    return {
        "position": pos,
        "orientation": ori,
        "relative": {
            "position_initial": float(rec.rel_pos[0]),
            "position_final": float(rec.rel_pos[-1]),
            "position_iae": iae(t, rec.rel_pos),
            "rotation_initial": float(rec.rel_rot[0]),
            "rotation_final": float(rec.rel_rot[-1]),
            "rotation_iae": iae(t, rec.rel_rot),
        },
        "tracking": {"position_rms": _rms(rec.error_p), "position_max": float(rec.error_p.max()),
                     "rotation_rms": _rms(rec.angle), "rotation_max": float(rec.angle.max())},
        "alpha": {**alpha_metrics(rec.alpha_p, "alpha_p"),
                  **alpha_metrics(rec.alpha_w, "alpha_w")},
        "lyapunov": {"V0": float(rec.V[0]), "V_final": float(rec.V[-1]),
                     "max_increase": max_inc, "monotone": bool(max_inc <= V_ROUNDOFF),
                     **why},
        "limits": limit_activity(dm, rec, limit_gain),
        "fallbacks": int(rec.fallbacks),
        "coupling0": {"c_p": float(rec.c_p[0]), "c_w": float(rec.c_w[0])},
        "clearance": {"min_distance": float(cl.min_distance), "pair": list(cl.pair),
                      "time": float(rec.t[cl.tick * step])},
        "qp": {"residual_relative_max": _nanmax(rec.residual_relative),
               "residual_absolute_max": _nanmax(rec.residual_absolute),
               "rows_max": int(np.max(rec.n_rows)) if rec.n_rows is not None else None},
    }


#: A rise of V over one tick below this counts as round-off.
V_ROUNDOFF = 1e-12
#: An absolute-task QP residual above this (m/s, rad/s) means the QP did not realise the
#: absolute twist the V-safe step predicted with.
RESIDUAL_TOL = 1e-6


def rise_reasons(rec: Record, dv: Any) -> dict[str, Any]:
    """Why ``V`` rose where it did: the QP could not realise the tick the law step predicted.

    The V-safe step (``docs/math.md#v-safe``) predicts the tick as the task-space model of a
    QP that tracks both tasks; a tick where ``V`` rises beyond :data:`V_ROUNDOFF` is put down
    to, in this order, a fixed asymmetric split (``fixed split``: alpha constant and not 1/2,
    as master-slave; no law adapts it, and the paper's disturbance term ``-(alpha - 1/2) c``
    has either sign, so there is no promise), a joint held at a QP bound (``limit``), an
    inequality row in the QP (``collision``: a pair within detection distance), or an absolute
    residual above :data:`RESIDUAL_TOL` (``residual``); else it is ``unexplained``, a broken
    promise.

    Returns ``rises`` (ticks where V rose), ``rise_reasons`` (count per reason) and
    ``rise_reason`` (the most frequent, ``None`` without a rise).
    """
    ks = np.flatnonzero(np.asarray(dv) > V_ROUNDOFF)
    counts = {"fixed split": 0, "limit": 0, "collision": 0, "residual": 0, "unexplained": 0}
    rows = rec.n_rows if rec.n_rows is not None else np.zeros(len(rec.t), np.int64)
    res = rec.residual_absolute
    fixed = any(a is not None and np.ptp(a) == 0.0 and a[0] != 0.5
                for a in (rec.alpha_p, rec.alpha_w))
    for k in ks:
        if fixed:
            counts["fixed split"] += 1
        elif rec.n_at_bound[k] > 0:
            counts["limit"] += 1
        elif rows[k] > 0:
            counts["collision"] += 1
        elif res is not None and np.isfinite(res[k]) and res[k] > RESIDUAL_TOL:
            counts["residual"] += 1
        else:
            counts["unexplained"] += 1
    top = max(counts, key=lambda c: counts[c]) if ks.size else None
    return {"rises": int(ks.size), "rise_reasons": counts, "rise_reason": top}


def _rms(a: Any) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


def _nanmax(a: Any) -> float | None:
    if a is None or not np.any(np.isfinite(a)):
        return None
    return float(np.nanmax(a))


def comparison(variants: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """IAE change of each variant against symmetric: ``iae / iae_sym - 1`` (< 0 is better)."""
    if "symmetric" not in variants:
        return {}
    ref = variants["symmetric"]
    out: dict[str, Any] = {}
    for ch in ("position", "orientation"):
        r = ref[ch]["iae"]
        out[f"{ch}_iae_change"] = {
            v: (m[ch]["iae"] / r - 1.0 if r > 0 else 0.0) for v, m in variants.items()}
    return out


TABLE_HEADER = [
    "law", "IAE p (m·s)", "ts p (s)", "IAE θ (rad·s)", "ts θ (s)", "track p (mm)",
    "track θ (°)", "rel p (m)", "rel θ (rad)",
    "α_p ext (-)", "α_ω ext (-)", "bound (%)", "margin (rad)", "clear (mm)", "V↓", "fb (count)",
]
"""The columns of the robot demo's comparison table, each with its unit."""
TABLE_UNITS = (
    "ts: settling at 2 % of the initial error; track: RMS / largest absolute error over the "
    "run; rel p, rel θ: final relative errors; α ext: "
    "the alpha farthest from 1/2; bound: ticks with an active QP bound; margin: closest "
    "approach to a joint limit; clear: closest approach of two monitored geoms (< 0: they "
    "interpenetrate); V↓: V non-increasing (else its largest rise and why: a joint at a QP "
    "bound, a collision row, the absolute task's residual); fb: QP fallbacks"
)
"""A caption of :data:`TABLE_HEADER` (the units are in the headers)."""


def _extreme(a: Mapping[str, float], name: str) -> float:
    lo, hi = a[f"{name}_min"], a[f"{name}_max"]
    return lo if abs(lo - 0.5) > abs(hi - 0.5) else hi


def _v_cell(ly: Mapping[str, Any]) -> str:
    if ly["monotone"]:
        return "yes"
    why = ly.get("rise_reason")
    return f"+{ly['max_increase']:.0e}" + (f" {why}" if why else "")


def _track(m: Mapping[str, Any], ch: str, scale: float) -> str:
    tr = m.get("tracking")
    if not tr:
        return "-"
    return f"{scale * tr[f'{ch}_rms']:.3g} / {scale * tr[f'{ch}_max']:.3g}"


def table_rows(metrics: Mapping[str, Any]) -> list[list[str]]:
    """Rows for :data:`TABLE_HEADER`, one per variant."""
    rows = []
    for v, m in metrics["variants"].items():
        a = m["alpha"]
        lim = m["limits"]
        rows.append([
            v, format_value(m["position"]["iae"]), format_value(m["position"]["settling_time"]),
            format_value(m["orientation"]["iae"]), format_value(m["orientation"]["settling_time"]),
            _track(m, "position", 1e3), _track(m, "rotation", 180.0 / np.pi),
            f"{m['relative']['position_final']:.0e}", f"{m['relative']['rotation_final']:.0e}",
            f"{_extreme(a, 'alpha_p'):.2f}", f"{_extreme(a, 'alpha_w'):.2f}",
            f"{100 * lim['active_fraction']:.0f}%", format_value(lim["closest_rad"], 2),
            f"{1000 * m['clearance']['min_distance']:.1f}" if "clearance" in m else "-",
            _v_cell(m["lyapunov"]),
            str(m["fallbacks"]),
        ])
    return rows


__all__ = [
    "TABLE_HEADER", "TABLE_UNITS", "comparison", "limit_activity", "table_rows",
    "variant_metrics",
]
