"""Matplotlib figures of task-space runs (errors, cooperation parameters, V).

Every figure of the package is drawn with the helpers here and the styles of
:mod:`dualarm.style`: one colour and dash pattern per law, the legend in a strip between the
title and the axes (never over data), units on every axis label, log decades in math text
(``10^k``), files written atomically as PNG and SVG (PDF on request).
"""

from __future__ import annotations

import contextlib
import io
import os
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
matplotlib.rcParams["svg.fonttype"] = "none"  # text stays text: smaller, faster SVG
matplotlib.rcParams["pdf.fonttype"] = 42  # TrueType in PDF: editable text
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import ticker  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from dualarm.io import atomic_write  # noqa: E402
from dualarm.style import (  # noqa: E402
    FORMATS,
    LawStyle,
    check_formats,
    law_style,
    styles_for,
)

if TYPE_CHECKING:
    from dualarm.sim import Trajectory

# (attribute or callable, y label with unit, log scale)
Panel = tuple[str, str, bool]
PathPanel = tuple[str, str, Mapping[str, tuple[np.ndarray, np.ndarray]],
                  tuple[float, float] | None]
"""An x-y panel: (x label, y label, {run: (x, y)}, a point to mark (the goal) or None)."""

DPI = 110
"""Resolution of the PNG files (dots per inch)."""
MAX_POINTS = 800  # per plotted line; the runs are sampled every millisecond
TIME_LABEL = "time (s)"
V_LABEL = "Lyapunov function V"

# Plain-text labels (Unicode): mathtext parsing costs about a third of the render time;
# only the log-axis decades are math text.
PANELS_POINTS: tuple[Panel, ...] = (
    ("error_p", "‖p_d − p_a‖ (m)", False),
    ("error_p", "‖p_d − p_a‖, log scale (m)", True),
    ("alpha_p", "α_p (-)", False),
)
PANELS_POSE: tuple[Panel, ...] = (
    ("error_p", "‖p_d − p_a‖ (m)", False),
    ("error_w", "‖ε_e‖ of Q_d Q_a⁻¹ (-)", False),
    ("angle", "orientation error angle (rad)", False),
    ("alpha_p", "α_p (-)", False),
    ("alpha_w", "α_ω (-)", False),
    ("V", V_LABEL + ", log (SI units)", True),
)


def style_axes(ax: Axes, xlabel: str, ylabel: str, log: bool = False) -> None:
    """Labels, grid and ticks of one panel; ``log``: a log y axis labelled ``10^k``.

    Few ticks and no minor ones: creating tick artists dominates the drawing time.
    """
    ax.xaxis.set_major_locator(ticker.MaxNLocator(6))
    if log:
        ax.set_yscale("log")
        ax.yaxis.set_major_locator(ticker.LogLocator(numticks=6))
        ax.yaxis.set_major_formatter(ticker.LogFormatterSciNotation())
        ax.yaxis.set_minor_locator(ticker.NullLocator())
    else:
        ax.yaxis.set_major_locator(ticker.MaxNLocator(5))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def line_kwargs(st: LawStyle, lw: float = 1.5) -> dict[str, Any]:
    """``plot`` keyword arguments of a law style (colour, dashes, width, label)."""
    return {"color": st.color, "linestyle": st.linestyle, "lw": lw, "label": st.label}


def legend_strip(fig: plt.Figure, handles: Sequence[Any], labels: Sequence[str],
                 top: float, ncol: int) -> Any:
    """A frameless legend centred in the figure, its top ``top`` (figure fraction)."""
    return fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, top),
                      ncol=max(1, ncol), frameon=False, fontsize=9, handlelength=3.0,
                      columnspacing=1.8)


def legend_rows(n: int, width: float, per_entry: float = 2.4) -> tuple[int, int]:
    """``(columns, rows)`` of a legend strip of ``n`` entries on a ``width``-inch figure."""
    ncol = max(1, min(n, int(width // per_entry)))
    return ncol, int(np.ceil(n / ncol)) if n else 0


def law_handles(names: Iterable[str], styles: Mapping[str, LawStyle] | None = None,
                lw: float = 1.8, markers: bool = False) -> tuple[list[Line2D], list[str]]:
    """Legend proxies (line samples, with the law's marker if ``markers``) of ``names``."""
    sts = [(styles or {}).get(n) or law_style(n) for n in names]
    return ([Line2D([], [], color=s.color, linestyle=s.linestyle,  # type: ignore[arg-type]
                    lw=lw, marker=s.marker if markers else None, ms=5) for s in sts],
            [s.label for s in sts])


def figure(
    runs: Mapping[str, Trajectory],
    panels: Sequence[Panel],
    title: str,
    extra: Mapping[str, tuple[str, Mapping[str, np.ndarray]]] | None = None,
    styles: Mapping[str, LawStyle] | None = None,
    path: PathPanel | None = None,
) -> plt.Figure:
    """One subplot per panel (time on x, s), one line per run, a legend strip under the title.

    Args:
        runs: trajectories keyed by law name (styled by :func:`dualarm.style.law_style`)
            or by any name given in ``styles``.
        panels: ``(Trajectory attribute, y label with unit, log y)`` per panel.
        title: the figure title.
        extra: further time panels, ``{key: (y label, {run: y})}``.
        styles: styles of run names that are not law names (e.g. a gain sweep of one law).
        path: an x-y panel after the time panels (e.g. the path of the absolute point).
    """
    items = list(panels) + [(k, v[0], False) for k, v in (extra or {}).items()]
    n_axes = len(items) + (path is not None)
    ncol = min(3, n_axes)
    nrow = int(np.ceil(n_axes / ncol))
    width = 4.6 * ncol
    lcol, lrows = legend_rows(len(runs), width)
    head = 0.55 + 0.3 * lrows  # title and legend strip (in)
    height = 2.7 * nrow + head + 0.25
    fig, axes = plt.subplots(nrow, ncol, figsize=(width, height), squeeze=False)
    sts = {**styles_for(runs), **{n: st for n, st in (styles or {}).items() if n in runs}}
    for ax, (key, label, log) in zip(axes.flat, items, strict=False):
        for name, tr in runs.items():
            y = extra[key][1].get(name) if extra and key in extra else getattr(tr, key)
            if y is None:
                continue
            step = max(1, len(tr.t) // MAX_POINTS)
            ax.plot(tr.t[::step], np.asarray(y)[::step], **line_kwargs(sts[name], 1.4))
        style_axes(ax, TIME_LABEL, label, log)
    if path is not None:
        ax = axes.flat[len(items)]
        xlabel, ylabel, xy, goal = path
        for name, (x, y) in xy.items():
            step = max(1, len(x) // MAX_POINTS)
            ax.plot(np.asarray(x)[::step], np.asarray(y)[::step], **line_kwargs(sts[name], 1.4))
        if goal is not None:
            ax.plot([goal[0]], [goal[1]], marker="*", ms=11, color="k", ls="none",
                    label="goal p_d")
            ax.annotate("goal p_d", goal, xytext=(-7, 7), textcoords="offset points",
                        fontsize=8, ha="right")
        style_axes(ax, xlabel, ylabel)
        ax.set_aspect("equal", adjustable="datalim")
    for ax in list(axes.flat)[n_axes:]:
        fig.delaxes(ax)  # never an empty panel (the grid is filled row by row)
    handles, labels = law_handles(runs, sts)
    legend_strip(fig, handles, labels, 1 - 0.42 / height, lcol)
    fig.suptitle(title, y=1 - 0.08 / height, va="top")
    # fixed margins: tight_layout costs about as much as drawing the figure
    fig.subplots_adjust(left=0.75 / width, right=1 - 0.15 / width, bottom=0.55 / height,
                        top=1 - head / height, wspace=0.33, hspace=0.5)
    return fig


def _writer(data: bytes) -> Callable[[IO[bytes]], object]:
    return lambda f: f.write(data)


def save(fig: plt.Figure, stem: str | Path, formats: Sequence[str] = FORMATS) -> list[Path]:
    """Save ``fig`` atomically as ``stem.png`` / ``stem.svg`` (and ``.pdf``) and close it."""
    try:
        return _save_all(fig, stem, check_formats(formats))
    finally:
        plt.close(fig)


MATHTEXT_CACHE_SIZE = 512
"""Parsed math-text strings kept by :func:`shared_mathtext` (cleared when full)."""

_MATHTEXT: dict[tuple[Any, ...], Any] = {}
_MATHTEXT_LOCK = threading.Lock()
_MATHTEXT_STATE: dict[str, Any] = {"depth": 0, "saved": None}
"""How many :func:`shared_mathtext` blocks are open, and matplotlib's method they replaced."""
_MATHTEXT_PARAMS = tuple(k for k in matplotlib.rcParams
                         if k.startswith(("mathtext.", "font.", "text.")))
"""Settings a parse may read besides its arguments: the fontset, the fonts behind the
generic families (``font.sans-serif``, ...), hinting and antialiasing (read inside the
parse by older matplotlib)."""
_PARSE_ARGS = ("self", "s", "dpi", "prop")
"""The leading parameters of the uncached parse this memo was written against."""


def _setting(value: Any) -> Any:
    """A hashable form of an rc value (font lists are lists)."""
    return tuple(value) if isinstance(value, list) else value


def _shared_parse(inner: Callable[..., Any]) -> Callable[..., Any]:
    """``inner`` (matplotlib's uncached parse) memoised per process, not per parser."""

    def parse(self: Any, s: str, dpi: float, prop: Any, *args: Any, **kwargs: Any) -> Any:
        key = (type(self), getattr(self, "_output_type", None), threading.get_ident(), s,
               dpi, prop, args, tuple(sorted(kwargs.items())),
               tuple(_setting(matplotlib.rcParams[k]) for k in _MATHTEXT_PARAMS))
        hit = _MATHTEXT.get(key)
        if hit is None:
            hit = inner(self, s, dpi, prop, *args, **kwargs)
            if len(_MATHTEXT) >= MATHTEXT_CACHE_SIZE:
                _MATHTEXT.clear()
            _MATHTEXT[key] = hit
        return hit

    parse.__wrapped__ = inner  # type: ignore[attr-defined]
    return parse


def _uncached_parse(cls: Any) -> Callable[..., Any] | None:
    """The function under ``cls._parse_cached`` if it has the expected parameters, else None."""
    import inspect

    inner = getattr(getattr(cls, "_parse_cached", None), "__wrapped__", None)
    if inner is None:
        return None
    try:
        names = tuple(inspect.signature(inner).parameters)
    except (TypeError, ValueError):
        return None
    return inner if names[:len(_PARSE_ARGS)] == _PARSE_ARGS else None


_INHERITED = object()
"""Saved in place of a ``_parse_cached`` the class inherits (restored by deleting ours)."""


def _restore(cls: Any) -> None:
    """Put matplotlib's own parse back on ``cls``; no block is open after."""
    saved = _MATHTEXT_STATE["saved"]
    if saved is _INHERITED:
        delattr(cls, "_parse_cached")
    else:
        setattr(cls, "_parse_cached", saved)  # noqa: B010
    _MATHTEXT_STATE.update(depth=0, saved=None)


@contextlib.contextmanager
def shared_mathtext() -> Iterator[None]:
    """One math-text parse memo for every renderer of this process while the block runs.

    Matplotlib memoises a math-text parse per parser object, and every renderer (each
    ``savefig``: one per figure and format) makes its own parser, so the same log decade
    ``10^{-2}`` is parsed again for every figure and format: about a third of the paper's
    figure time. Inside this block the parse is memoised by the key matplotlib's own
    cache uses apart from the parser object (string, dpi, font, options), plus the
    parser's class and output type, the thread (matplotlib gives each thread its own font
    objects) and every ``mathtext.*``, ``font.*`` and ``text.*`` setting (a changed
    fontset, fallback font list or hinting is parsed anew). The figures are the same to the
    byte (tested, also across a change of fontset and of font list). Nested and concurrent
    blocks share one patch, taken away when the last ends, also on an error. Where
    matplotlib's parse is not the one this was written against (no ``_parse_cached``
    wrapping a function of ``(self, s, dpi, prop, ...)``), it does nothing.
    """
    from matplotlib import mathtext

    cls = mathtext.MathTextParser
    with _MATHTEXT_LOCK:
        open_ = _MATHTEXT_STATE["depth"] > 0
        inner = None if open_ else _uncached_parse(cls)
        if inner is not None:
            _MATHTEXT_STATE["saved"] = cls.__dict__.get("_parse_cached", _INHERITED)
            setattr(cls, "_parse_cached", _shared_parse(inner))  # noqa: B010
        patched = open_ or inner is not None
        if patched:
            _MATHTEXT_STATE["depth"] += 1
    try:
        yield
    finally:
        # (depth 0 here: this process was forked inside the block and has restored already)
        if patched and _MATHTEXT_STATE["depth"] > 0:
            with _MATHTEXT_LOCK:
                _MATHTEXT_STATE["depth"] -= 1
                if _MATHTEXT_STATE["depth"] == 0:
                    _restore(cls)


def _forget_after_fork() -> None:
    """A forked child starts with an empty memo and no open block.

    A vector parse holds the FreeType font objects it was laid out with, and those read
    their font file through a descriptor the fork shares with the parent: two processes
    reading glyphs through it at once corrupt each other's reads (FreeType's "too many
    hints", met when the paper's figure seed was given parses to hand to its workers).
    Matplotlib drops its own font cache in a forked child for the same reason. A fork
    taken inside a block leaves the child's matplotlib patched; the child restores it.
    """
    global _MATHTEXT_LOCK
    _MATHTEXT.clear()
    _MATHTEXT_LOCK = threading.Lock()  # a lock another thread held at the fork
    if _MATHTEXT_STATE["depth"]:
        from matplotlib import mathtext

        _restore(mathtext.MathTextParser)


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_after_fork)


def warm_mathtext_grammar() -> None:
    """Build matplotlib's math-text grammar now (about 50 ms, once per process).

    The grammar is shared by every parser of the process and built at the first parse. A
    process that forks figure workers afterwards (the paper's figure seed) builds it once
    for all of them. The parse done for it is a raster one (a bitmap, no font object in
    its result) of a throwaway parser, outside :func:`shared_mathtext`'s memo; its fonts
    stay in matplotlib's font cache, which matplotlib empties in a forked child.
    """
    from matplotlib.font_manager import FontProperties
    from matplotlib.mathtext import MathTextParser

    MathTextParser("agg").parse("$x$", 72, FontProperties())


def _save_all(fig: plt.Figure, stem: str | Path, formats: Sequence[str]) -> list[Path]:
    with shared_mathtext():
        return _save_formats(fig, stem, formats)


def _save_formats(fig: plt.Figure, stem: str | Path, formats: Sequence[str]) -> list[Path]:
    out = []
    for fmt in formats:
        buf = io.BytesIO()
        # zlib level 1: PNG encoding at the default level costs a third of a figure's time
        extra: dict[str, Any] = {"pil_kwargs": {"compress_level": 1}} if fmt == "png" else {}
        fig.savefig(buf, format=fmt, dpi=DPI, **extra)
        out.append(atomic_write(Path(f"{stem}.{fmt}"), _writer(buf.getvalue())))
    return out
