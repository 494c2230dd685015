"""Notebook display: each main object's HTML table and plain-text repr say the same, and say it right."""

from __future__ import annotations

import html
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from gfopt import analyse, catalogue
from gfopt._display import rows
from gfopt.calibrate import Calibration
from gfopt.crb import cramer_rao_bound
from gfopt.simulate import layout_in_metres, simulate


def _table(obj) -> dict[str, str]:
    """The rows of the HTML table, parsed back as label -> value."""
    page = obj._repr_html_()
    assert page.count("<table") == 1 and "</table>" in page
    table = page[page.index("<table") : page.index("</table>") + len("</table>")]
    root = ET.fromstring(table)
    return {tr.find("th").text: tr.find("td").text for tr in root.iter("tr")}


def _text(obj) -> dict[str, str]:
    """The plain-text repr parsed back as label -> value (two spaces or more separate them)."""
    lines = repr(obj).splitlines()
    assert lines[0].startswith("<") and lines[0].endswith(">")
    return dict(re.split(r"\s{2,}", line.strip(), maxsplit=1) for line in lines[1:])


def _same(obj) -> dict[str, str]:
    table, text = _table(obj), _text(obj)
    assert table == text  # the HTML and the text say the same, row for row
    assert list(table) == [label for label, _ in rows(obj)[1]]
    return table


def test_layout():
    lay = catalogue.load("hm2017-proposed")
    shown = _same(lay)
    assert shown["name"] == "hm2017-proposed"
    assert shown["elements"] == "12 accelerometers"
    assert shown["chips"] == "4 (c1, c2, c3, c4)"
    assert shown["cube edge"] == "2 normalised"
    assert shown["triaxial chips"] == "yes"
    assert shown["content hash"] == lay.content_hash()[:12]


def test_layout_with_gyros_and_its_picture():
    lay = catalogue.load("mimu4444-corners")
    shown = _same(lay)
    assert shown["elements"] == "24 accelerometers, 24 gyros"
    page = lay._repr_html_()
    svg = ET.fromstring(page[page.index("<svg") : page.index("</svg>") + len("</svg>")])
    ns = "{http://www.w3.org/2000/svg}"
    groups = [g for g in svg.iter(f"{ns}g") if "element" in g.get("class", "")]
    assert len(groups) == lay.n_sensors
    gyros = [g for g in groups if g.get("class") == "element gyro"]
    assert len(gyros) == 24
    # Gyros are squares with dashed lines; accelerometers dots with solid lines.
    assert all(
        g.find(f"{ns}rect") is not None and g.find(f"{ns}line").get("stroke-dasharray")
        for g in gyros
    )
    accs = [g for g in groups if g.get("class") == "element accelerometer"]
    assert all(
        g.find(f"{ns}circle") is not None and not g.find(f"{ns}line").get("stroke-dasharray")
        for g in accs
    )
    tips = [g.find(f"{ns}title").text for g in groups]
    assert tips[0] == f"{lay.ids[0]} (chip {lay.chips[0]}, {lay.kinds[0]})"
    # 12 cube edges drawn, no scripts or external references.
    assert len([e for e in svg.iter(f"{ns}line") if e.get("class") == "edge"]) == 12
    assert "<script" not in page and "href" not in page


def test_picture_follows_the_directions():
    from gfopt._display import _iso

    lay = catalogue.load("hm2017-proposed")
    page = lay._repr_html_()
    drawn = re.findall(
        r"<g class='element[^>]*>.*?<line x1='([-\d.]+)' y1='([-\d.]+)' "
        r"x2='([-\d.]+)' y2='([-\d.]+)'",
        page,
    )
    assert len(drawn) == 12
    for (x1, y1, x2, y2), d in zip(drawn, lay.directions):
        # The line on the page is the isometric projection of the sensing direction.
        u = np.array([float(x2) - float(x1), float(y2) - float(y1)])
        v = np.array(_iso(d))
        if np.linalg.norm(v) < 1e-9:
            continue
        cos = u @ v / (np.linalg.norm(u) * np.linalg.norm(v))
        assert cos > 0.99, (u, v)


def test_metrics():
    lay = catalogue.load("hm2017-a1")
    m = analyse(lay)
    shown = _same(m)
    assert shown["GDOP"] == f"{m.gdop:.4g}"
    assert shown["kappa"] == f"{m.kappa:.4g}"
    assert shown["coupled parts"] == m.coupling_label
    assert shown["elements"] == str(lay.n_sensors)


def test_crb():
    lay = catalogue.load("hm2017-proposed").scaled_to(0.05, "m")
    bound = cramer_rao_bound(lay, [0.0, 0.0, 3.0], 0.01)
    shown = _same(bound)
    assert shown["Fisher rank"] == "9 of 9"
    assert shown["std w bound (rad/s)"] == "(" + ", ".join(f"{v:.3g}" for v in bound.std_w) + ")"
    at_rest = cramer_rao_bound(lay, [0.0, 0.0, 0.0], 0.01)
    shown = _same(at_rest)
    assert shown["Fisher rank"] == f"{at_rest.rank} of 9" and at_rest.rank < 9
    assert shown["unobservable"] == ", ".join(at_rest.unobservable)
    assert "unbounded" in shown["std w bound (rad/s)"]


def test_calibration_says_failed_and_why():
    n = 12
    cal = Calibration(
        layout_hash="ab" * 32,
        layout_name="unit",
        ids=tuple(f"a{i}" for i in range(n)),
        bias=np.linspace(-0.1, 0.2, n),
        scale_factor=np.full(n, 1e-3),
        directions=np.eye(3)[np.arange(n) % 3],
        positions=np.zeros((n, 3)),
        gravity=9.80665,
        status="failed",
        failures=("static chi2/dof 7.1 > 2",),
    )
    shown = _same(cal)
    assert shown["status"] == "failed: static chi2/dof 7.1 > 2"
    assert shown["accelerometer bias (m/s^2)"] == "-0.1 .. 0.2"
    assert shown["accelerometer scale factor (ppm)"] == "1000"
    assert shown["gravity (m/s^2)"] == "9.80665"
    ok = cal.__class__(**{**cal.__dict__, "status": "ok", "failures": (), "gravity": None})
    assert _same(ok)["status"] == "ok"
    assert _same(ok)["gravity (m/s^2)"] == "standard (rate table)"


def test_simulated_run():
    lay = layout_in_metres(catalogue.load("hm2017-proposed"), 0.05)
    run = simulate(lay, duration=2.0, rate_hz=50.0, seed=4)
    shown = _same(run)
    assert shown["samples"] == "101 at 50 Hz (2 s)"
    assert shown["seed"] == "4"
    assert shown["scenario"] == "rotating-table"
    assert shown["elements"] == "12"
    assert shown["true |w| (rad/s)"].startswith("0 .. ")


def test_search_result():
    from gfopt.search import SearchProblem, search

    result = search(SearchProblem(7, mount="faces", aligned=True), seed=0)
    shown = _same(result)
    assert shown["GDOP (best found)"] == f"{result.gdop:.4g}"
    assert shown["decoupled"] == ("yes" if result.feasible else "no")
    assert shown["gap to bound"] == ("none" if result.gap is None else f"{result.gap:.4g}")
    assert "<svg" in result._repr_html_()  # the layout found, drawn


def test_values_are_escaped():
    lay = catalogue.load("hm2017-proposed").replace(name="a<b & c>")
    assert _same(lay)["name"] == "a<b & c>"
    assert html.escape("a<b & c>") in lay._repr_html_()


def test_no_display_for_other_types():
    with pytest.raises(TypeError, match="no display for int"):
        rows(3)
