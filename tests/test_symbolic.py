"""Symbolic layer against the numeric layer, and its printers."""

from __future__ import annotations

import json
import time
from datetime import timedelta

import numpy as np
import pytest
import sympy as sp
from helpers import layouts, random_layout
from hypothesis import given, settings
from hypothesis import strategies as st

from gfopt import Layout, RankDeficientError, symbolic
from gfopt import analyse as numeric_analyse
from gfopt.catalogue import load, names
from gfopt.export.tables import layout_record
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
    # the paper's layouts snap to exact values on the cube; the real boards are in metres
    assert (exact.snapped and exact.on_cube) == name.startswith("hm2017")
    layout = layout.accelerometers()
    numeric = _numeric(layout)
    for key in "JKSC":
        got = exact.numeric(key, edge=layout.cube_edge)
        assert np.allclose(got, numeric[key], atol=1e-12, rtol=1e-12), key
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


# -- every layout answered fast; labels that say what was shown (exact / snapped / numeric)

_EXACT_ROTATIONS = (
    np.eye(3),
    np.array([[np.sqrt(0.5), np.sqrt(0.5), 0], [-np.sqrt(0.5), np.sqrt(0.5), 0], [0, 0, 1]]),
    np.array([[1, 0, 0], [0, 0.6, 0.8], [0, -0.8, 0.6]]),
    np.array([[1, 2, 2], [2, 1, -2], [-2, 2, -1]]) / 3,
    np.array([[1, 0, 0], [0, 0.5, np.sqrt(0.75)], [0, -np.sqrt(0.75), 0.5]]),
)


def _exact_triads(rng, m, noise=0.0):
    """m chips at short rational points (q <= 1000) with exact rotations, moved by `noise`."""
    centres = rng.integers(-1000, 1001, size=(m, 3)) / 1000.0
    centres = np.clip(centres + noise * rng.choice([-1, 1], size=(m, 3)), -1, 1)
    axes = [_EXACT_ROTATIONS[k] for k in rng.integers(len(_EXACT_ROTATIONS), size=m)]
    return Layout.from_chips(centres, axes, cube_edge=2.0)


@st.composite
def _any_layout(draw):
    """Layouts of 6 to 96 elements: random floats, short exact numbers, or nearly exact ones."""
    kind = draw(st.sampled_from(["random", "metres", "exact", "nearly"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(6, 96))
    if kind in ("exact", "nearly"):
        return kind, _exact_triads(rng, max(2, n // 3), 5e-10 if kind == "nearly" else 0.0)
    layout = random_layout(rng, n)
    if kind == "metres":  # off a cube, small: values near many short fractions
        layout = Layout(
            ids=layout.ids,
            positions=layout.positions * 0.01,
            directions=layout.directions,
            length_unit="m",
        )
    return kind, layout


@pytest.fixture(scope="module")
def warm():
    """First calls pay for imports and caches; the deadline is about the work."""
    layout_record(load("hm2017-a3"), equations=True)
    layout_record(random_layout(np.random.default_rng(0), 6), equations=True)


@given(_any_layout())
@settings(max_examples=8, deadline=timedelta(seconds=5))
def test_any_layout_is_answered_fast_and_labelled_by_what_was_shown(warm, case):
    """What `gfopt show --json` computes, within 5 s a layout (issue: a 6-element layout
    kept it busy for minutes), with the decision checked against the float C."""
    kind, layout = case
    try:
        metrics = numeric_analyse(layout)
    except RankDeficientError:
        return  # refused with a message (tested in test_geometry)
    record = layout_record(layout, equations=True)
    C = metrics.coupling
    expected = {"random": "numeric", "metres": "numeric", "exact": "exact", "nearly": "snapped"}
    assert record["decoupling_check"] == expected[kind]
    residual = record["coupling_residual"]
    assert residual == {"angular": np.abs(C[:3]).max(), "linear": np.abs(C[3:]).max()}
    if kind == "nearly":
        assert 4e-10 < record["max_snap_distance"] < 6e-10
    if kind == "exact":
        exact = symbolic.analyse(layout)
        assert np.allclose(exact.numeric("C", edge=2.0), C, atol=1e-9)
        S = np.linalg.pinv(metrics_j(layout))  # independent: SVD pseudo-inverse
        assert np.allclose(exact.numeric("S", edge=2.0), S, atol=1e-9)


def metrics_j(layout):
    return np.hstack([np.cross(layout.positions, layout.directions), layout.directions])


def test_a_six_element_layout_in_metres_is_answered_fast():
    """The reproducer: one coordinate (0.0080443...) lies 3e-10 from 2 sqrt(6)/609, which
    used to put every exact operation over QQ<sqrt 6> with 50-digit rationals."""
    rng = np.random.default_rng(4)
    positions = rng.uniform(-0.01, 0.01, (6, 3))
    directions = rng.normal(size=(6, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    layout = Layout(
        ids=tuple(f"a{i}" for i in range(1, 7)),
        positions=positions,
        directions=directions,
        length_unit="m",
    )
    assert symbolic.snap_value(positions[3, 1])[1]  # the accidental snap is still there
    start = time.perf_counter()
    check = symbolic.decoupling_check(layout)
    assert time.perf_counter() - start < 5
    assert check.kind == "numeric" and check.max_snap_distance is None
    assert not check.angular and not check.linear


def test_a_layout_moved_off_its_exact_values_is_snapped_not_exact():
    base = load("hm2017-proposed")
    moved_positions = np.array(base.positions)
    moved_positions[[0, 4, 8], [0, 1, 2]] += 5e-10  # one axis of three chips, each by 5e-10
    moved = Layout(
        ids=base.ids, positions=moved_positions, directions=base.directions, cube_edge=2.0
    )
    check = symbolic.decoupling_check(moved)
    assert check.kind == "snapped" and check.decoupled == {"angular": True, "linear": True}
    assert check.max_snap_distance == pytest.approx(5e-10, rel=1e-3)
    C = np.asarray(numeric_analyse(moved).coupling)
    assert max(check.residual) == pytest.approx(np.abs(C).max()) and np.abs(C).max() > 1e-11
    assert symbolic.decoupling_check(base).kind == "exact"
    assert symbolic.decoupling_check(base).max_snap_distance == 0.0


@given(
    st.lists(
        st.tuples(st.integers(-20, 20), st.integers(1, 9), st.integers(0, 3)),
        min_size=2,
        max_size=2,
    )
)
def test_surd_arithmetic_agrees_with_sympy(parts):
    from gfopt._surds import Surd

    surds = (1, sp.sqrt(2), sp.sqrt(3), sp.sqrt(6))
    exprs = [sp.Rational(p, q) * surds[k] for p, q, k in parts]
    x, y = (Surd.from_expr(e) for e in exprs)
    assert sp.expand((x * y).to_expr() - exprs[0] * exprs[1]) == 0
    assert sp.expand((x + y).to_expr() - exprs[0] - exprs[1]) == 0
    if exprs[0] != 0:
        assert sp.simplify(x.inverse().to_expr() * exprs[0] - 1) == 0
