"""Records and tables of layouts: plain text, CSV, Markdown, LaTeX and JSON.

:func:`layout_record` is the one place where a layout's published numbers are
assembled (numeric metrics, bound, exact coupling, what the source reports);
the ``catalogue`` and ``show`` commands and the studies print its output.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from typing import Any


from gfopt.geometry import UNKNOWNS, analyse
from gfopt.layout import Layout

__all__ = ["COUPLING_WORDS", "TABLE_FORMATS", "format_records", "layout_record"]

TABLE_FORMATS = ("table", "csv", "markdown", "latex", "json")

#: How each coupling label (:func:`gfopt.geometry.coupling_label`) reads in a table.
COUPLING_WORDS = {
    "none": "non-recursive",
    "linear": "linear part recursive",
    "angular": "angular part recursive",
    "both": "recursive",
}


def layout_record(layout: Layout, *, equations: bool = False) -> dict[str, Any]:
    """Everything gfopt says about `layout`, as JSON-ready values.

    Keys: ``name``, ``n_sensors``, ``n_chips``, ``kappa``, ``gdop``,
    ``gdop_angular``, ``gdop_linear``, ``gdop_bound``, ``gdop_gap``,
    ``decoupled`` (``{"angular": bool, "linear": bool}``), ``decoupling_check``
    (``"exact"``, ``"snapped"`` or ``"numeric"``, see
    :class:`gfopt.geometry.DecouplingCheck`), ``coupling`` (a word),
    ``coupling_residual`` (largest float |C| entry per part of the stored
    layout), ``max_snap_distance`` (how far snapping moved it; 0 when exact,
    null when numeric), ``offending_terms``, ``reported``, ``source``; with
    `equations`, also ``equations`` (sympy-parsable strings).
    """
    from gfopt import symbolic

    metrics = analyse(layout)
    exact = symbolic.analyse(layout)
    check = exact.decoupling
    record: dict[str, Any] = {
        "name": layout.name,
        "n_sensors": layout.n_sensors,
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
    }
    if equations:
        record["equations"] = symbolic.equations_json(exact)
    return record


_COLUMNS = (
    ("name", "layout", "{}"),
    ("n_sensors", "N", "{}"),
    ("kappa", "kappa", "{:.4f}"),
    ("gdop", "GDOP", "{:.4f}"),
    ("gdop_angular", "GDOP ang", "{:.4f}"),
    ("gdop_linear", "GDOP lin", "{:.4f}"),
    ("gdop_bound", "bound", "{:.4f}"),
    ("gdop_gap", "gap", "{:.4f}"),
    ("paper_kappa", "paper kappa", "{}"),
    ("paper_gdop", "paper GDOP", "{}"),
    ("coupling", "coupling", "{}"),
)


def _cells(record: dict[str, Any]) -> list[str]:
    flat = dict(record)
    flat["paper_kappa"] = record["reported"].get("kappa", "")
    flat["paper_gdop"] = record["reported"].get("gdop", "")
    out = []
    for key, _, fmt in _COLUMNS:
        value = flat.get(key)
        out.append("" if value is None or value == "" else fmt.format(value))
    return out


def _latex_escape(text: str) -> str:
    return text.replace("_", r"\_").replace("%", r"\%").replace("&", r"\&")


def format_records(records: Sequence[dict[str, Any]], fmt: str) -> str:
    """Render records from :func:`layout_record` as `fmt` (one of :data:`TABLE_FORMATS`)."""
    headers = [h for _, h, _ in _COLUMNS]
    rows = [_cells(r) for r in records]
    if fmt == "json":
        return json.dumps(list(records), indent=2) + "\n"
    if fmt == "csv":
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow([k for k, _, _ in _COLUMNS])
        writer.writerows(rows)
        return buf.getvalue()
    if fmt == "markdown":
        lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines) + "\n"
    if fmt == "latex":
        spec = "l" + "r" * (len(headers) - 2) + "l"
        lines = [
            rf"\begin{{tabular}}{{{spec}}}",
            r"\hline",
            " & ".join(
                _latex_escape(h).replace("kappa", r"$\kappa$") for h in headers
            ) + r" \\",
            r"\hline",
        ]
        lines += [" & ".join(_latex_escape(c) for c in r) + r" \\" for r in rows]
        lines += [r"\hline", r"\end{tabular}"]
        return "\n".join(lines) + "\n"
    if fmt == "table":
        widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]

        def line(cells: list[str]) -> str:
            # Numbers right-aligned; the first (name) and last (coupling) columns left-aligned.
            last = len(cells) - 1
            return "  ".join(
                c.rjust(w) if 0 < i < last else c.ljust(w)
                for i, (c, w) in enumerate(zip(cells, widths))
            )

        out = [line(headers), line(["-" * w for w in widths])]
        out += [line(r) for r in rows]
        return "\n".join(s.rstrip() for s in out) + "\n"
    raise ValueError(f"unknown table format {fmt!r}")
