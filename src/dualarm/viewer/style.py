"""Colours of the viewer: one per variant (Okabe-Ito, colour-blind safe), and of the markers."""

from __future__ import annotations

#: Variant -> RGB (0-255), Okabe-Ito palette.
VARIANT_RGB: dict[str, tuple[int, int, int]] = {
    "symmetric": (0, 114, 178),        # blue
    "constant": (96, 96, 96),          # grey (black in the palette, lightened for 3-D)
    "asymmetric": (213, 94, 0),        # vermillion
    "barrier": (0, 158, 115),          # bluish green
    "qp": (204, 121, 167),             # reddish purple
    "manipulability": (230, 159, 0),   # orange
}
#: Colour of the goal marker.
GOAL_RGB = (235, 185, 0)  # a deep yellow (readable on the light floor)


def variant_rgb(name: str) -> tuple[int, int, int]:
    """The colour of ``name`` (an unknown name gets sky blue)."""
    return VARIANT_RGB.get(name, (86, 180, 233))


__all__ = ["GOAL_RGB", "VARIANT_RGB", "variant_rgb"]
