"""Text and small gauges drawn over rendered video frames (Pillow, already a matplotlib dependency).

Coordinates are pixels with the origin at the top-left corner of the frame. The font is
DejaVu Sans from matplotlib's data directory (it has the Greek letters the labels need);
Pillow's own default font is the fallback.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image, ImageDraw, ImageFont

Font = ImageFont.FreeTypeFont | ImageFont.ImageFont
RGB = tuple[int, int, int]

TEXT = (245, 246, 248)
SHADE = (18, 22, 30, 160)
SUBTLE = (190, 196, 206)


@dataclass(frozen=True)
class Rect:
    """A pixel rectangle: left ``x``, top ``y``, width ``w``, height ``h``."""

    x: int
    y: int
    w: int
    h: int


@functools.lru_cache(maxsize=16)
def font(size: int, bold: bool = False) -> Font:
    """DejaVu Sans (bold) at ``size`` px, from matplotlib's fonts; Pillow's default if absent."""
    try:
        import matplotlib

        name = "DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf"
        path = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / name
        return ImageFont.truetype(str(path), size)
    except (ImportError, OSError):  # pragma: no cover - matplotlib is a dependency
        return ImageFont.load_default(size)


@dataclass(frozen=True)
class Gauge:
    """A horizontal gauge of ``value`` in ``[0, 1]`` with a tick at ``mark`` (e.g. 1/2)."""

    label: str
    value: float
    colour: RGB
    mark: float = 0.5


def draw_panel_text(
    draw: ImageDraw.ImageDraw, rect: Rect, title: str, subtitle: str, lines: Sequence[str],
    gauges: Sequence[Gauge] = (),
) -> Rect:
    """Bold ``title``, a ``subtitle``, text lines and gauges in a box at ``rect``'s top left.

    The box is translucent; the text size follows the panel height.

    Returns the box drawn (its pixel rectangle), e.g. for tests that look for the text.
    """
    s = max(10, rect.h // 27)
    f_title, f_text = font(int(1.2 * s), bold=True), font(s)
    pad = max(3, s // 2)
    line_h = int(1.3 * s)
    title_h = int(1.45 * s)
    label_w = max((draw.textlength(g.label, font=f_text) for g in gauges), default=0.0)
    gauge_w = int(6 * s)
    widths = [draw.textlength(title, font=f_title), draw.textlength(subtitle, font=f_text),
              *(draw.textlength(t, font=f_text) for t in lines),
              label_w + s // 2 + gauge_w]
    box_w = min(int(max(widths)) + 2 * pad, rect.w - 2 * pad)
    box_h = title_h + line_h * (1 + len(lines) + len(gauges)) + 2 * pad - s // 4
    box = Rect(rect.x + pad, rect.y + pad, box_w, box_h)
    draw.rounded_rectangle((box.x, box.y, box.x + box.w, box.y + box.h), radius=pad,
                           fill=SHADE)
    x, y = box.x + pad, box.y + pad
    draw.text((x, y), title, font=f_title, fill=TEXT)
    y += title_h
    draw.text((x, y), subtitle, font=f_text, fill=SUBTLE)
    y += line_h
    for t in lines:
        draw.text((x, y), t, font=f_text, fill=TEXT)
        y += line_h
    for g in gauges:
        draw.text((x, y), g.label, font=f_text, fill=TEXT)
        gx = x + int(label_w) + s // 2
        gy0, gy1 = y + int(0.2 * s), y + int(1.0 * s)
        draw.rectangle((gx, gy0, gx + gauge_w, gy1), outline=(200, 204, 210), width=1)
        v = float(np.clip(g.value, 0.0, 1.0)) if np.isfinite(g.value) else 0.0
        if v > 0:
            draw.rectangle((gx + 1, gy0 + 1, gx + 1 + int(v * (gauge_w - 2)), gy1 - 1),
                           fill=g.colour)
        mx = gx + int(g.mark * gauge_w)
        draw.line((mx, gy0 - 2, mx, gy1 + 2), fill=TEXT, width=1)
        y += line_h
    return box


@dataclass(frozen=True)
class LegendItem:
    """A legend entry: a swatch of ``colour`` and its ``text``.

    ``kind`` is how the swatch is drawn: "ball", "ring", "line", "arrow" or "triad".
    """

    kind: str
    colour: RGB
    text: str


def _swatch(draw: ImageDraw.ImageDraw, kind: str, x: int, cy: int, r: int, c: RGB) -> int:
    if kind == "ball":
        draw.ellipse((x, cy - r, x + 2 * r, cy + r), fill=c)
    elif kind == "ring":
        draw.ellipse((x, cy - r, x + 2 * r, cy + r), outline=c, width=max(2, r // 3))
    elif kind == "line":
        draw.line((x, cy, x + 3 * r, cy), fill=c, width=max(2, r // 2))
        return 3 * r
    elif kind == "arrow":
        w = max(2, r // 2)
        draw.line((x, cy, x + 3 * r - w, cy), fill=c, width=w)
        draw.polygon([(x + 3 * r, cy), (x + 2 * r - w, cy - r + 1), (x + 2 * r - w, cy + r - 1)],
                     fill=c)
        return 3 * r
    elif kind == "triad":
        draw.line((x, cy + r, x + 2 * r, cy + r), fill=(235, 40, 30), width=2)
        draw.line((x, cy + r, x, cy - r), fill=(60, 110, 255), width=2)
        draw.line((x, cy + r, x + r, cy), fill=(30, 190, 50), width=2)
    return 2 * r


def draw_legend(draw: ImageDraw.ImageDraw, rect: Rect, items: Sequence[LegendItem],
                note: str = "") -> None:
    """A legend strip across ``rect``: swatches and labels left to right, ``note`` at the end."""
    draw.rectangle((rect.x, rect.y, rect.x + rect.w, rect.y + rect.h), fill=(24, 28, 36))
    s = max(9, int(rect.h * 0.36))
    f = font(s)
    r = max(4, s // 2)
    cy = rect.y + rect.h // 2
    x = rect.x + s
    for it in items:
        w = int(draw.textlength(it.text, font=f))
        if x + 3 * r + s // 2 + w > rect.x + rect.w - s:
            break
        x += _swatch(draw, it.kind, x, cy, r, it.colour) + s // 2
        draw.text((x, cy), it.text, font=f, fill=TEXT, anchor="lm")
        x += w + int(1.5 * s)
    if note and x + int(draw.textlength(note, font=f)) < rect.x + rect.w - s:
        draw.text((rect.x + rect.w - s, cy), note, font=f, fill=SUBTLE, anchor="rm")


def annotate(frame: NDArray[np.uint8]) -> tuple[Image.Image, ImageDraw.ImageDraw]:
    """A Pillow image sharing nothing with ``frame`` and a blending (RGBA) drawing context."""
    img = Image.fromarray(frame)
    return img, ImageDraw.Draw(img, "RGBA")


__all__ = ["Gauge", "LegendItem", "Rect", "annotate", "draw_legend", "draw_panel_text", "font"]
