"""The catalogue reproduces the paper's numbers and equations."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from gfopt import analyse, symbolic
from gfopt.catalogue import load, names
from gfopt.errors import GfoptError

L = symbolic.L
wx, wy, wz = symbolic.W


def _sym(*ids):
    return [sp.Symbol(i) for i in ids]


def _printed_digits(value: float) -> int:
    text = repr(float(value))
    return len(text.split(".")[1]) if "." in text else 0


#: The paper's layouts (the other entries are real boards, in metres).
PAPER = ("hm2017-proposed", "hm2017-a1", "hm2017-a2", "hm2017-a3")


def test_entries_and_sources():
    assert names() == (*PAPER, "mimu4444-corners", "mimu4444")
    for layout in map(load, PAPER):
        assert layout.source["paper"].startswith("S. M. Hoseini and A. Moradi")
        assert layout.source["figure"] and layout.source["equations"]
        assert {"kappa", "gdop", "decoupled"} <= set(layout.reported)
        assert layout.cube_edge == 2.0 and layout.length_unit == "normalised"
        assert layout.notes  # every entry records how it was reconstructed
    with pytest.raises(GfoptError, match="unknown catalogue name 'nope'"):
        load("nope")


@pytest.mark.parametrize("name", PAPER)
def test_metrics_match_the_printed_digits(name):
    layout = load(name)
    metrics = analyse(layout)
    for key, value in (("kappa", metrics.kappa), ("gdop", metrics.gdop)):
        printed = layout.reported[key]
        # Within one unit of the last printed digit: the paper rounds most values,
        # cuts one (A2's kappa) and double-rounds another (A3's GDOP); see the notes.
        assert abs(value - printed) < 10.0 ** -_printed_digits(printed), (key, value, printed)


@pytest.mark.parametrize(
    ("name", "kappa", "gdop"),
    [
        ("hm2017-proposed", sp.sqrt(2), sp.sqrt(sp.Rational(9, 8))),
        ("hm2017-a1", sp.Integer(1), sp.sqrt(3)),
        ("hm2017-a2", sp.sqrt(sp.Rational(3, 2)), sp.sqrt(sp.Rational(5, 2))),
        ("hm2017-a3", sp.Integer(2), sp.sqrt(26) / 4),
    ],
)
def test_exact_metrics(name, kappa, gdop):
    layout = load(name)
    J = symbolic.analyse(layout).J.subs(L, 2)
    info = J.T * J
    assert sp.simplify(sp.sqrt(info.inv().trace()) - gdop) == 0
    eig = [sp.nsimplify(e) for e in info.eigenvals()]
    assert sp.simplify(sp.sqrt(max(eig) / min(eig)) - kappa) == 0


@pytest.mark.parametrize("name", PAPER)
def test_coupling_pattern_matches_the_paper(name):
    layout = load(name)
    assert symbolic.analyse(layout).decoupled == layout.reported["decoupled"]
    assert analyse(layout).decoupled == layout.reported["decoupled"]


def test_proposed_layout_gives_equations_25_and_26_term_by_term():
    a = {f"a{i}{j}": sp.Symbol(f"a{i}{j}") for i in range(1, 5) for j in range(1, 4)}
    g = lambda *names_: sum(a[n] for n in names_)
    paper = {
        "a_x": sp.Rational(1, 4) * (-a["a12"] + a["a22"] + a["a32"] - a["a42"]),
        "a_y": sp.Rational(1, 4) * (a["a11"] - a["a21"] + a["a31"] - a["a41"]),
        "a_z": sp.Rational(1, 4) * (a["a13"] + a["a23"] - a["a33"] - a["a43"]),
        "wdot_x": (-g("a11", "a13") + g("a21", "a23", "a31", "a33") - g("a41", "a43")) / (4 * L),
        "wdot_y": (-g("a12", "a13") + g("a22", "a23") - g("a32", "a33") + g("a42", "a43"))
        / (4 * L),
        "wdot_z": (g("a11", "a21", "a32", "a42") - g("a12", "a22", "a31", "a41")) / (4 * L),
    }
    exact = symbolic.analyse(load("hm2017-proposed"))
    for unknown, expected in paper.items():
        got = sp.expand(exact.equations[unknown])
        want = sp.expand(expected)
        # Term by term: the same signals with the same coefficients, nothing else.
        assert got.as_coefficients_dict() == want.as_coefficients_dict(), unknown


def test_appendix_a1_equations():
    a1, a2, a3, a4, a5, a6 = _sym("a1", "a2", "a3", "a4", "a5", "a6")
    eq = symbolic.analyse(load("hm2017-a1")).equations
    # The paper's system with its L (the half-edge) written as L/2 (L = edge).
    h = L / 2
    r = sp.sqrt(2) / 4
    paper = {
        "a_x": h * wz * wy - r * (a6 + a5 - a2 - a1),
        "a_y": h * wx * wz + r * (a6 - a4 + a3 + a1),
        "a_z": h * wx * wy + r * (a5 + a4 + a3 + a2),
        "wdot_x": r / h * (a1 - a2 + a5 - a6),
        "wdot_y": -r / h * (a1 - a3 + a4 + a6),
        "wdot_z": r / h * (a2 - a3 - a4 + a5),
    }
    for unknown, expected in paper.items():
        assert sp.simplify(eq[unknown] - expected) == 0, unknown


def test_appendix_a2_equations():
    a = _sym(*(f"a{i}" for i in range(1, 10)))
    eq = symbolic.analyse(load("hm2017-a2")).equations
    third = sp.Rational(1, 3)  # the paper prints 1/2 for a_y and a_z: a misprint (see notes)
    paper = {
        "a_x": third * (a[0] - a[1] + a[6]),
        "a_y": third * (a[2] - a[3] + a[7]),
        "a_z": third * (a[4] - a[5] + a[8]),
        "wdot_x": -wy * wz + (a[4] + a[5]) / L,
        "wdot_y": -wx * wz + (a[0] + a[1]) / L,
        "wdot_z": -wx * wy + (a[2] + a[3]) / L,
    }
    for unknown, expected in paper.items():
        assert sp.simplify(eq[unknown] - expected) == 0, unknown


def test_appendix_a3_equations():
    s = {f"a{i}{j}": sp.Symbol(f"a{i}{j}") for i in range(1, 5) for j in range(1, 4)}
    R = sp.Rational
    eq = symbolic.analyse(load("hm2017-a3")).equations
    printed = {  # as printed, less the duplicated tail of a_z
        "a_x": R(3, 16) * s["a11"]
        + R(1, 16) * s["a12"]
        + R(1, 8) * s["a13"]
        + R(3, 16) * s["a21"]
        - R(1, 16) * s["a22"]
        - R(1, 8) * s["a23"]
        + R(1, 4) * s["a31"]
        + R(3, 8) * s["a41"]
        - L / 4 * wz * wx
        - L / 8 * wy * wx,
        "a_y": R(1, 5) * (s["a12"] + s["a22"] + s["a32"])
        - R(1, 10) * s["a33"]
        + R(2, 5) * s["a42"]
        + R(1, 10) * s["a43"]
        - L / 5 * wz * wy
        + L / 10 * wz**2
        - L / 10 * wy**2,
        "a_z": R(1, 4) * (s["a13"] + s["a23"] + s["a33"] + s["a43"]) + L / 4 * (wy**2 + wx**2),
        "wdot_y": R(1, 2) * wx * wy
        + (s["a11"] - s["a12"] - 2 * s["a13"] + s["a21"] + s["a22"] + 2 * s["a23"] - 2 * s["a41"])
        / (4 * L),
    }
    for unknown, expected in printed.items():
        assert sp.simplify(eq[unknown] - expected) == 0, unknown
    # Rows with printing errors, as corrected in the entry's notes.
    corrected = {
        "wdot_x": R(1, 5) * (2 * wz**2 + wy * wz - 2 * wy**2)
        - (s["a12"] + s["a22"] + s["a32"] + 2 * s["a33"] - 3 * s["a42"] - 2 * s["a43"]) / (5 * L),
        "wdot_z": -R(1, 2) * wx * wz
        - R(1, 4) * wx * wy
        + (
            -s["a11"]
            + 5 * s["a12"]
            + 2 * s["a13"]
            - s["a21"]
            - 5 * s["a22"]
            - 2 * s["a23"]
            + 4 * s["a31"]
            - 2 * s["a41"]
        )
        / (8 * L),
    }
    for unknown, expected in corrected.items():
        assert sp.simplify(eq[unknown] - expected) == 0, unknown


def test_proposed_layout_beats_the_baselines_on_gdop_but_not_on_kappa():
    """The paper claims larger kappa and GDOP for every baseline; A1's kappa is smaller."""
    proposed = analyse(load("hm2017-proposed"))
    for name in ("hm2017-a1", "hm2017-a2", "hm2017-a3"):
        assert analyse(load(name)).gdop > proposed.gdop
    assert analyse(load("hm2017-a1")).kappa < proposed.kappa
    assert np.isclose(analyse(load("hm2017-a2")).kappa, np.sqrt(1.5))
