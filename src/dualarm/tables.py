"""Console tables that fit the terminal without cutting a number.

A table wider than the console is split into several tables, one under the other, each
repeating the key columns (e.g. experiment and law) and taking as many of the remaining
columns, in order, as fit. Cells never wrap or shorten (a number is printed whole or not in
that part); headers may wrap at their spaces (columns widen to one-line headers, the cheapest
first, while the width allows). In a continuation part, rows whose cells there
are all ``-`` (no such channel) are left out.

Width (characters) of a part: ``sum(w_i) + 3 n + 1`` for ``n`` columns of content widths
``w_i`` (one space of padding each side and one border per column, plus the last border).
"""

from __future__ import annotations

from collections.abc import Sequence

from rich.cells import cell_len
from rich.table import Table

from dualarm.errors import InvalidInputError

COLUMN_OVERHEAD = 3
"""Characters a column adds besides its content (padding and border)."""
EMPTY = "-"


def column_widths(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[int]:
    """Smallest content width of each column: its longest cell, or header word if longer."""
    widths = []
    for i, h in enumerate(header):
        cells = [cell_len(r[i]) for r in rows]
        words = [cell_len(w) for w in h.split()] or [0]
        widths.append(max([*cells, *words]))
    return widths


def column_groups(widths: Sequence[int], width: int, keys: int) -> list[list[int]]:
    """Column indices of each part: the ``keys`` first columns, then what fits in ``width``.

    Every non-key column is in exactly one part, in order; a part holds at least one
    non-key column even if it is then wider than ``width`` (it cannot be split further).
    """
    if width < 1 or not 0 <= keys <= len(widths):
        raise InvalidInputError(f"column_groups needs width >= 1 and 0 <= keys <= "
                                f"{len(widths)}, got width={width}, keys={keys}")
    base = 1 + sum(w + COLUMN_OVERHEAD for w in widths[:keys])
    groups: list[list[int]] = []
    current: list[int] = []
    used = base
    for i in range(keys, len(widths)):
        need = widths[i] + COLUMN_OVERHEAD
        if current and used + need > width:
            groups.append(current)
            current, used = [], base
        current.append(i)
        used += need
    if current or not groups:
        groups.append(current)
    return [list(range(keys)) + g for g in groups]


def fitted_tables(title: str, header: Sequence[str], rows: Sequence[Sequence[str]],
                  width: int, keys: int = 1) -> list[Table]:
    """``rich`` tables showing every cell of ``rows`` whole, each at most ``width`` wide.

    Args:
        title: title of the first part (later parts: ``title (continued)``).
        header: column headers (units in parentheses).
        rows: cells as strings, ``len(header)`` per row.
        width: console width in characters.
        keys: leading columns repeated in every part.
    """
    bad = [r for r in rows if len(r) != len(header)]
    if bad:
        raise InvalidInputError(f"table {title!r}: a row has {len(bad[0])} cells, the header "
                                f"{len(header)}")
    widths = column_widths(header, rows)
    full = [max(w, cell_len(h)) for w, h in zip(widths, header, strict=True)]
    tables = []
    for n, cols in enumerate(column_groups(widths, width, keys)):
        part_rows = [r for r in rows
                     if n == 0 or any(r[i] != EMPTY for i in cols[keys:])]
        if not part_rows:
            continue
        # the space left gives one-line headers, the cheapest first
        spare = width - 1 - sum(widths[i] + COLUMN_OVERHEAD for i in cols)
        grown = {i: widths[i] for i in cols}
        for i in sorted(cols, key=lambda i: full[i] - widths[i]):
            if full[i] - widths[i] <= spare:
                spare -= full[i] - widths[i]
                grown[i] = full[i]
        for i in cols:  # then what is left, to the first columns still wrapped
            add = min(spare, full[i] - grown[i])
            grown[i] += add
            spare -= add
        t = Table(title=title if n == 0 else f"{title} (continued)", expand=False)
        for i in cols:
            t.add_column(header[i], width=grown[i], no_wrap=False, overflow="fold",
                         justify="left" if i < keys else "right")
        for r in part_rows:
            t.add_row(*(r[i] for i in cols))
        tables.append(t)
    return tables


__all__ = ["COLUMN_OVERHEAD", "column_groups", "column_widths", "fitted_tables"]
