"""The viewer's time plots: alpha_p, alpha_w, |e_p| and the orientation error against time.

:class:`TimePlot` draws the curves of the shown variants once with Matplotlib's Agg
backend and keeps the pixels; :meth:`TimePlot.image` then only paints the cursor (a vertical
line at the slider's time and a dot on each curve) into a copy, so moving the slider costs a
copy and a few pixel writes, not a redraw. Units: time s, ``|e_p|`` m, angle
``2 atan2(|eps_e|, eta_e)`` rad; ``alpha`` is dimensionless. A variant's curves have its
colour, dash pattern and legend label of :mod:`dualarm.style` (as in every figure).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dualarm.style import LawStyle
from dualarm.viewer.style import RGB, hex_rgb, variant_styles

PANELS: tuple[tuple[str, str], ...] = (
    ("alpha_p", "α_p (–)"),
    ("alpha_w", "α_w (–)"),
    ("error_p", "|e_p| (m)"),
    ("angle", "orientation error (rad)"),
)
"""(Record field, axis label) of the panels, top to bottom."""


class TimePlot:
    """Curves of several variants with a movable time cursor.

    Args:
        records: variant -> :class:`~dualarm.control.Record` (``t`` and the fields of
            :data:`PANELS`).
        styles: variant -> :class:`~dualarm.style.LawStyle` (colour, dash, label); by
            default :func:`~dualarm.viewer.style.variant_styles` of the records' variants.
        width: image width (pixels).
        height: image height (pixels).

    """

    def __init__(self, records: Mapping[str, Any], styles: Mapping[str, LawStyle] | None = None,
                 width: int = 520, height: int = 560) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.names = list(records)
        given = variant_styles(self.names) if styles is None else styles
        self.styles = {v: given[v] for v in self.names}
        #: variant -> RGB 0-255 of its curves (the cursor dots' fill).
        self.colours: dict[str, RGB] = {v: hex_rgb(st.color) for v, st in self.styles.items()}
        dpi = 100.0
        fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        FigureCanvasAgg(fig)
        axes = fig.subplots(len(PANELS), 1, sharex=True)
        self._series: list[tuple[Any, str, NDArray[np.float64], NDArray[np.float64]]] = []
        for ax, (field, label) in zip(axes, PANELS, strict=True):
            for v in self.names:
                rec = records[v]
                t = np.asarray(rec.t, dtype=np.float64)
                y = np.asarray(getattr(rec, field), dtype=np.float64)
                st = self.styles[v]
                ax.plot(t, y, lw=1.6, color=st.color, linestyle=st.linestyle, label=st.label)
                self._series.append((ax, v, t, y))
            if field.startswith("alpha"):  # the whole of [0, 1], and what leaves it
                ys = np.concatenate([np.asarray(getattr(records[v], field)) for v in self.names])
                ax.set_ylim(min(-0.05, float(np.nanmin(ys)) - 0.05),
                            max(1.05, float(np.nanmax(ys)) + 0.05))
            else:  # errors are >= 0: the axis starts at 0
                ax.set_ylim(bottom=0.0)
            ax.set_ylabel(label, fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.tick_params(labelsize=8)
            ax.margins(x=0)
        axes[-1].set_xlabel("time (s)", fontsize=9)
        ncol = min(len(self.names), 2)  # the package's labels are long
        fig.legend(*axes[0].get_legend_handles_labels(), loc="upper center", ncol=ncol,
                   fontsize=8, frameon=False)
        top = 1.0 - (0.035 + 0.03 * ((len(self.names) + ncol - 1) // ncol)) * 640 / height
        fig.subplots_adjust(left=0.16, right=0.97, top=top, bottom=0.075, hspace=0.18)
        fig.canvas.draw()
        buf = np.asarray(fig.canvas.buffer_rgba())  # type: ignore[attr-defined]
        self._base = np.ascontiguousarray(buf[:, :, :3])
        self._axes = list(axes)
        self._fig = fig
        self.height, self.width = self._base.shape[:2]

    def _pixel(self, ax: Any, x: float, y: float) -> tuple[int, int]:
        """Image column and row of data point ``(x, y)`` of ``ax``."""
        px, py = ax.transData.transform((x, y))
        return int(round(px)), int(round(self.height - py))

    def image(self, time: float) -> NDArray[np.uint8]:
        """The plot with the cursor at ``time`` (s): ``(height, width, 3)`` uint8."""
        img = self._base.copy()
        for ax in self._axes:
            bb = ax.bbox
            col, _ = self._pixel(ax, time, 0.0)
            r0 = int(self.height - bb.y1)
            r1 = int(self.height - bb.y0)
            c0, c1 = int(bb.x0), int(bb.x1)
            c = min(max(col, c0), c1 - 1)
            img[r0:r1, max(c - 1, 0):c + 1] = (40, 40, 40)
        for ax, v, t, y in self._series:
            k = min(max(int(np.searchsorted(t, time, side="right")) - 1, 0), len(t) - 1)
            if not np.isfinite(y[k]):
                continue
            col, row = self._pixel(ax, t[k], y[k])
            bb = ax.bbox
            if not (bb.x0 <= col <= bb.x1 and self.height - bb.y1 <= row <= self.height - bb.y0):
                continue
            _dot(img, row, col, self.colours[v])
        return img


def _dot(img: NDArray[np.uint8], row: int, col: int, rgb: Sequence[int], r: int = 4) -> None:
    """Paint a filled disc of radius ``r`` px with a dark rim."""
    h, w = img.shape[:2]
    rr, cc = np.ogrid[-r - 1:r + 2, -r - 1:r + 2]
    d2 = rr * rr + cc * cc
    for mask, colour in ((d2 <= (r + 1) ** 2, (30, 30, 30)), (d2 <= r * r, tuple(rgb))):
        ys, xs = np.nonzero(mask)
        ys = ys + row - r - 1
        xs = xs + col - r - 1
        ok = (ys >= 0) & (ys < h) & (xs >= 0) & (xs < w)
        img[ys[ok], xs[ok]] = colour


__all__ = ["PANELS", "TimePlot"]
