"""The example notebooks run from a clean kernel, and what they show is right.

Each notebook is executed with nbclient (in ``notebooks/``, as a reader would run it); the
outputs of its cells, found by cell id, are checked against the library computed here.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def _execute(name: str) -> dict[str, list[dict]]:
    """Run notebook `name`; its outputs by cell id."""
    book = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbclient.NotebookClient(
        book, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}
    ).execute()
    return {cell["id"]: cell.get("outputs", []) for cell in book.cells if cell.cell_type == "code"}


def _text(outputs: list[dict]) -> str:
    return "".join(o.get("text", "") or o.get("data", {}).get("text/plain", "") for o in outputs)


def _data(outputs: list[dict], mime: str):
    found = [o["data"][mime] for o in outputs if mime in o.get("data", {})]
    assert found, f"no {mime} output"
    return found[0]


def _row(text: str, label: str) -> str:
    match = re.search(rf"^  {re.escape(label)}\s{{2,}}(.*)$", text, re.M)
    assert match, (label, text)
    return match.group(1)


def test_design_a_layout():
    from gfopt import analyse, catalogue

    out = _execute("01_design_a_layout.ipynb")
    paper = catalogue.load("hm2017-proposed")
    html = _data(out["paper"], "text/html")
    assert "<table" in html and "<svg" in html
    assert _row(_text(out["paper"]), "elements") == "12 accelerometers"
    metrics = _text(out["metrics"])
    assert _row(metrics, "GDOP") == f"{analyse(paper).gdop:.4g}"
    assert _row(metrics, "coupled parts") == "none"
    search = _text(out["search"])
    assert _row(search, "decoupled") == "yes" and _row(search, "gap to bound") == "0"
    numbers = [float(v) for v in re.findall(r"\d+\.\d{6}", _text(out["compare"]))]
    # The search over the paper's design space finds the paper's GDOP, sqrt(9/8), at the bound.
    assert numbers == pytest.approx([np.sqrt(9 / 8)] * 3, abs=1e-6)
    view = _data(out["view"], "application/vnd.plotly.v1+json")
    hover = " ".join(h for trace in view["data"] for h in trace.get("hovertext") or [])
    assert hover.count("accelerometer") == 2 * 12  # each element at its marker and its arrow tip


@pytest.mark.slow
def test_calibrate_and_estimate_from_the_real_recording():
    out = _execute("02_calibrate_and_estimate.ipynb")
    assert _text(out["read"]).startswith("37439 samples at 62.5 Hz, 20 static poses")
    refused = _text(out["refused"])
    assert _row(refused, "status").startswith("failed: static chi2/dof = ")
    assert "a4z" in _row(refused, "status")
    assert _text(out["unusable"]).startswith(
        "refused: calibration: calibration of mimu4444-corners is marked failed"
    )
    refit = _text(out["refit"])
    assert _row(refit, "status") == "ok"
    assert _row(refit, "elements") == "23 accelerometers, 24 gyros"
    assert float(_row(refit, "gravity (m/s^2)")) == pytest.approx(9.832, abs=0.01)
    lines = _text(out["estimate"]).splitlines()
    assert [line.split(":")[0] for line in lines] == ["calibrated", "uncalibrated"]
    for line in lines:
        error, samples, percent = re.search(
            r"RMS rate error ([\d.]+) deg/s over (\d+) samples \(([\d.]+) %", line
        ).groups()
        # What the notebook's text says: about 30 % of the RMS rate (docs/estimate.md).
        assert int(samples) > 500 and 15 < float(percent) < 45 and float(error) > 100


def test_compare_layouts_with_the_crb():
    from gfopt import catalogue
    from gfopt.crb import cramer_rao_bound

    out = _execute("03_compare_layouts_with_the_crb.ipynb")
    paper = catalogue.load("hm2017-proposed").scaled_to(0.05, "m")
    bound = cramer_rao_bound(paper, [0.0, 0.0, 3.0], 0.02)
    one = _text(out["one"])
    assert _row(one, "Fisher rank") == "9 of 9"
    assert (
        _row(one, "std w bound (rad/s)") == "(" + ", ".join(f"{v:.3g}" for v in bound.std_w) + ")"
    )
    rest = _text(out["rest"])
    assert _row(rest, "Fisher rank") == "6 of 9" and _row(rest, "unobservable") == "w_x, w_y, w_z"
    table = _data(out["table"], "text/markdown").splitlines()
    assert len(table) == 2 + 4
    for line, name in zip(table[2:], ["hm2017-proposed", "hm2017-a1", "hm2017-a2", "hm2017-a3"]):
        cells = [c.strip() for c in line.strip("|").split("|")]
        expect = [
            np.linalg.norm(
                cramer_rao_bound(catalogue.load(name).scaled_to(0.05, "m"), [0, 0, r], 0.02).std_w
            )
            for r in (0.5, 3.0, 10.0)
        ]
        assert cells[0] == name and cells[1:] == [f"{v:.4g}" for v in expect]
    assert "= 6.000" in _text(out["scaling"])
