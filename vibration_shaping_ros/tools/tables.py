"""Plain-text tables of the commands' reports."""
from __future__ import annotations

from typing import List, Sequence


def text_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> List[str]:
    """Return the lines of a table: the first column left-aligned, the others right-aligned."""
    cells = [list(header)] + [list(row) for row in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
    return ['  '.join(cell.ljust(width) if i == 0 else cell.rjust(width)
                      for i, (cell, width) in enumerate(zip(row, widths))) for row in cells]
