"""`gfopt table` escapes names and captions for every format: Markdown, LaTeX (Unicode such as
κ included), HTML, CSV."""

from __future__ import annotations

import csv
import html.parser
import io
import json
import re
import shutil
import subprocess

import pytest

from gfopt import catalogue
from gfopt.export.tables import latex_escape, markdown_escape
from gfopt.interchange import layout_to_json
from helpers import in_ci, run_cli

NAME = "a|b #1 ~x^2 κ_best <i> 50% & $5 {x} \\q _y_"
CAPTION = "κ and GDOP | 50 % ~ # ^ & µ, 3 × 4 ± 1 ≤ 2 — Ω"


@pytest.fixture()
def odd_layout(tmp_path):
    record = json.loads(layout_to_json(catalogue.load("hm2017-proposed")))
    record["name"] = NAME
    path = tmp_path / "odd.json"
    path.write_text(json.dumps(record))
    return path


def table(path, fmt, *extra):
    done = run_cli("table", path, "--format", fmt, "--columns", "name,n,kappa", *extra)
    assert done.returncode == 0, done.stderr
    return done.stdout


def split_markdown_row(line: str) -> list[str]:
    """Cells of a GFM table row: split on the pipes that are not backslash-escaped."""
    cells = re.split(r"(?<!\\)\|", line.strip())[1:-1]
    return [re.sub(r"\\(.)", r"\1", c.strip()) for c in cells]


def test_markdown_cells_hold_the_name_whole(odd_layout):
    lines = table(odd_layout, "markdown").splitlines()
    assert split_markdown_row(lines[0]) == ["layout", "N", "kappa"]
    assert split_markdown_row(lines[2]) == [NAME, "12", "1.414"]
    assert r"\<i\>" in lines[2] and r"\_y\_" in lines[2]
    assert markdown_escape("a_1 x\ny") == "a_1 x y"  # inside a word '_' marks nothing


def test_latex_escapes_every_special_character_and_unicode(odd_layout):
    text = table(odd_layout, "latex", "--caption", CAPTION, "--label", "tab:odd")
    row = next(line for line in text.splitlines() if "12 &" in line)
    name = row.split(" & ")[0]
    assert name == (
        r"a\textbar{}b \#1 \textasciitilde{}x\textasciicircum{}2 "
        r"\ensuremath{\kappa}\_best \textless{}i\textgreater{} 50\% \& \$5 \{x\} "
        r"\textbackslash{}q \_y\_"
    )
    caption = next(line for line in text.splitlines() if line.startswith(r"\caption"))
    assert caption == (
        r"\caption{\ensuremath{\kappa} and GDOP \textbar{} 50 \% "
        r"\textasciitilde{} \# \textasciicircum{} \& \ensuremath{\mu}, 3 "
        r"\ensuremath{\times} 4 \ensuremath{\pm} 1 \ensuremath{\leq} 2 --- "
        r"\ensuremath{\Omega}}"
    )
    assert all(ord(c) < 128 for c in text)  # nothing left for pdflatex's input encoding


@pytest.mark.parametrize("char", ["#", "~", "^", "%", "&", "$", "_", "{", "}", "\\", "|"])
def test_each_latex_special_is_escaped(char):
    out = latex_escape(f"a{char}b")
    assert out != f"a{char}b" and out.startswith("a") and out.endswith("b")


def test_latex_refuses_what_pdflatex_cannot_set_and_bad_labels(odd_layout):
    done = run_cli("table", odd_layout, "--format", "latex", "--caption", "日本")
    assert done.returncode == 2
    assert "cannot be set by pdflatex: the character '日'" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    done = run_cli("table", odd_layout, "--format", "latex", "--label", "tab#1")
    assert done.returncode == 2 and "--label" in done.stderr


def test_pdflatex_sets_the_latex_table(odd_layout, tmp_path):
    if shutil.which("pdflatex") is None:
        message = "pdflatex not installed (Debian: texlive-latex-base; bash paper/install-deps.sh)"
        if in_ci():
            pytest.fail(message)
        pytest.skip(message)
    body = table(odd_layout, "latex", "--caption", CAPTION)
    doc = tmp_path / "t.tex"
    doc.write_text(
        "\\documentclass{article}\\usepackage{booktabs}\\usepackage[T1]{fontenc}"
        "\\begin{document}\n" + body + "\\end{document}\n"
    )
    done = subprocess.run(
        ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", doc.name],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stdout[-2000:]


class _Text(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.cells, self.caption, self._in = [], None, None

    def handle_starttag(self, tag, attrs):
        self._in = tag

    def handle_endtag(self, tag):
        self._in = None

    def handle_data(self, data):
        if self._in == "caption":
            self.caption = data
        elif self._in in ("td", "th"):
            self.cells.append(data)


def test_html_escapes_the_name_and_the_caption(odd_layout):
    text = table(odd_layout, "html", "--caption", CAPTION + " <b>")
    parser = _Text()
    parser.feed(text)
    assert parser.caption == CAPTION + " <b>"
    assert NAME in parser.cells
    assert "<i>" not in text and "<b>" not in text


def test_csv_quotes_the_name(odd_layout):
    rows = list(csv.reader(io.StringIO(table(odd_layout, "csv"))))
    assert rows[1][0] == NAME
