"""Console output at 80 columns (COLUMNS=80, stdout not a terminal): every table the CLI
prints (paper, simulate, robot, sweep) fits, keeps every cell whole (no '…'), and carries
units in its headers; ``dualarm simulate --json`` prints valid JSON only."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from rich.cells import cell_len
from rich.console import Console

from dualarm import cli, tables
from dualarm.experiments import paper
from tests.conftest import run_cli as run

ROOT = Path(__file__).resolve().parents[1]
#: Headers that name a row rather than a quantity.
LABEL_COLUMNS = {"experiment", "law", "QP", "V↓"}


BOX = re.compile("[┃│┏┗┡└━]")


def assert_fits(out: str, width: int = 80) -> None:
    """Table and progress-bar lines fit in ``width``; nothing is cut ('…').

    Message lines (``wrote PATH ...``) are not broken by rich (the terminal wraps them),
    so that paths and numbers stay whole.
    """
    all_lines = out.splitlines()
    lines = [ln for ln in all_lines if BOX.search(ln)]
    assert lines
    for i, ln in enumerate(all_lines):  # a table's title: the lines just above its top
        j = i - 1
        while ln.startswith("┏") and j >= 0 and not BOX.search(all_lines[j]) \
                and not all_lines[j].startswith(("  ", "wrote")):
            lines.append(all_lines[j])
            j -= 1
    for line in lines:
        assert cell_len(line) <= width, line
    assert "…" not in out


def assert_rows_whole(out: str, rows: list[list[str]], keys: int) -> None:
    """Every cell is printed whole on a line that also holds its row's key cells."""
    lines = out.splitlines()
    for r in rows:
        for cell in r[keys:]:
            if cell == "-":
                continue
            pat = re.compile(rf"(?<![\w.+\-\[]){re.escape(cell)}(?![\w.\]])")
            assert any(pat.search(ln) and all(f" {k} " in ln for k in r[:keys])
                       for ln in lines), (r[:keys], cell)


def assert_units(header: list[str]) -> None:
    for h in header:
        assert h in LABEL_COLUMNS or re.search(r"\([^()]+\)$", h), h


@pytest.fixture
def cols80(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "80")


# --- the table splitter ------------------------------------------------------------------


def render(t: object, width: int) -> str:
    con = Console(width=width, file=None, record=True, force_terminal=False)
    with con.capture() as cap:
        con.print(t)
    return cap.get()


def test_fitted_tables_keep_every_cell_whole_at_any_width():
    rng = np.random.default_rng(7)
    for _ in range(40):
        n_cols = int(rng.integers(2, 14))
        width = int(rng.integers(40, 140))
        header = [f"col {j} (unit)" for j in range(n_cols)]
        rows = [[f"name{i}"] + [f"{rng.normal() * 10.0 ** rng.integers(-6, 6):.4g}"
                                for _ in range(n_cols - 1)] for i in range(4)]
        parts = tables.fitted_tables("t", header, rows, width, keys=1)
        text = "".join(render(t, width) for t in parts)
        assert all(cell_len(ln) <= width for ln in text.splitlines())
        assert_fits(text, width)
        assert_rows_whole(text, rows, 1)
        # as few parts as the widths allow: two neighbouring parts would not fit in one
        widths = tables.column_widths(header, rows)
        groups = tables.column_groups(widths, width, 1)
        assert sum(len(g) - 1 for g in groups) == n_cols - 1
        for a, b in zip(groups, groups[1:], strict=False):
            merged = 1 + sum(widths[i] + tables.COLUMN_OVERHEAD for i in a + b[1:])
            assert merged > width


def test_a_wide_console_prints_one_table():
    header = ["law", "a (m)", "b (s)"]
    rows = [["x", "1.5", "2.25"]]
    assert len(tables.fitted_tables("t", header, rows, 200)) == 1
    assert len(tables.fitted_tables("t", header, rows, 14)) == 2


def test_bad_rows_are_refused():
    with pytest.raises(ValueError, match="a row has 1 cells, the header 2"):
        tables.fitted_tables("t", ["a", "b"], [["1"]], 80)
    with pytest.raises(ValueError, match="width >= 1"):
        tables.column_groups([3, 4], 0, 1)


def test_console_width_follows_columns_else_80(monkeypatch):
    assert cli.console_width({"COLUMNS": "97"}) == 97
    monkeypatch.setattr(cli.sys.stdout, "isatty", lambda: False, raising=False)
    assert cli.console_width({"COLUMNS": "x"}) == 80
    assert cli.console_width({}) == 80


# --- every table the CLI prints ----------------------------------------------------------


def test_headers_carry_units():
    from dualarm.experiments import robot as rx
    from dualarm.sweep import summary

    for header in (paper.TABLE_HEADER, rx.TABLE_HEADER, summary.TABLE_HEADER):
        assert_units(header)
    # the paper's position and orientation IAE have their own columns and units
    assert "IAE p (m·s)" in paper.TABLE_HEADER and "IAE ε (s)" in paper.TABLE_HEADER


def test_paper_table_at_80_columns(tmp_path, capsys, cols80):
    code, out, err = run(capsys, "paper", "--no-figures", "--out", str(tmp_path))
    assert code == 0, err
    assert_fits(out)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    rows = paper.table_rows(metrics)
    assert_rows_whole(out, rows, 2)
    assert "(continued)" in out  # ten columns do not fit in 80
    assert "integrating the runs" in out  # the progress bar
    assert (tmp_path / "table.md").read_text() in (ROOT / "docs/guide/taskspace.md").read_text()


def test_paper_table_on_a_wide_console_is_one_table(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    code, out, _ = run(capsys, "paper", "--no-figures", "--out", str(tmp_path))
    assert code == 0 and "(continued)" not in out and "…" not in out


def test_simulate_prints_a_table_and_json_on_request(tmp_path, capsys, cols80):
    toml = str(ROOT / "examples" / "shears_periodic.toml")  # a long title
    code, out, err = run(capsys, "simulate", toml, "--out", str(tmp_path / "a"))
    assert code == 0, err
    assert_fits(out)
    metrics = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert_rows_whole(out, [paper.metric_row("frames", "barrier", metrics)], 2)
    assert {p.name for p in (tmp_path / "a").iterdir()} >= {"figure.png", "figure.svg"}
    code, out, err = run(capsys, "simulate", toml, "--out", str(tmp_path / "b"), "--json")
    assert code == 0, err
    assert json.loads(out) == metrics  # nothing but the JSON on stdout


def test_simulate_pdf_on_request(tmp_path, capsys, cols80):
    toml = str(ROOT / "examples" / "one_d_barrier.toml")
    code, _, err = run(capsys, "simulate", toml, "--out", str(tmp_path), "--pdf")
    assert code == 0, err
    assert (tmp_path / "figure.pdf").read_bytes().startswith(b"%PDF")


def test_sweep_table_at_80_columns(tmp_path, capsys, cols80):
    pytest.importorskip("pyarrow")
    from dualarm.sweep import summary

    code, out, err = run(capsys, "sweep", str(ROOT / "examples" / "sweep_quick.toml"),
                         "--out", str(tmp_path), "--tasks", "6", "--no-figure")
    assert code == 0, err
    assert_fits(out)
    summ = json.loads((tmp_path / "summary.json").read_text())["summary"]
    assert_rows_whole(out, summary.table_rows(summ, ["law"]), 1)


def test_robot_tables_at_80_columns(tmp_path, capsys, cols80):
    pytest.importorskip("mujoco")
    from dualarm.experiments import robot as rx

    toml = tmp_path / "short.toml"
    toml.write_text('duration = 0.4\nvariants = ["symmetric", "asymmetric"]\n')
    code, out, err = run(capsys, "robot", str(toml), "--out", str(tmp_path / "o"),
                         "--no-figure")
    assert code == 0, err
    assert_fits(out)
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert_rows_whole(out, rx.table_rows(metrics), 1)
    assert "weighted vs hierarchical QP" in out and "hierarchical" in out
    assert "metrics, QP comparison" in out  # the progress bar's last step
    assert "(rad·s)" in out
