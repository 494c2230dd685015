"""gfopt's matplotlib style for print: journal column widths and fonts that match LaTeX text.

The style file ships beside this module (``gfopt.mplstyle``).  Use it as::

    from gfopt.export.style import print_style, figure_size
    with print_style():
        fig, ax = plt.subplots(figsize=figure_size("column"))
        ...
        save_figure(fig, "fig.pdf")          # vector PDF, fonts embedded

Text is set in Computer Modern (matplotlib's own ``cmr10`` and its ``cm`` math
fonts, the fonts of a pdflatex document) at 8 pt, for figures included at their
natural width: :data:`COLUMN_WIDTH_IN` (one column) or :data:`PAGE_WIDTH_IN`
(two columns).  Each line of the property cycle has its own colour and dash
pattern, ordered dark to light, so that lines stay apart in greyscale print.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

__all__ = ["COLUMN_WIDTH_IN", "PAGE_WIDTH_IN", "STYLE_PATH", "figure_size", "print_style"]

#: One journal column, inches.
COLUMN_WIDTH_IN = 3.5
#: Two columns (a full page width), inches.
PAGE_WIDTH_IN = 7.0
#: The style file (``matplotlib.style.use(STYLE_PATH)``).
STYLE_PATH = Path(str(resources.files("gfopt.export.style").joinpath("gfopt.mplstyle")))


def figure_size(width: str | float = "column", aspect: float = 0.7) -> tuple[float, float]:
    """``(width, height)`` in inches: `width` is ``"column"``, ``"page"`` or inches;
    the height is `aspect` times the width."""
    inches = {"column": COLUMN_WIDTH_IN, "page": PAGE_WIDTH_IN}.get(width, width)
    if isinstance(inches, str):
        raise ValueError(f"width must be 'column', 'page' or a number, got {width!r}")
    return float(inches), float(inches) * aspect


@contextlib.contextmanager
def print_style() -> Iterator[None]:
    """Apply gfopt's print style inside a ``with`` block (matplotlib's settings return after)."""
    import logging

    import matplotlib.style

    # fontTools, embedding matplotlib's cmr10, warns about the font's 1970s timestamps.
    fonttools = logging.getLogger("fontTools")
    level = fonttools.level
    fonttools.setLevel(logging.ERROR)
    try:
        with matplotlib.style.context(str(STYLE_PATH)):
            yield
    finally:
        fonttools.setLevel(level)
