"""One look for every figure: a colour, a line style and a label per cooperation law.

Every figure of the package (the paper's, the robot experiment's, the sweeps', ``dualarm
simulate``'s) takes its colours from :func:`law_style`, so a law has the same colour and
dash pattern everywhere. The colours are the Okabe-Ito palette (Okabe & Ito, *Color
Universal Design*, 2008), told apart under the common colour-vision deficiencies; the dash
patterns tell the laws apart in greyscale print too.

Figure conventions (checked by ``tests/test_figures.py``):

* legends sit outside every axes (a strip under the title), never over data;
* every axis label ends with its unit in parentheses, ``(-)`` when dimensionless;
* log axes label their decades in math text, ``10^k``;
* arms are "arm 1" / "arm 2" (the paper's frames 1 and 2), never left/right;
* figures are written as PNG and SVG, and PDF on request (:data:`FORMATS`, ``--pdf``).

The module imports nothing heavy (no matplotlib), so tables and tests can use it freely.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple

from dualarm.errors import InvalidInputError

# Okabe-Ito, as hex RGB.
BLACK = "#000000"
ORANGE = "#E69F00"
SKY_BLUE = "#56B4E9"
BLUISH_GREEN = "#009E73"
YELLOW = "#F0E442"
BLUE = "#0072B2"
VERMILLION = "#D55E00"
REDDISH_PURPLE = "#CC79A7"
GREY = "#999999"

FALLBACK_COLORS = (REDDISH_PURPLE, ORANGE, SKY_BLUE, BLUISH_GREEN, GREY, YELLOW)
"""Colours for names that are not a known law (chosen by a stable hash of the name)."""


LineStyle = str | tuple[float, tuple[float, ...]]
"""A matplotlib line style: a name ("-", "--", "-.", ":") or ``(offset, (on, off, ...))`` in
points."""
DASH_DOT_DOT: LineStyle = (0.0, (5.0, 1.5, 1.5, 1.5, 1.5, 1.5))


class LawStyle(NamedTuple):
    """How one law is drawn: matplotlib colour (hex), line style, marker and legend label."""

    color: str
    linestyle: LineStyle
    marker: str
    label: str


LAW_STYLES: dict[str, LawStyle] = {
    "symmetric": LawStyle(BLACK, "-", "o", "symmetric (CTS, α = 1/2)"),
    "constant": LawStyle(SKY_BLUE, "--", "s", "constant α (master-slave)"),
    "compensated": LawStyle(GREY, ":", "x", "compensated (constant α, = CTS)"),
    "asymmetric": LawStyle(VERMILLION, "-", "^", "asymmetric (laws 1, 3)"),
    "barrier": LawStyle(BLUE, "-.", "v", "barrier (laws 2, 4)"),
    "qp": LawStyle(BLUISH_GREEN, DASH_DOT_DOT, "D", "α chosen by the QP"),
    "manipulability": LawStyle(ORANGE, ":", "P", "manipulability ratio"),
    "mink": LawStyle(REDDISH_PURPLE, "--", "X", "mink (frame tasks)"),
}
"""The laws and variants of the package (task space, robot experiment, sweeps)."""

ALIASES: dict[str, str] = {"master-slave": "constant", "cts": "symmetric", "law1": "asymmetric",
                           "law2": "barrier"}
"""Other names of a law (a sweep's ``{kind = "constant", name = "master-slave"}``)."""

FORMATS: tuple[str, ...] = ("png", "svg")
"""Figure file formats written by default; ``"pdf"`` is added on request."""
ALL_FORMATS: tuple[str, ...] = ("png", "svg", "pdf")
"""Every format a figure may be written in."""

JOINT_CMAP = "viridis"
"""Joint colours of the robot figure's joint panel (arm 1 solid, arm 2 dashed): a sequential map,
so that they are not read as laws."""
ARM_LINESTYLES = ("-", "--")
ARM_LABELS = ("arm 1", "arm 2")


def canonical(name: str) -> str:
    """The law key of ``name`` (aliases resolved, case and surrounding blanks ignored)."""
    key = name.strip().lower()
    return ALIASES.get(key, key)


def law_style(name: str) -> LawStyle:
    """The style of law ``name``; a name that is no known law gets a fixed fallback colour.

    The fallback depends on the name only (CRC-32), so it too is the same in every figure;
    its label is the name itself.
    """
    key = canonical(name)
    if key in LAW_STYLES:
        return LAW_STYLES[key]
    color = FALLBACK_COLORS[zlib.crc32(key.encode()) % len(FALLBACK_COLORS)]
    return LawStyle(color, "-", "o", name)


def styles_for(names: Iterable[str]) -> dict[str, LawStyle]:
    """:func:`law_style` of each name, with unknown names kept apart from each other.

    An unknown name takes its hashed fallback colour, or the next fallback colour not yet
    used by an earlier name of ``names``, so no two lines of one figure look alike.
    """
    out: dict[str, LawStyle] = {}
    for name in names:
        st = law_style(name)
        if canonical(name) not in LAW_STYLES:
            used = {o.color for o in out.values()}
            start = FALLBACK_COLORS.index(st.color)
            for k in range(len(FALLBACK_COLORS)):
                color = FALLBACK_COLORS[(start + k) % len(FALLBACK_COLORS)]
                if color not in used:
                    st = st._replace(color=color)
                    break
        out[name] = st
    return out


def shades(name: str, n: int) -> list[str]:
    """``n`` shades of law ``name``'s colour, dark to light (for a sweep of one law's gain).

    Shade ``i`` mixes the colour with black (first half) or white (second half), from 45 %
    of the colour's own brightness to 55 % towards white.
    """
    if n < 1:
        raise InvalidInputError(f"shades needs n >= 1, got {n}")
    base = law_style(name).color.lstrip("#")
    rgb = [int(base[i:i + 2], 16) / 255 for i in (0, 2, 4)]
    out = []
    for i in range(n):
        s = -0.55 + 1.1 * i / (n - 1) if n > 1 else 0.0  # -0.55 darkest ... +0.55 lightest
        mixed = [c * (1 + s) if s < 0 else c + (1 - c) * s for c in rgb]
        out.append("#" + "".join(f"{round(255 * c):02X}" for c in mixed))
    return out


def check_formats(formats: Sequence[str]) -> tuple[str, ...]:
    """``formats`` validated against :data:`ALL_FORMATS` (lower case, duplicates dropped)."""
    out = tuple(dict.fromkeys(f.lower().lstrip(".") for f in formats))
    bad = [f for f in out if f not in ALL_FORMATS]
    if bad or not out:
        raise InvalidInputError(f"figure formats {list(formats)!r}: choose from "
                                f"{', '.join(ALL_FORMATS)}")
    return out


def formats_with(pdf: bool) -> tuple[str, ...]:
    """:data:`FORMATS`, plus ``"pdf"`` if ``pdf``."""
    return FORMATS + (("pdf",) if pdf else ())


WRIST_FORCE_COLOR = "#F27319"
"""A hand's force on its part (held parts), in the video and the viewer."""
CONTACT_FORCE_COLOR = "#E6198C"
"""The contact force between two held parts."""
FORCE_SCALE = 0.01
"""Length of a drawn force arrow per newton (m/N)."""
FORCE_MAX_LENGTH = 0.25
"""The longest force arrow drawn (m)."""
FORCE_MIN = 0.05
"""Forces below this (N) are not drawn."""


def force_arrow(point: Any, force: Any) -> Any:
    """The tip of the arrow of ``force`` (N) drawn from ``point`` (m), or ``None`` if too small.

    Length :data:`FORCE_SCALE` per newton, at most :data:`FORCE_MAX_LENGTH`.
    """
    import numpy as np

    f = np.asarray(force, dtype=np.float64)
    n = float(np.linalg.norm(f))
    if n < FORCE_MIN:
        return None
    return np.asarray(point, dtype=np.float64) + f * (min(FORCE_SCALE * n, FORCE_MAX_LENGTH) / n)


__all__ = [
    "CONTACT_FORCE_COLOR", "FORCE_MAX_LENGTH", "FORCE_MIN", "FORCE_SCALE", "WRIST_FORCE_COLOR",
    "force_arrow",
    "ALIASES", "ALL_FORMATS", "ARM_LABELS", "ARM_LINESTYLES", "FALLBACK_COLORS", "FORMATS",
    "JOINT_CMAP", "LAW_STYLES", "LawStyle", "LineStyle", "canonical", "check_formats",
    "formats_with", "law_style", "shades", "styles_for",
]
