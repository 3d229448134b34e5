"""Every figure of the package follows one style (dualarm.style), read back from the artists.

The figures: the paper's five, ``dualarm simulate``'s, the robot experiment's and a sweep's.
For each: the lines of a law have that law's colour and dash pattern (the same in every
figure), no axes is empty, every axis label ends with a unit in parentheses, legends lie
outside every axes and inside the figure, log axes label decades as math text ``10^k``, and
the arms are named "arm 1"/"arm 2".
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from matplotlib.colors import to_hex
from matplotlib.ticker import LogFormatterSciNotation

from dualarm import plots, style
from dualarm.experiments import paper

UNIT = re.compile(r"\([^()]+\)$")
LABEL_TO_LAW = {s.label: k for k, s in style.LAW_STYLES.items()}


def _dash(ls: Any) -> Any:
    """A comparable dash pattern from a style's line style (matplotlib normalises names)."""
    from matplotlib.lines import Line2D

    line = Line2D([], [], linestyle=ls, lw=1.5)
    return (line.get_linestyle(), tuple(line._unscaled_dash_pattern[1] or ()))


def _law_artists(fig: Any) -> Iterator[tuple[str, str, Any, str]]:
    """(law, colour, dash or None, kind) of every labelled data artist of ``fig``."""
    for ax in fig.axes:
        for line in ax.get_lines():
            law = LABEL_TO_LAW.get(line.get_label())
            if law is not None:
                yield law, to_hex(line.get_color()), (
                    line.get_linestyle(), tuple(line._unscaled_dash_pattern[1] or ())), "line"
        for patch in ax.patches:
            law = LABEL_TO_LAW.get(patch.get_label())
            if law is not None:
                yield law, to_hex(patch.get_edgecolor()), None, "patch"
        for coll in ax.collections:
            law = LABEL_TO_LAW.get(coll.get_label())
            if law is not None:
                yield law, to_hex(coll.get_facecolor()[0]), None, "collection"


def _has_data(ax: Any) -> bool:
    lines = [ln for ln in ax.get_lines() if np.asarray(ln.get_xdata()).size > 1]
    return bool(lines or ax.patches or any(len(c.get_offsets()) for c in ax.collections))


def _legends(fig: Any) -> list[Any]:
    return list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]


# --- the figures -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_figures() -> dict[str, Any]:
    runs = paper.run_all()
    return {job[0]: paper.build_figure(job) for job in paper.figure_jobs(runs)}


@pytest.fixture(scope="module")
def simulate_figure() -> Any:
    from dualarm.experiments import scenarios as S
    from dualarm.sim import simulate_rk4

    tr = simulate_rk4(S.pose("barrier"), 1e-3, 1e-3)
    return plots.figure({"barrier": tr}, plots.PANELS_POSE, "pose barrier")


@pytest.fixture(scope="module")
def sweep_figure() -> Any:
    pa = pytest.importorskip("pyarrow")
    from dualarm.sweep.summary import build_figure

    rng = np.random.default_rng(3)
    laws = ["symmetric", "asymmetric", "barrier", "master-slave"]
    n = 30
    rows: dict[str, list[Any]] = {"law": [], "task_id": [], "position_iae": [], "c_p0": []}
    for law in laws:
        rows["law"] += [law] * n
        rows["task_id"] += list(range(n))
        rows["position_iae"] += list(rng.uniform(0.1, 1.0, n))
        rows["c_p0"] += list(rng.uniform(-2.0, 0.2, n))
    return build_figure(pa.table(rows), ["law"])


@pytest.fixture(scope="module")
def robot_figure(tmp_path_factory: pytest.TempPathFactory) -> Any:
    pytest.importorskip("mujoco")
    from dualarm.experiments import robot as rx
    from dualarm.experiments.robot.figure import build_figure

    cfg = rx.parse_experiment({**rx.builtin_experiment("default").model_dump(),
                               "duration": 0.4,
                               "variants": ["symmetric", "constant", "asymmetric", "barrier"]})
    res = rx.run_experiment(cfg, tmp_path_factory.mktemp("robot"), figure=False)
    return build_figure(res.setup, res.records)


@pytest.fixture(scope="module")
def figures(paper_figures, simulate_figure, sweep_figure, robot_figure) -> dict[str, Any]:
    figs = {**paper_figures, "simulate": simulate_figure, "sweep": sweep_figure,
            "robot": robot_figure}
    for fig in figs.values():
        fig.canvas.draw()  # tick labels and legend extents exist once drawn
    return figs


# --- the checks --------------------------------------------------------------------------


def test_a_law_has_one_colour_and_dash_pattern_in_every_figure(figures):
    seen: dict[str, set[str]] = {}
    for name, fig in figures.items():
        found = list(_law_artists(fig))
        if not name.startswith("fig_damping"):  # a gain sweep of one law: shades
            assert len({law for law, *_ in found}) >= (1 if name == "simulate" else 2), name
        for law, color, dash, kind in found:
            st = style.LAW_STYLES[law]
            assert color == to_hex(st.color), (name, law, kind, color)
            if dash is not None:
                assert dash == _dash(st.linestyle), (name, law)
            seen.setdefault(law, set()).add(name)
    # the paper's four laws are in the paper, simulate, sweep and robot figures alike
    for law in ("symmetric", "constant", "asymmetric", "barrier"):
        assert {"fig_pose", "robot"} <= seen[law], law
    assert {"fig_one_d", "fig_planar", "fig_pose", "simulate", "sweep", "robot"} <= set(
        n for names in seen.values() for n in names)


def test_the_damping_figures_shade_their_law(figures):
    for law in ("asymmetric", "barrier"):
        fig = figures[f"fig_damping_{law}"]
        colors = [to_hex(ln.get_color()) for ln in fig.axes[0].get_lines()]
        assert colors == [c.lower() for c in style.shades(law, 5)]


def test_no_axes_is_empty(figures):
    for name, fig in figures.items():
        assert fig.axes, name
        for ax in fig.axes:
            assert ax.get_visible() and _has_data(ax), (name, ax.get_ylabel())


def test_every_axis_label_ends_with_a_unit(figures):
    for name, fig in figures.items():
        for ax in fig.axes:
            for label in (ax.get_xlabel(), ax.get_ylabel()):
                assert UNIT.search(label), (name, label)


def test_legends_lie_outside_every_axes_and_inside_the_figure(figures):
    for name, fig in figures.items():
        legends = _legends(fig)
        assert legends, name
        renderer = fig.canvas.get_renderer()
        fig_box = fig.bbox
        for leg in legends:
            box = leg.get_window_extent(renderer)
            assert (box.x0 >= fig_box.x0 - 1 and box.x1 <= fig_box.x1 + 1
                    and box.y0 >= fig_box.y0 - 1 and box.y1 <= fig_box.y1 + 1), name
            for ax in fig.axes:
                assert not box.overlaps(ax.get_window_extent(renderer)), (name, ax.get_ylabel())
            title = fig._suptitle
            if title is not None:
                assert not box.overlaps(title.get_window_extent(renderer)), name


def test_legends_cover_no_data_point(figures):
    """Also checked point by point: no plotted vertex falls inside a legend."""
    for name, fig in figures.items():
        renderer = fig.canvas.get_renderer()
        boxes = [leg.get_window_extent(renderer) for leg in _legends(fig)]
        for ax in fig.axes:
            for line in ax.get_lines():
                xy = line.get_transform().transform(np.asarray(line.get_xydata()))
                for box in boxes:
                    inside = ((xy[:, 0] > box.x0) & (xy[:, 0] < box.x1)
                              & (xy[:, 1] > box.y0) & (xy[:, 1] < box.y1))
                    assert not inside.any(), (name, line.get_label())


def test_log_axes_label_decades_as_math_text(figures):
    n_log = 0
    for name, fig in figures.items():
        for ax in fig.axes:
            if ax.get_yscale() != "log":
                continue
            n_log += 1
            assert isinstance(ax.yaxis.get_major_formatter(), LogFormatterSciNotation), name
            texts = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
            assert texts and all(re.fullmatch(r"\$\\mathdefault\{10\^\{-?\d+\}\}\$", t)
                                 for t in texts), (name, texts)
    assert n_log >= 6  # pose V, the point figures' log error, robot relative errors and V


def test_arms_are_arm_1_and_arm_2(figures):
    fig = figures["robot"]
    texts = [t.get_text() for leg in _legends(fig) for t in leg.get_texts()]
    texts += [fig._suptitle.get_text()] + [ax.get_ylabel() for ax in fig.axes]
    assert "arm 1" in texts and "arm 2" in texts
    assert not any(re.search(r"\b(left|right)_", t) for t in texts)


def test_the_planar_figure_has_no_empty_sixth_panel(figures):
    fig = figures["fig_planar"]
    assert len(fig.axes) == 6 and all(_has_data(ax) for ax in fig.axes)
    path = fig.axes[5]
    assert path.get_xlabel().endswith("(m)") and path.get_ylabel().endswith("(m)")


# --- the style module and the files ------------------------------------------------------


def test_law_style_resolves_aliases_and_is_stable_for_unknown_names():
    assert style.law_style("master-slave") == style.LAW_STYLES["constant"]
    assert style.law_style(" Barrier ") == style.LAW_STYLES["barrier"]
    other = style.law_style("my law")
    assert other == style.law_style("my law") and other.label == "my law"
    assert other.color in style.FALLBACK_COLORS
    colors = [s.color for s in style.LAW_STYLES.values()]
    assert len(set(colors)) == len(colors)  # one colour per law


def test_unknown_names_in_one_figure_get_different_colours():
    names = [f"run {i}" for i in range(len(style.FALLBACK_COLORS))] + ["barrier"]
    sts = style.styles_for(names)
    assert len({s.color for s in sts.values()}) == len(names)
    assert sts["barrier"] == style.LAW_STYLES["barrier"]


def test_shades_run_dark_to_light():
    from matplotlib.colors import to_rgb

    sh = style.shades("asymmetric", 5)
    lum = [sum(to_rgb(c)) for c in sh]
    assert lum == sorted(lum) and len(set(sh)) == 5
    with pytest.raises(ValueError, match="n >= 1"):
        style.shades("asymmetric", 0)


def test_save_writes_png_svg_and_pdf_on_request(tmp_path):
    from dualarm.errors import DualArmError

    fig = plots.plt.figure()
    fig.add_subplot().plot([0, 1], [0, 1])
    files = plots.save(fig, tmp_path / "f")
    assert sorted(p.name for p in files) == ["f.png", "f.svg"]
    fig = plots.plt.figure()
    fig.add_subplot().plot([0, 1], [0, 1])
    files = plots.save(fig, tmp_path / "g", style.formats_with(True))
    assert sorted(p.name for p in files) == ["g.pdf", "g.png", "g.svg"]
    assert (tmp_path / "g.pdf").read_bytes().startswith(b"%PDF")
    with pytest.raises(DualArmError, match="png, svg, pdf"):
        plots.save(plots.plt.figure(), tmp_path / "h", ("jpg",))


def _log_figure() -> Any:
    fig = plots.plt.figure(figsize=(4, 3))
    ax = fig.add_subplot()
    t = np.linspace(0.0, 5.0, 50)
    ax.semilogy(t, np.exp(-3.0 * t))
    ax.yaxis.set_major_formatter(LogFormatterSciNotation())
    ax.set_title(r"$\alpha_p \, \sqrt{x}$")  # real math: every fontset draws it differently
    return fig


def _saved_bytes(tmp_path: Any, name: str, shared: bool) -> dict[str, bytes]:
    fig = _log_figure()
    stem = tmp_path / name
    if shared:
        plots.save(fig, stem)
    else:
        plots._save_formats(fig, stem, ("png", "svg"))
        plots.plt.close(fig)
    return {f: (tmp_path / f"{name}.{f}").read_bytes() for f in ("png", "svg")}


def test_the_shared_math_text_cache_leaves_the_files_byte_identical(tmp_path, monkeypatch):
    import matplotlib
    from matplotlib import mathtext

    monkeypatch.setenv("SOURCE_DATE_EPOCH", "0")  # no date in the SVG
    original = mathtext.MathTextParser._parse_cached
    plots._MATHTEXT.clear()
    with matplotlib.rc_context({"svg.hashsalt": "dualarm"}):
        plain = _saved_bytes(tmp_path, "plain", shared=False)
        assert not plots._MATHTEXT  # matplotlib's own per-renderer cache only
        first = _saved_bytes(tmp_path, "first", shared=True)
        parsed = len(plots._MATHTEXT)
        assert parsed >= 4  # the decades, for the raster and the vector output
        again = _saved_bytes(tmp_path, "again", shared=True)
        assert len(plots._MATHTEXT) == parsed  # the second figure parsed nothing new
        assert first == plain and again == plain
        # a different fontset is a different parse, not the cached one
        with matplotlib.rc_context({"mathtext.fontset": "cm"}):
            cm_plain = _saved_bytes(tmp_path, "cm_plain", shared=False)
            cm_shared = _saved_bytes(tmp_path, "cm_shared", shared=True)
        assert cm_plain["png"] != plain["png"]  # the check below can fail
        assert cm_shared == cm_plain
        # nor is a different font behind the generic family
        with matplotlib.rc_context({"font.sans-serif": ["DejaVu Serif"]}):
            serif_plain = _saved_bytes(tmp_path, "serif_plain", shared=False)
            serif_shared = _saved_bytes(tmp_path, "serif_shared", shared=True)
        assert serif_plain["png"] != plain["png"]
        assert serif_shared == serif_plain
    assert mathtext.MathTextParser._parse_cached is original  # the patch is taken away


def test_an_error_inside_the_block_restores_matplotlib():
    from matplotlib import mathtext

    original = mathtext.MathTextParser._parse_cached
    with pytest.raises(RuntimeError, match="inside"):
        with plots.shared_mathtext():
            assert mathtext.MathTextParser._parse_cached is not original
            raise RuntimeError("inside")
    assert mathtext.MathTextParser._parse_cached is original
    assert plots._MATHTEXT_STATE == {"depth": 0, "saved": None}


def test_an_unknown_matplotlib_parse_is_left_alone(monkeypatch):
    from matplotlib import mathtext

    def other(self, text, dpi):  # not (self, s, dpi, prop, ...)
        return None

    other.__wrapped__ = other
    monkeypatch.setattr(mathtext.MathTextParser, "_parse_cached", other)
    with plots.shared_mathtext():
        assert mathtext.MathTextParser._parse_cached is other
    monkeypatch.setattr(mathtext.MathTextParser, "_parse_cached", lambda self: None)
    with plots.shared_mathtext():  # no __wrapped__ at all
        assert not hasattr(mathtext.MathTextParser._parse_cached, "__wrapped__")
    assert plots._MATHTEXT_STATE["depth"] == 0


def test_nested_math_text_blocks_restore_matplotlib_once(tmp_path):
    from matplotlib import mathtext

    original = mathtext.MathTextParser._parse_cached
    with plots.shared_mathtext():
        patched = mathtext.MathTextParser._parse_cached
        assert patched is not original
        with plots.shared_mathtext():
            assert mathtext.MathTextParser._parse_cached is patched
        assert mathtext.MathTextParser._parse_cached is patched
    assert mathtext.MathTextParser._parse_cached is original


def _cache_size_in_child(conn: Any) -> None:
    conn.send(len(plots._MATHTEXT))
    conn.close()


def test_a_forked_child_starts_with_an_empty_math_text_cache(tmp_path):
    import multiprocessing as mp

    if "fork" not in mp.get_all_start_methods():
        pytest.skip("no fork on this platform")
    plots.save(_log_figure(), tmp_path / "f")
    assert plots._MATHTEXT  # the parent keeps its parses
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_cache_size_in_child, args=(child,))
    proc.start()
    assert parent.recv() == 0  # no font objects shared through the fork
    proc.join(10)
    assert proc.exitcode == 0



def test_a_child_forked_inside_a_block_is_restored_and_keeps_its_count():
    """The child leaves the parent's block too: its count stays at 0, a new block works."""
    import os

    from matplotlib import mathtext

    if not hasattr(os, "fork"):
        pytest.skip("no fork on this platform")
    original = mathtext.MathTextParser._parse_cached
    read, write = os.pipe()
    with plots.shared_mathtext():
        pid = os.fork()
        # the child runs the rest of the block, then a block of its own
        restored = pid == 0 and mathtext.MathTextParser._parse_cached is original
    if pid == 0:
        try:
            after = plots._MATHTEXT_STATE["depth"]
            with plots.shared_mathtext():
                again = mathtext.MathTextParser._parse_cached is not original
            ok = (restored and after == 0 and again
                  and mathtext.MathTextParser._parse_cached is original)
            os.write(write, b"1" if ok else b"0")
        finally:
            os._exit(0)
    os.close(write)
    answer = os.read(read, 1)
    os.close(read)
    os.waitpid(pid, 0)
    assert answer == b"1"
    assert mathtext.MathTextParser._parse_cached is original
    assert plots._MATHTEXT_STATE["depth"] == 0
