"""Reading the numeric CSV files gfopt takes (trajectories, calibration recordings).

What every such reader says the same way: a file that is missing or cannot be
read, a row with the wrong number of fields, a cell that is not a number.  Each
is a one-line :class:`~gfopt.errors.FormatError` naming the file (and line).
Pure Python: the readers build their arrays themselves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from gfopt.errors import FormatError

__all__ = ["parse_row", "read_text"]


def read_text(path: Path, *, missing: str, unreadable: str) -> str:
    """The UTF-8 text of `path`.

    Raises:
        FormatError: `missing` when there is no such file; ``unreadable (reason)``
            when it cannot be read or is not UTF-8.
    """
    where = str(path)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FormatError(missing, where=where) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(f"{unreadable} ({exc})", where=where) from None


def parse_row(
    cells: Sequence[str], names: Sequence[str], where: str, *, finite: bool = False
) -> list[float]:
    """The numbers of one row, cell by cell in the order of `names` (the header).

    Args:
        cells: the row's fields.  names: the header's column names.
        where: ``file:line``, for the message.
        finite: also refuse an infinite or NaN value (at the first such cell).

    Raises:
        FormatError: a row with another number of fields than the header, or the
            first cell that is not a number (or, with `finite`, not finite),
            naming its column.
    """
    if len(cells) != len(names):
        raise FormatError(f"has {len(cells)} fields, the header has {len(names)}", where=where)
    row = []
    for name, cell in zip(names, cells):
        try:
            value = float(cell)
        except ValueError:
            raise FormatError(
                f"column {name}: {cell.strip()!r} is not a number", where=where
            ) from None
        if finite and not math.isfinite(value):
            raise FormatError(f"column {name}: value is not finite", where=where)
        row.append(value)
    return row
