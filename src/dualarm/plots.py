"""Matplotlib figures of task-space runs (errors, cooperation parameters, V)."""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import IO

import matplotlib

matplotlib.use("Agg")
matplotlib.rcParams["svg.fonttype"] = "none"  # text stays text: smaller, faster SVG
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dualarm.io import atomic_write  # noqa: E402
from dualarm.sim import Trajectory  # noqa: E402

# (attribute or callable, y label, log scale)
Panel = tuple[str, str, bool]

MAX_POINTS = 800  # per plotted line; the runs are sampled every millisecond

PANELS_POINTS: tuple[Panel, ...] = (
    ("error_p", r"$\|\tilde{p}_a\|$ (m)", False),
    ("alpha_p", r"$\alpha_p$ (-)", False),
)
PANELS_POSE: tuple[Panel, ...] = (
    ("error_p", r"$\|\tilde{p}_a\|$ (m)", False),
    ("error_w", r"$\|\tilde{\epsilon}_a\|$ (-)", False),
    ("angle", r"$\tilde{\vartheta}_a$ (rad)", False),
    ("alpha_p", r"$\alpha_p$ (-)", False),
    ("alpha_w", r"$\alpha_\omega$ (-)", False),
    ("V", r"$V$ (-)", True),
)


def figure(
    runs: Mapping[str, Trajectory],
    panels: Sequence[Panel],
    title: str,
    extra: Mapping[str, tuple[str, Mapping[str, np.ndarray]]] | None = None,
) -> plt.Figure:
    """One subplot per panel (time on x, s), one line per run, a shared legend."""
    items = list(panels) + [(k, v[0], False) for k, v in (extra or {}).items()]
    ncol = 2 if len(items) > 2 else len(items)
    nrow = int(np.ceil(len(items) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 2.9 * nrow), squeeze=False)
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
        if log:
            ax.set_yscale("log")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(items):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(title)
    # fixed margins: tight_layout costs about as much as drawing the figure
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.3 / nrow + 0.02, top=1 - 0.35 / nrow,
                        wspace=0.28, hspace=0.55)
    return fig


def _writer(data: bytes) -> Callable[[IO[bytes]], object]:
    return lambda f: f.write(data)


def save(fig: plt.Figure, stem: str | Path, formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """Save ``fig`` atomically as ``stem.png`` / ``stem.svg`` and close it."""
    out = []
    for fmt in formats:
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=120)
        out.append(atomic_write(Path(f"{stem}.{fmt}"), _writer(buf.getvalue())))
    plt.close(fig)
    return out
