"""Symbolic layer against the numeric layer, and its printers."""

from __future__ import annotations

import json

import numpy as np
import pytest
import sympy as sp
from helpers import layouts
from hypothesis import given, settings

from gfopt import analyse as numeric_analyse
from gfopt import symbolic
from gfopt.catalogue import load, names
from gfopt.geometry import centripetal_matrix, coupling_matrix, estimator_matrix, regression_matrix


def _numeric(layout):
    J = np.asarray(regression_matrix(layout.positions, layout.directions))
    return {
        "J": J,
        "K": np.asarray(centripetal_matrix(layout.positions, layout.directions)),
        "S": np.asarray(estimator_matrix(J)),
        "C": np.asarray(coupling_matrix(layout.positions, layout.directions)),
    }


@pytest.mark.parametrize("name", names())
def test_catalogue_symbolic_equals_numeric(name):
    layout = load(name)
    exact = symbolic.analyse(layout)
    assert exact.snapped and exact.on_cube
    numeric = _numeric(layout)
    for key in "JKSC":
        assert np.allclose(exact.numeric(key, edge=layout.cube_edge), numeric[key], atol=1e-12), key
    flags = numeric_analyse(layout).decoupled
    assert exact.decoupled == flags


@given(layouts(min_n=6, max_n=9))
@settings(max_examples=15)
def test_random_layouts_symbolic_equals_numeric(layout):
    """Exact rational arithmetic on the stored floats reproduces the float results."""
    exact = symbolic.analyse(layout, snap=False)
    numeric = _numeric(layout)
    scale = max(1.0, float(np.max(np.abs(numeric["S"]))))
    for key in "JKSC":
        got = exact.numeric(key, edge=layout.cube_edge)
        assert np.allclose(got, numeric[key], atol=1e-9 * scale, rtol=1e-9), key
    # A random layout is coupled in both parts, exactly and numerically.
    assert exact.decoupled == {"angular": False, "linear": False}
    assert all(exact.offending_terms[u] for u in ("wdot_x", "a_x"))


def test_equations_evaluate_to_the_least_squares_estimate(rng):
    layout = load("hm2017-a3")
    exact = symbolic.analyse(layout)
    numeric = _numeric(layout)
    a = rng.normal(size=layout.n_sensors)
    w = rng.normal(size=3)
    q = np.array([w[0] ** 2, w[1] ** 2, w[2] ** 2, w[0] * w[1], w[0] * w[2], w[1] * w[2]])
    expected = numeric["S"] @ a - numeric["C"] @ q
    subs = {sp.Symbol(i): v for i, v in zip(layout.ids, a)}
    subs.update({symbolic.L: layout.cube_edge, **dict(zip(symbolic.W, w))})
    got = [float(exact.equations[u].subs(subs)) for u in exact.equations]
    assert np.allclose(got, expected, atol=1e-12)


def test_snapping():
    assert symbolic.snap_value(0.7071067811865476) == (sp.sqrt(2) / 2, True)
    assert symbolic.snap_value(-1 / 3) == (sp.Rational(-1, 3), True)
    assert symbolic.snap_value(0.5773502691896258)[0] == sp.sqrt(3) / 3
    value, ok = symbolic.snap_value(0.123456789012345)
    assert not ok and value == sp.Rational(0.123456789012345)
    layout = load("hm2017-a1")
    noisy = layout.replace(directions=layout.directions + 1e-12)
    snapped = symbolic.snap_layout(noisy)
    assert np.array_equal(snapped.directions, layout.directions)


def test_json_printer_parses_back_and_latex_uses_paper_notation():
    layout = load("hm2017-proposed")
    exact = symbolic.analyse(layout)
    payload = json.loads(symbolic.to_json_text(exact))
    assert set(payload) == {"wdot_x", "wdot_y", "wdot_z", "a_x", "a_y", "a_z"}
    parsed = symbolic.parse_equations(payload, layout.ids)
    for unknown, expr in exact.equations.items():
        assert sp.simplify(parsed[unknown] - expr) == 0
    latex = symbolic.equations_latex(exact)
    assert r"\dot{\omega}_x" in latex and "a_{11}" in latex and r"4 L" in latex


def test_layouts_that_do_not_snap_get_rounded_equations_and_a_numeric_check(rng):
    """A rigidly rotated decoupled layout stays decoupled, but its coordinates are
    arbitrary floats: the check is numeric and the equations carry rounded numbers."""
    base = load("hm2017-proposed")
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    rotated = base.replace(
        positions=base.positions @ q.T / np.sqrt(3), directions=base.directions @ q.T
    )
    exact = symbolic.analyse(rotated)
    assert exact.rounded and not exact.snapped and exact.check == "numeric"
    assert exact.decoupled == {"angular": True, "linear": True}
    assert exact.exactly_decoupled == {"angular": False, "linear": False}  # 1e-16 round-off
    numeric = _numeric(rotated)
    a = rng.normal(size=12)
    subs = {sp.Symbol(i): v for i, v in zip(rotated.ids, a)}
    subs[symbolic.L] = rotated.cube_edge
    got = [float(exact.equations[u].subs(subs)) for u in exact.equations]
    assert np.allclose(got, numeric["S"] @ a, rtol=1e-9, atol=1e-9)
    text = symbolic.equations_text(exact)
    assert text.splitlines()[3].startswith("a_x = ") and "a11" in text.splitlines()[3]
    parsed = symbolic.parse_equations(symbolic.equations_json(exact), rotated.ids)
    assert float(parsed["a_x"].subs(subs)) == pytest.approx(got[3])
