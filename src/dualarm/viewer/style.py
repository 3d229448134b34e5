"""The viewer's colours: the variants' from :mod:`dualarm.style`, plus the few that are no law.

A variant's colour, dash pattern and label are the package's (:func:`dualarm.style.styles_for`,
the same as in every figure); this module only turns the hex colours into the 0-255 RGB
triples viser and the plot cursor take, and holds the colours of what is not a law: the goal
marker and the page's accent colour.
"""

from __future__ import annotations

from collections.abc import Iterable

from dualarm import style
from dualarm.errors import InvalidInputError
from dualarm.style import LawStyle

RGB = tuple[int, int, int]
"""An RGB colour, each channel 0-255."""


def hex_rgb(color: str) -> RGB:
    """``"#RRGGBB"`` as ``(r, g, b)``, each 0-255."""
    h = color.lstrip("#")
    if len(h) != 6 or any(c not in "0123456789abcdefABCDEF" for c in h):
        raise InvalidInputError(f"colour {color!r} is not of the form '#RRGGBB'")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)


def variant_styles(names: Iterable[str]) -> dict[str, LawStyle]:
    """The style of each variant of a run (:func:`dualarm.style.styles_for`).

    Computed once over all the run's variants, so that two unknown names never share a
    colour and a variant keeps its colour whichever subset the page shows.
    """
    return style.styles_for(names)


def variant_rgb(name: str) -> RGB:
    """The colour of variant ``name``: :func:`dualarm.style.law_style`'s, as RGB 0-255."""
    return hex_rgb(style.law_style(name).color)


GOAL_RGB: RGB = hex_rgb(style.YELLOW)
"""Colour of the goal marker (a translucent ball): Okabe-Ito yellow, the one colour of the
palette that no law uses (not the laws' orange, so the goal is not read as a variant)."""
BRAND_RGB: RGB = hex_rgb(style.BLUE)
"""Accent colour of the page's controls (viser's "brand colour"): Okabe-Ito blue."""


WRIST_FORCE_RGB: RGB = hex_rgb(style.WRIST_FORCE_COLOR)
"""A hand's force on its part (held parts), as in the video."""
CONTACT_FORCE_RGB: RGB = hex_rgb(style.CONTACT_FORCE_COLOR)
"""The contact force between the parts."""

__all__ = ["BRAND_RGB", "CONTACT_FORCE_RGB", "GOAL_RGB", "RGB",
           "WRIST_FORCE_RGB", "hex_rgb", "variant_rgb", "variant_styles"]
