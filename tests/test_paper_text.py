"""The manuscript types no result by hand: its numbers are macros, its tables and figures files
generated under results/paper/, its citations entries of refs.bib."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "paper"
GENERATED = ROOT / "results" / "paper"
SOURCES = sorted(PAPER.glob("*.tex"))
#: Capitalised LaTeX commands the paper may use (everything else capitalised is a result macro).
LATEX_CAPITALS = {"Omega", "Theta", "Delta", "Sigma", "Gamma", "Lambda", "Phi", "Psi"}


def _body(path: Path) -> str:
    """The text after \\begin{document}, comments removed, and without the blocks
    ``\\ifnum\\XHaveResults=1 ... \\fi`` whose results numbers.tex says are absent."""
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"(?<!\\)%.*", "", text)
    body = text.split(r"\begin{document}", 1)[-1]
    flags = {k: v for k, v in _numbers().items() if k.endswith("HaveResults")}
    for name, value in flags.items():
        if value != "1":
            body = re.sub(rf"\\ifnum\\{name}=1.*?\\fi", "", body, flags=re.S)
    return body


def _numbers() -> dict[str, str]:
    text = (GENERATED / "numbers.tex").read_text(encoding="utf-8")
    return dict(re.findall(r"\\newcommand\{\\([A-Za-z]+)\}\{(.*)\}", text))


def test_there_is_a_manuscript():
    assert (PAPER / "gfopt.tex") in SOURCES
    assert (PAPER / "Makefile").is_file() and (PAPER / "install-deps.sh").is_file()


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: p.name)
def test_no_hand_typed_decimals(path):
    # Lengths (0.48\linewidth) are layout, not results; anything else with a decimal point is.
    body = re.sub(r"\d*\.\d+\s*\\(linewidth|textwidth|columnwidth)", "", _body(path))
    found = re.findall(r"\d+\.\d+|\d+,\d{3}", body)
    assert not found, f"{path.name} types numbers by hand: {found}; use a macro of numbers.tex"


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: p.name)
def test_no_generated_value_typed_by_hand(path):
    body = _body(path)
    body = re.sub(r"\\(label|ref|cite|input|includegraphics)(\[[^]]*\])?\{[^}]*\}", "", body)
    # Equation numbers of the cited paper, "eqs.~(25)--(26)", are references, not results.
    body = re.sub(r"\beqs?\.~?\(\d+\)(--\(\d+\))?", "", body)
    words = set(re.findall(r"(?<![\\\w])\d+(?![\w])", body))
    values = {v for v in _numbers().values() if re.fullmatch(r"\d{2,}", v)}
    assert not words & values, f"{path.name} types generated values by hand: {words & values}"


def test_every_macro_and_file_the_paper_uses_is_generated():
    numbers = _numbers()
    for path in SOURCES:
        body = _body(path)
        defined_here = set(re.findall(r"\\newcommand\{\\([A-Za-z]+)\}", path.read_text()))
        used = set(re.findall(r"\\([A-Z][A-Za-z]+)", body)) - defined_here - LATEX_CAPITALS
        assert used <= set(numbers), f"undefined in numbers.tex: {sorted(used - set(numbers))}"
        for name in re.findall(r"\\input\{\.\./results/paper/([^}]+)\}", body):
            assert (GENERATED / name).is_file(), name
        for name in re.findall(r"\\includegraphics(?:\[[^]]*\])?\{([^}]+)\}", body):
            assert (GENERATED / name).is_file(), name
            assert name.endswith(".pdf"), f"{name}: figures are vector PDF"
        assert not re.search(r"\\begin\{tabular\}", body), "tables come from results/paper/*.tex"


def test_every_citation_is_in_refs_bib():
    keys = set(re.findall(r"@\w+\{([^,]+),", (PAPER / "refs.bib").read_text(encoding="utf-8")))
    for path in SOURCES:
        for group in re.findall(r"\\cite[pt]?\{([^}]+)\}", _body(path)):
            for key in group.split(","):
                assert key.strip() in keys, key


# -- claims, layout, names and metadata ------------------------------------------------------
#: Claims that come from results, once typed by hand; each is now a macro of numbers.tex.
HAND_TYPED_CLAIMS = (
    r"eight elements at the corners",
    r"four at the\s+midpoints",
    r"cannot be fully decoupled",
    r"A1 has\s+the best",
    r"with A2, the worst",
    r"few per cent",
    r"search: best",
    r"search-n12-best",
)


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: p.name)
def test_no_claim_typed_by_hand(path):
    body = " ".join(_body(path).split())
    for claim in HAND_TYPED_CLAIMS:
        assert not re.search(claim, body), f"{path.name} states {claim!r} by hand"


def test_tables_fit_without_resizebox_and_the_pdf_has_metadata():
    text = (PAPER / "gfopt.tex").read_text(encoding="utf-8")
    assert r"\resizebox" not in text and r"\scalebox" not in text
    meta = re.search(r"\\hypersetup\{(.*?)\n\}", text, re.S)
    assert meta, "gfopt.tex sets no PDF metadata"
    for key in ("pdftitle", "pdfauthor", "pdfsubject", "pdfkeywords"):
        assert re.search(rf"{key}=\{{[^}}]+\}}", meta.group(1)), key
    title = re.search(r"\\title\{(.*?)\}\n", text, re.S).group(1)
    pdftitle = re.search(r"pdftitle=\{(.*?)\}", meta.group(1), re.S).group(1)
    words = lambda s: re.sub(r"[\\:,\s]+", " ", s).split()  # noqa: E731
    assert words(title) == words(pdftitle)


def _paper_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("paper_run", ROOT / "studies/paper/run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_one_name_per_layout_and_its_placement_is_computed():
    paper = _paper_module()
    best = paper.best_layout()
    assert best.name == paper.BEST_NAME == "best-n12"
    source = (ROOT / "studies/paper/run.py").read_text(encoding="utf-8")
    assert source.count('"best-n12"') == 1  # named once, then BEST_NAME everywhere
    assert paper.placement_words(best) == (
        "eight elements at the corners and four at the midpoints of four parallel edges"
    )
    assert paper.placement_words(catalogue_layout("hm2017-a1")) == "six elements at face centres"
    assert paper.placement_words(catalogue_layout("hm2017-a3")) == (
        "twelve elements at the midpoints of edges"
    )


def catalogue_layout(name):
    from gfopt import catalogue

    return catalogue.load(name)


def test_exact_gdop_in_the_text_is_the_numeric_gdop():
    """The symbolic GDOP the manuscript prints for A3 agrees with the float GDOP of the layout."""
    import sympy as sp

    from gfopt import analyse, catalogue

    paper = _paper_module()
    layout = catalogue.load("hm2017-a3")
    text = paper.exact_gdop_latex(layout)
    assert text == r"\sqrt{26} / 4"
    value = float(sp.sympify(text.replace(r"\sqrt{26}", "sqrt(26)")))
    assert abs(value - analyse(layout).gdop) < 1e-12
