"""Records and tables of layouts: plain text, CSV, Markdown, LaTeX and JSON.

:func:`layout_record` is the one place where a layout's published numbers are
assembled (numeric metrics, bound, exact coupling, what the source reports);
the ``catalogue`` and ``show`` commands and the studies print its output.

:func:`format_table` is gfopt's one table writer: records (dicts) and a tuple
of :class:`Column` in, text out.  The catalogue (:func:`format_records`) and
the search's kappa-GDOP front use it.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal

from gfopt.errors import GfoptError
from gfopt.geometry import UNKNOWNS, analyse, sample_observability
from gfopt.layout import Layout

__all__ = [
    "COUPLING_WORDS",
    "LAYOUT_COLUMNS",
    "TABLE_FORMATS",
    "Column",
    "format_records",
    "format_table",
    "layout_record",
]

TABLE_FORMATS = ("table", "csv", "markdown", "latex", "json", "html")

#: How each coupling label (:func:`gfopt.geometry.coupling_label`) reads in a table.
COUPLING_WORDS = {
    "none": "non-recursive",
    "linear": "linear part recursive",
    "angular": "angular part recursive",
    "both": "recursive",
}


def layout_record(layout: Layout, *, equations: bool = False) -> dict[str, Any]:
    """Everything gfopt says about `layout`, as JSON-ready values.

    Keys: ``name``, ``n_sensors`` (all elements), ``accelerometers``,
    ``gyros`` (how many of each kind), ``n_chips``, ``kappa``, ``gdop``,
    ``gdop_angular``, ``gdop_linear``, ``gdop_bound``, ``gdop_gap``,
    ``decoupled`` (``{"angular": bool, "linear": bool}``), ``decoupling_check``
    (``"exact"``, ``"snapped"`` or ``"numeric"``, see
    :class:`gfopt.geometry.DecouplingCheck`), ``coupling`` (a word),
    ``coupling_residual`` (largest float |C| entry per part of the stored
    layout), ``max_snap_distance`` (how far snapping moved it; 0 when exact,
    null when numeric), ``offending_terms``, ``reported``, ``source``,
    ``one_sample`` (what one sample leaves undetermined,
    :func:`gfopt.geometry.sample_observability`); with
    `equations`, also ``equations`` (sympy-parsable strings).
    """
    from gfopt import symbolic

    metrics = analyse(layout)
    exact = symbolic.analyse(layout)
    check = exact.decoupling
    record: dict[str, Any] = {
        "name": layout.name,
        "n_sensors": layout.n_sensors,
        "accelerometers": len(layout.accelerometer_indices),
        "gyros": len(layout.gyro_indices),
        "n_chips": len(layout.chip_ids),
        "length_unit": layout.length_unit,
        "cube_edge": layout.cube_edge,
        "kappa": metrics.kappa,
        "gdop": metrics.gdop,
        "gdop_angular": metrics.gdop_angular,
        "gdop_linear": metrics.gdop_linear,
        "gdop_bound": metrics.gdop_bound,
        "gdop_gap": metrics.gdop_gap,
        "decoupled": check.decoupled,
        "decoupling_check": check.kind,
        "coupling": COUPLING_WORDS[check.label],
        "coupling_residual": check.to_dict()["residual"],
        "max_snap_distance": check.max_snap_distance,
        "offending_terms": {u: list(exact.offending_terms[u]) for u in UNKNOWNS},
        "exact_values": exact.snapped,
        "reported": dict(layout.reported),
        "source": dict(layout.source),
        "hash": layout.content_hash(),
        "one_sample": sample_observability(layout).to_dict(),
    }
    if equations:
        record["equations"] = symbolic.equations_json(exact)
    return record


@dataclasses.dataclass(frozen=True)
class Column:
    """One column of a table: the field it shows, its heading, how a value reads.

    Args:
        key: the record's field; also the column's heading in CSV.
        header: the heading in plain text, Markdown and LaTeX.
        text: how a value reads in plain text, Markdown and LaTeX (and in CSV
            when the table asks for values as shown).
        align: ``"right"`` (numbers) or ``"left"``.
        get: the value from a record, where it is not ``record[key]``.
        latex: the heading in LaTeX (math and units allowed, not escaped);
            default: `header` escaped, with ``kappa`` as ``$\\kappa$``.
        best: ``"min"`` or ``"max"``: which value is best (for ``bold_best``).
    """

    key: str
    header: str
    text: Callable[[Any], str] = str
    align: Literal["left", "right"] = "right"
    get: Callable[[Mapping[str, Any]], Any] | None = None
    latex: str | None = None
    best: Literal["min", "max"] | None = None

    def value(self, record: Mapping[str, Any]) -> Any:
        return self.get(record) if self.get is not None else record.get(self.key)

    def cell(self, record: Mapping[str, Any]) -> str:
        """The value as shown; an empty cell for a missing value."""
        value = self.value(record)
        return "" if value is None or (isinstance(value, str) and not value) else self.text(value)


def _left(key: str, header: str, **kw: Any) -> Column:
    return Column(key, header, align="left", **kw)


#: The catalogue's columns (records from :func:`layout_record`).
LAYOUT_COLUMNS = (
    _left("name", "layout"),
    Column("accelerometers", "N"),
    Column("gyros", "gyros"),
    Column("kappa", "kappa", "{:.4f}".format),
    Column("gdop", "GDOP", "{:.4f}".format),
    Column("gdop_angular", "GDOP ang", "{:.4f}".format),
    Column("gdop_linear", "GDOP lin", "{:.4f}".format),
    Column("gdop_bound", "bound", "{:.4f}".format),
    Column("gdop_gap", "gap", "{:.4f}".format),
    Column("paper_kappa", "paper kappa", get=lambda r: r["reported"].get("kappa")),
    Column("paper_gdop", "paper GDOP", get=lambda r: r["reported"].get("gdop")),
    _left("coupling", "coupling"),
)


def format_table(
    records: Sequence[Mapping[str, Any]],
    columns: Sequence[Column],
    fmt: str,
    *,
    csv_values: Literal["full", "shown"] = "full",
    markdown_alignment: bool = True,
    caption: str | None = None,
    label: str | None = None,
    bold_best: bool = False,
) -> str:
    """Render `records` in `columns` as `fmt` (one of :data:`TABLE_FORMATS`).

    Args:
        csv_values: ``"full"`` writes each value at full precision (``repr``
            of floats), ``"shown"`` writes the cells as the other formats show them.
        markdown_alignment: mark right-aligned columns in the Markdown rule
            (``---:``); without it every column's rule is ``---``.

        caption, label: LaTeX puts the tabular in a ``table`` float with this
            caption and ``\\label``; HTML gives the table this caption.
        bold_best: in LaTeX, Markdown and HTML, set the best value of each
            column that has a :attr:`Column.best` in bold.

    ``json`` writes the records themselves, every field at full precision.
    LaTeX is booktabs (``\\usepackage{booktabs}``), every cell escaped.
    """
    if fmt == "json":
        return json.dumps(list(records), indent=2) + "\n"
    align = [c.align for c in columns]
    if fmt == "csv":
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow([c.key for c in columns])
        for r in records:
            writer.writerow([c.value(r) if csv_values == "full" else c.cell(r) for c in columns])
        return buf.getvalue()
    headers = [c.header for c in columns]
    rows = [[c.cell(r) for c in columns] for r in records]
    best = _best_cells(records, columns) if bold_best else set()
    if fmt == "markdown":
        rows = [
            [f"**{c}**" if (i, j) in best else c for j, c in enumerate(r)]
            for i, r in enumerate(rows)
        ]
        return _markdown(headers, rows, align if markdown_alignment else None)
    if fmt == "latex":
        if label is not None and not re.fullmatch(r"[A-Za-z0-9:._/-]+", label):
            raise GfoptError(
                f"a LaTeX label is letters, digits and ':._/-', got {label!r}", where="--label"
            )
        latex_headers = [
            c.latex if c.latex is not None else latex_escape(c.header).replace("kappa", r"$\kappa$")
            for c in columns
        ]
        return _latex(latex_headers, rows, align, best, caption, label)
    if fmt == "html":
        return _html(headers, rows, align, best, caption)
    if fmt == "table":
        return _plain(headers, rows, align)
    raise ValueError(f"unknown table format {fmt!r}; use one of {', '.join(TABLE_FORMATS)}")


_MARKDOWN_SPECIAL = set("\\|`*<>[]")


def markdown_escape(text: str) -> str:
    """`text` as one Markdown table cell: ``|`` and the inline-markup characters
    backslash-escaped (``_`` too, unless inside a word, where it marks nothing), line
    breaks as spaces."""
    text = " ".join(str(text).splitlines())
    out = []
    for i, ch in enumerate(text):
        inside = 0 < i < len(text) - 1 and text[i - 1].isalnum() and text[i + 1].isalnum()
        out.append("\\" + ch if ch in _MARKDOWN_SPECIAL or (ch == "_" and not inside) else ch)
    return "".join(out)


def _markdown(headers: list[str], rows: list[list[str]], align: list[str] | None) -> str:
    rules = ["---:" if align and a == "right" else "---" for a in (align or headers)]
    lines = ["| " + " | ".join(map(markdown_escape, headers)) + " |", "|" + "|".join(rules) + "|"]
    lines += ["| " + " | ".join(map(markdown_escape, r)) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _best_cells(records: Sequence[Mapping[str, Any]], columns: Sequence[Column]) -> set:
    """(row, column) of the best value of each column that has one (ties: all of them)."""
    out = set()
    for j, col in enumerate(columns):
        if col.best is None:
            continue
        values = [(i, col.value(r)) for i, r in enumerate(records)]
        values = [
            (i, v)
            for i, v in values
            if isinstance(v, (int, float)) and not isinstance(v, bool) and v == v
        ]
        if not values:
            continue
        pick = min if col.best == "min" else max
        target = pick(v for _, v in values)
        shown = {col.text(target)}
        out |= {(i, j) for i, v in values if col.text(v) in shown}
    return out


_LATEX_SPECIAL = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "|": r"\textbar{}",
    "<": r"\textless{}",
    ">": r"\textgreater{}",
}


#: Characters beyond Latin-1 that pdflatex cannot set from UTF-8 input, as LaTeX.
_LATEX_UNICODE = {
    "×": r"\ensuremath{\times}",
    "±": r"\ensuremath{\pm}",
    "√": r"\ensuremath{\surd}",
    "≤": r"\ensuremath{\leq}",
    "≥": r"\ensuremath{\geq}",
    "≈": r"\ensuremath{\approx}",
    "≠": r"\ensuremath{\neq}",
    "∞": r"\ensuremath{\infty}",
    "−": r"\ensuremath{-}",
    "·": r"\ensuremath{\cdot}",
    "→": r"\ensuremath{\rightarrow}",
    "←": r"\ensuremath{\leftarrow}",
    "∑": r"\ensuremath{\sum}",
    "∂": r"\ensuremath{\partial}",
    "°": r"\ensuremath{^\circ}",
    "µ": r"\ensuremath{\mu}",
    "²": r"\ensuremath{^2}",
    "³": r"\ensuremath{^3}",
    "¹": r"\ensuremath{^1}",
    "½": r"\ensuremath{\frac12}",
    "–": "--",
    "—": "---",
    "‘": "`",
    "’": "'",
    "“": "``",
    "”": "''",
    "…": r"\ldots{}",
    "\u00a0": "~",
    "\u2009": r"\,",
    "\u202f": r"\,",
    "§": r"\S{}",
    "¶": r"\P{}",
    "©": r"\copyright{}",
    "•": r"\textbullet{}",
    "€": "EUR",
}
#: Greek capitals that look like Latin letters, and so have no LaTeX command.
_LATIN_LOOKALIKES = dict(zip("ΑΒΕΖΗΙΚΜΝΟΡΤΧ", "ABEZHIKMNOPTX"))


def _latex_char(ch: str) -> str:
    if ch in "\n\r\t":
        return " "
    if ch in _LATEX_SPECIAL:
        return _LATEX_SPECIAL[ch]
    if ch in _LATEX_UNICODE:
        return _LATEX_UNICODE[ch]
    if ch in _LATIN_LOOKALIKES:
        return _LATIN_LOOKALIKES[ch]
    if ord(ch) < 128:
        return ch
    import unicodedata

    name = unicodedata.name(ch, "")
    if name.startswith("GREEK ") and " LETTER " in name and len(name.split()) == 4:
        # GREEK SMALL LETTER KAPPA -> \kappa, GREEK CAPITAL LETTER OMEGA -> \Omega
        word = name.split()[-1].lower()
        word = {"lamda": "lambda"}.get(word, word)
        if word == "omicron":
            return "O" if "CAPITAL" in name else "o"
        command = word.capitalize() if "CAPITAL" in name else word
        return rf"\ensuremath{{\{command}}}"
    if unicodedata.category(ch).startswith("L") and ord(ch) < 0x180:
        return ch  # Latin-1 and Latin Extended-A letters: pdflatex's UTF-8 input sets them
    raise GfoptError(
        f"cannot be set by pdflatex: the character {ch!r} ({name or f'U+{ord(ch):04X}'})",
        where="LaTeX table",
    )


def latex_escape(text: str) -> str:
    """`text` for pdflatex: LaTeX's special characters escaped, Greek letters and common
    symbols (κ, ×, ±, µ, °, ...) as LaTeX commands, line breaks as spaces.

    Raises:
        GfoptError: a character pdflatex cannot set from UTF-8 input (named).
    """
    return "".join(_latex_char(ch) for ch in str(text))


def _latex(
    headers: list[str],
    rows: list[list[str]],
    align: list[str],
    best: set,
    caption: str | None,
    label: str | None,
) -> str:
    spec = "".join("r" if a == "right" else "l" for a in align)
    body = [
        rf"\begin{{tabular}}{{{spec}}}",
        r"\toprule",
        " & ".join(headers) + r" \\",
        r"\midrule",
    ]
    body += [
        " & ".join(
            rf"\textbf{{{latex_escape(c)}}}" if (i, j) in best else latex_escape(c)
            for j, c in enumerate(r)
        )
        + r" \\"
        for i, r in enumerate(rows)
    ]
    body += [r"\bottomrule", r"\end{tabular}"]
    if caption is None and label is None:
        return "\n".join(body) + "\n"
    lines = [r"\begin{table}", r"\centering"]
    if caption is not None:
        lines.append(rf"\caption{{{latex_escape(caption)}}}")
    if label is not None:
        lines.append(rf"\label{{{label}}}")
    return "\n".join([*lines, *body, r"\end{table}"]) + "\n"


def _html(
    headers: list[str], rows: list[list[str]], align: list[str], best: set, caption: str | None
) -> str:
    from html import escape

    def cell(tag: str, text: str, a: str, bold: bool = False) -> str:
        text = escape(text)
        return (
            f'<{tag} style="text-align: {a}">'
            + (f"<strong>{text}</strong>" if bold else text)
            + f"</{tag}>"
        )

    lines = ["<table>"]
    if caption is not None:
        lines.append(f"<caption>{escape(caption)}</caption>")
    lines.append(
        "<thead><tr>" + "".join(cell("th", h, a) for h, a in zip(headers, align)) + "</tr></thead>"
    )
    lines.append("<tbody>")
    lines += [
        "<tr>"
        + "".join(cell("td", c, a, (i, j) in best) for j, (c, a) in enumerate(zip(r, align)))
        + "</tr>"
        for i, r in enumerate(rows)
    ]
    lines += ["</tbody>", "</table>"]
    return "\n".join(lines) + "\n"


def _plain(headers: list[str], rows: list[list[str]], align: list[str]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows), 0) for i, h in enumerate(headers)]

    def line(cells: list[str]) -> str:
        return "  ".join(
            c.rjust(w) if a == "right" else c.ljust(w) for c, w, a in zip(cells, widths, align)
        )

    out = [line(headers), line(["-" * w for w in widths]), *(line(r) for r in rows)]
    return "\n".join(s.rstrip() for s in out) + "\n"


def format_records(records: Sequence[dict[str, Any]], fmt: str) -> str:
    """Render records from :func:`layout_record` as `fmt` (one of :data:`TABLE_FORMATS`)."""
    # The catalogue's CSV holds the numbers as shown, and its Markdown rules carry no
    # alignment marks, as they always have (the README's table is this output).
    return format_table(records, LAYOUT_COLUMNS, fmt, csv_values="shown", markdown_alignment=False)
