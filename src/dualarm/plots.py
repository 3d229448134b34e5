"""Matplotlib figures of task-space runs (errors, cooperation parameters, V)."""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import matplotlib

matplotlib.use("Agg")
matplotlib.rcParams["svg.fonttype"] = "none"  # text stays text: smaller, faster SVG
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import ticker  # noqa: E402

from dualarm.io import atomic_write  # noqa: E402
from dualarm.sim import Trajectory  # noqa: E402

# (attribute or callable, y label, log scale)
Panel = tuple[str, str, bool]

MAX_POINTS = 800  # per plotted line; the runs are sampled every millisecond

# Plain-text labels (Unicode): mathtext parsing costs about a third of the render time.
PANELS_POINTS: tuple[Panel, ...] = (
    ("error_p", "‖p_d − p_a‖ (m)", False),
    ("error_p", "‖p_d − p_a‖ (m, log scale)", True),
    ("alpha_p", "α_p (-)", False),
)
PANELS_POSE: tuple[Panel, ...] = (
    ("error_p", "‖p_d − p_a‖ (m)", False),
    ("error_w", "‖ε_e‖ of Q_d Q_a⁻¹ (-)", False),
    ("angle", "orientation error angle (rad)", False),
    ("alpha_p", "α_p (-)", False),
    ("alpha_w", "α_ω (-)", False),
    ("V", "Lyapunov function V (log scale)", True),
)


def figure(
    runs: Mapping[str, Trajectory],
    panels: Sequence[Panel],
    title: str,
    extra: Mapping[str, tuple[str, Mapping[str, np.ndarray]]] | None = None,
) -> plt.Figure:
    """One subplot per panel (time on x, s), one line per run, a shared legend."""
    items = list(panels) + [(k, v[0], False) for k, v in (extra or {}).items()]
    ncol = min(3, len(items))
    nrow = int(np.ceil(len(items) / ncol))
    width, height = 4.6 * ncol, 2.7 * nrow + 0.7
    fig, axes = plt.subplots(nrow, ncol, figsize=(width, height), squeeze=False)
    for ax, (key, label, log) in zip(axes.flat, items, strict=False):
        for name, tr in runs.items():
            if extra and key in extra:
                y = extra[key][1].get(name)
            else:
                y = getattr(tr, key)
            if y is None:
                continue
            step = max(1, len(tr.t) // MAX_POINTS)
            ax.plot(tr.t[::step], np.asarray(y)[::step], label=name, lw=1.4)
        # few ticks and no minor ones: creating tick artists dominates the drawing time
        ax.xaxis.set_major_locator(ticker.MaxNLocator(6))
        if log:
            ax.set_yscale("log")
            ax.yaxis.set_major_locator(ticker.LogLocator(numticks=6))
            ax.yaxis.set_major_formatter(ticker.LogFormatter())  # plain "1e-05" labels
            ax.yaxis.set_minor_locator(ticker.NullLocator())
        else:
            ax.yaxis.set_major_locator(ticker.MaxNLocator(5))
        ax.set_xlabel("time (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(items):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(title)
    # fixed margins: tight_layout costs about as much as drawing the figure
    fig.subplots_adjust(left=0.75 / width, right=1 - 0.15 / width, bottom=0.55 / height,
                        top=1 - 0.55 / height, wspace=0.33, hspace=0.5)
    return fig


def _writer(data: bytes) -> Callable[[IO[bytes]], object]:
    return lambda f: f.write(data)


def save(fig: plt.Figure, stem: str | Path, formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """Save ``fig`` atomically as ``stem.png`` / ``stem.svg`` and close it."""
    try:
        return _save_all(fig, stem, formats)
    finally:
        plt.close(fig)


def _save_all(fig: plt.Figure, stem: str | Path, formats: Sequence[str]) -> list[Path]:
    out = []
    for fmt in formats:
        buf = io.BytesIO()
        # zlib level 1: PNG encoding at the default level costs a third of a figure's time
        extra: dict[str, Any] = {"pil_kwargs": {"compress_level": 1}} if fmt == "png" else {}
        fig.savefig(buf, format=fmt, dpi=110, **extra)
        out.append(atomic_write(Path(f"{stem}.{fmt}"), _writer(buf.getvalue())))
    return out
