"""What a sweep shows: each law against Symmetric on the same tasks, tables and figures.

For every run of a law other than ``symmetric`` the partner is the ``symmetric`` run of the
same task at the same values of every other grid key. Per law (and per value of every other
grid key): the number of paired tasks, the share where the law's IAE is lower ("wins"), the
median and 5-95 % range of the IAE ratio ``law / symmetric``, the same for the settling time
(tasks where both settle), the wins split by the sign of the initial coupling ``c_p0`` (the
paper's mechanism: the adaptive laws help when ``c = e . v_rd`` is far from zero), alpha's
range, and diverged runs.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dualarm.style import FORMATS, law_style

CHANNELS = ("position", "orientation")


def _columns(table: Any) -> dict[str, np.ndarray]:
    cols = {n: np.asarray(table.column(n).to_pylist(), dtype=object)
            for n in table.column_names}
    # a vector-valued grid key (e.g. waypoint times "goal.t") is stored as "goal.t[0]",
    # "goal.t[1]", ...: give it a column of tuples under its own name
    flat: dict[str, list[tuple[int, str]]] = {}
    for n in table.column_names:
        if n.endswith("]") and "[" in n:
            base, _, idx = n[:-1].rpartition("[")
            if idx.isdigit():
                flat.setdefault(base, []).append((int(idx), n))
    for base, parts in flat.items():
        if base not in cols:
            parts.sort()
            cols[base] = np.empty(table.num_rows, dtype=object)
            cols[base][:] = [_frozen(row) for row in zip(*(cols[n] for _, n in parts),
                                                          strict=True)]
    return cols


def _frozen(x: Any) -> Any:
    """``x`` with every list turned into a tuple (hashable, for grouping)."""
    if isinstance(x, (list, tuple)):
        return tuple(_frozen(v) for v in x)
    return x


def summarise(table: Any, grid_keys: list[str]) -> list[dict[str, Any]]:
    """One summary record per (law, other grid values); empty without a ``law`` grid key."""
    if "law" not in grid_keys or "symmetric" not in set(table.column("law").to_pylist()):
        return []
    cols = _columns(table)
    others = [k for k in grid_keys if k != "law"]
    n = table.num_rows
    sym: dict[tuple[Any, ...], int] = {}
    for i in range(n):
        if cols["law"][i] == "symmetric":
            sym[(cols["task_id"][i],) + tuple(cols[k][i] for k in others)] = i
    groups: dict[tuple[Any, ...], list[tuple[int, int]]] = defaultdict(list)
    for i in range(n):
        law = cols["law"][i]
        if law == "symmetric":
            continue
        rest = tuple(cols[k][i] for k in others)
        j = sym.get((cols["task_id"][i],) + rest)
        if j is not None:
            groups[(law,) + rest].append((i, j))
    out = []
    for key, pairs in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        ii = np.array([p[0] for p in pairs])
        jj = np.array([p[1] for p in pairs])
        rec: dict[str, Any] = {"law": key[0], **dict(zip(others, key[1:], strict=True)),
                               "tasks": len(pairs)}
        for ch in CHANNELS:
            a = np.array(cols[f"{ch}_iae"][ii], dtype=float)
            b = np.array(cols[f"{ch}_iae"][jj], dtype=float)
            ok = np.isfinite(a) & np.isfinite(b) & (b > 0)
            if not ok.any():
                continue
            r = a[ok] / b[ok]
            rec[f"{ch}_win"] = float(np.mean(r < 1.0))
            rec[f"{ch}_ratio_median"] = float(np.median(r))
            rec[f"{ch}_ratio_p05"] = float(np.percentile(r, 5))
            rec[f"{ch}_ratio_p95"] = float(np.percentile(r, 95))
            sa = np.array(cols[f"{ch}_settling"][ii], dtype=float)[ok]
            sb = np.array(cols[f"{ch}_settling"][jj], dtype=float)[ok]
            both = np.isfinite(sa) & np.isfinite(sb) & (sb > 0)
            rec[f"{ch}_settling_ratio_median"] = (float(np.median(sa[both] / sb[both]))
                                                  if both.any() else math.nan)
            if ch == "position":
                c0 = np.array(cols["c_p0"][jj], dtype=float)[ok]
                for side, sel in (("neg", c0 < 0), ("pos", c0 >= 0)):
                    rec[f"position_win_c{side}"] = (float(np.mean(r[sel] < 1.0)) if sel.any()
                                                   else math.nan)
                    rec[f"tasks_c{side}"] = int(sel.sum())
        for name in ("alpha_p", "alpha_w"):
            lo = np.array(cols[f"{name}_min"][ii], dtype=float)
            hi = np.array(cols[f"{name}_max"][ii], dtype=float)
            rec[f"{name}_min"] = float(np.nanmin(lo)) if np.isfinite(lo).any() else math.nan
            rec[f"{name}_max"] = float(np.nanmax(hi)) if np.isfinite(hi).any() else math.nan
        rec["diverged"] = int(np.sum(np.array(cols["diverged"][ii], dtype=bool)))
        out.append(rec)
    return out


TABLE_HEADER = ["law", "tasks (count)", "win p (%)", "IAE p ratio (-)", "5-95 % (-)",
                "win θ (%)", "IAE θ ratio (-)", "ts p ratio (-)", "win p | c<0 (%)",
                "win p | c>=0 (%)", "α_p range (-)", "div (count)"]


def _f(v: Any, fmt: str = ".3f") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def table_rows(summary: list[dict[str, Any]], grid_keys: list[str]) -> list[list[str]]:
    """Rows for :data:`TABLE_HEADER` (other grid values appended to the law name)."""
    others = [k for k in grid_keys if k != "law"]
    rows = []
    for s in summary:
        name = s["law"] + "".join(f" {k}={s[k]}" for k in others)
        rows.append([
            name, str(s["tasks"]), _f(s.get("position_win"), ".0%"),
            _f(s.get("position_ratio_median")),
            f"{_f(s.get('position_ratio_p05'), '.2f')}-{_f(s.get('position_ratio_p95'), '.2f')}",
            _f(s.get("orientation_win"), ".0%"), _f(s.get("orientation_ratio_median")),
            _f(s.get("position_settling_ratio_median")),
            _f(s.get("position_win_cneg"), ".0%"), _f(s.get("position_win_cpos"), ".0%"),
            f"{_f(s.get('alpha_p_min'), '.2f')}..{_f(s.get('alpha_p_max'), '.2f')}",
            str(s["diverged"]),
        ])
    return rows


def make_figure(table: Any, grid_keys: list[str], stem: Path,
                formats: Sequence[str] = FORMATS) -> list[Path]:
    """:func:`build_figure` saved as ``stem.png`` / ``.svg`` (or ``formats``); ``[]``: none."""
    fig = build_figure(table, grid_keys)
    if fig is None:
        return []
    from dualarm import plots

    return plots.save(fig, stem, formats)


def build_figure(table: Any, grid_keys: list[str]) -> Any:
    """The IAE-ratio distribution per law, and the ratio against ``c_p0`` (``None``: no law key).

    Left: histogram of ``log10(IAE_p(law) / IAE_p(symmetric))`` over the paired tasks;
    right: the same ratio against the symmetric run's initial coupling ``c_p0`` (m^2/s).
    Laws are drawn in their :func:`dualarm.style.law_style`; the legend is a strip under the
    title.
    """
    if "law" not in grid_keys:
        return None
    from dualarm import plots  # matplotlib (Agg) on first use only

    plt = plots.plt
    cols = _columns(table)
    others = [k for k in grid_keys if k != "law"]
    sym = {(cols["task_id"][i],) + tuple(cols[k][i] for k in others): i
           for i in range(table.num_rows) if cols["law"][i] == "symmetric"}
    laws = [x for x in dict.fromkeys(cols["law"].tolist()) if x != "symmetric"]
    width, height = 11.5, 4.9
    fig, ax = plt.subplots(1, 2, figsize=(width, height))
    drawn = []
    for law in laws:
        r, c = [], []
        for i in range(table.num_rows):
            if cols["law"][i] != law:
                continue
            j = sym.get((cols["task_id"][i],) + tuple(cols[k][i] for k in others))
            b = float(cols["position_iae"][j]) if j is not None else math.nan
            a = float(cols["position_iae"][i])
            if j is not None and b > 0 and math.isfinite(a):
                r.append(a / b)
                c.append(float(cols["c_p0"][j]))
        if not r:
            continue
        st = law_style(law)
        ra = np.log10(np.asarray(r))
        ax[0].hist(ra, bins=40, histtype="step", lw=1.5, color=st.color, linestyle=st.linestyle,
                   label=st.label)
        ax[1].scatter(c, ra, s=16, alpha=0.7, color=st.color, marker=st.marker, label=st.label,
                      linewidths=0)
        drawn.append(law)
    ax[0].axvline(0.0, color="k", lw=0.8)
    plots.style_axes(ax[0], "log₁₀ of IAE p / IAE p of symmetric (-)", "paired tasks (count)")
    ax[1].axhline(0.0, color="k", lw=0.8)
    ax[1].axvline(0.0, color="k", lw=0.8)
    plots.style_axes(ax[1], "initial coupling c_p0 = e_p · v_rd,p of symmetric (m²/s)",
                     "log₁₀ of IAE p ratio to symmetric (-)")
    handles, labels = plots.law_handles(drawn, markers=True)
    ncol, rows = plots.legend_rows(len(drawn), width)
    head = 0.55 + 0.3 * rows
    plots.legend_strip(fig, handles, labels, 1 - 0.42 / height, ncol)
    fig.suptitle("each law against symmetric on the same tasks (< 0: better)",
                 y=1 - 0.08 / height, va="top")
    fig.subplots_adjust(left=0.7 / width, right=1 - 0.2 / width, bottom=0.6 / height,
                        top=1 - head / height, wspace=0.25)
    return fig
