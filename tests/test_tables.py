"""gfopt.export.tables.format_table: the one table writer (catalogue, search front)."""

from __future__ import annotations

import csv
import io
import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gfopt.export.tables import TABLE_FORMATS, Column, format_table

COLUMNS = (
    Column("name", "layout", align="left"),
    Column("kappa", "kappa", "{:.3f}".format),
    Column("ok", "decoupled", lambda v: "yes" if v else "no", align="left"),
)
RECORDS = [
    {"name": "a_1", "kappa": 1.4142135623730951, "ok": True},
    {"name": "b", "kappa": 20.0, "ok": False},
    {"name": "missing", "kappa": None, "ok": False},
]


def test_plain_text_aligns_numbers_right_and_names_left():
    lines = format_table(RECORDS, COLUMNS, "table").splitlines()
    assert lines[0].split() == ["layout", "kappa", "decoupled"]
    assert lines[2] == "a_1" + " " * 7 + "1.414  yes"
    assert lines[3] == "b" + " " * 8 + "20.000  no"
    assert lines[4] == "missing" + " " * 10 + "no"


def test_markdown_marks_right_aligned_columns_unless_asked_not_to():
    text = format_table(RECORDS, COLUMNS, "markdown")
    assert text.splitlines()[:3] == [
        "| layout | kappa | decoupled |",
        "|---|---:|---|",
        "| a_1 | 1.414 | yes |",
    ]
    plain = format_table(RECORDS, COLUMNS, "markdown", markdown_alignment=False)
    assert plain.splitlines()[1] == "|---|---|---|"


def test_latex_escapes_and_sets_the_column_spec():
    text = format_table(RECORDS, COLUMNS, "latex")
    assert text.startswith(
        "\\begin{tabular}{lrl}\n\\toprule\nlayout & $\\kappa$ & decoupled \\\\\n"
    )
    assert "a\\_1 & 1.414 & yes \\\\" in text
    assert text.endswith("\\bottomrule\n\\end{tabular}\n")


@given(st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=1, max_size=8))
def test_csv_carries_full_precision_or_the_shown_cells(values):
    records = [{"name": f"r{i}", "kappa": v, "ok": v > 0} for i, v in enumerate(values)]
    rows = list(csv.reader(io.StringIO(format_table(records, COLUMNS, "csv"))))
    assert rows[0] == ["name", "kappa", "ok"]
    assert [float(r[1]) for r in rows[1:]] == values
    assert [r[2] for r in rows[1:]] == [str(v > 0) for v in values]
    shown = list(csv.reader(io.StringIO(format_table(records, COLUMNS, "csv", csv_values="shown"))))
    assert [r[1] for r in shown[1:]] == [f"{v:.3f}" for v in values]


def test_json_is_the_records_and_an_unknown_format_is_refused():
    assert json.loads(format_table(RECORDS, COLUMNS, "json")) == RECORDS
    with pytest.raises(ValueError, match="unknown table format 'rtf'"):
        format_table(RECORDS, COLUMNS, "rtf")


@pytest.mark.parametrize("fmt", TABLE_FORMATS)
def test_a_table_without_rows_has_its_header(fmt):
    assert format_table([], COLUMNS, fmt).strip() in (
        "[]",
        "name,kappa,ok",
        "layout  kappa  decoupled\n------  -----  ---------",
        "| layout | kappa | decoupled |\n|---|---:|---|",
        "\\begin{tabular}{lrl}\n\\toprule\nlayout & $\\kappa$ & decoupled \\\\\n\\midrule\n"
        "\\bottomrule\n\\end{tabular}",
        '<table>\n<thead><tr><th style="text-align: left">layout</th><th style="text-align: right">'
        'kappa</th><th style="text-align: left">decoupled</th></tr></thead>\n<tbody>\n</tbody>\n'
        "</table>",
    )
