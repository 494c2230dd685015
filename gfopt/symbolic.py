"""Symbolic layer: exact J, K, S, C and the closed-form estimator equations.

The numeric layer (:mod:`gfopt.geometry`) answers in floating point; this
module answers exactly, with sympy.  Each coordinate of a layout is first
*snapped* to a short exact number where one lies within a tolerance (a
rational with a small denominator, or such a rational times ``sqrt(2)``,
``sqrt(3)`` or ``sqrt(6)``); values that do not snap are taken as the exact
rational the float encodes, so the exact result is still the exact answer for
the layout as stored.

When the layout lives on a cube, positions are written as multiples of
``L/2`` with the symbol ``L`` for the cube edge.  Because ``J = [L/2 M, D]``
with dimensionless ``M = r_hat x theta``, ``J^T J = T G T`` with
``T = diag(L/2 I, I)``; hence ``S = T^-1 G^-1 J_hat^T`` and ``C = S K =
diag(I, L/2 I) C_hat``: the exact work is done once on numbers and ``L`` is
attached at the end.

The equations are those of the paper's eqs (25)-(26) and its appendix:

    unknown = sum_j S[unknown, j] a_j - sum_k C[unknown, k] q_k(w),

in the sensor ids, ``L`` and ``w_x, w_y, w_z``.  A part (angular: rows 0-2,
linear: rows 3-5) is *non-recursive* exactly when its rows of ``C`` are
identically zero; the terms that remain are listed as offending terms.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping

import numpy as np
import sympy as sp
from sympy.polys.matrices import DomainMatrix

from gfopt.geometry import UNKNOWNS
from gfopt.layout import Layout

__all__ = [
    "L",
    "Q",
    "SymbolicAnalysis",
    "W",
    "analyse",
    "decoupling",
    "equations_json",
    "equations_latex",
    "equations_text",
    "exact_geometry",
    "parse_equations",
    "snap_layout",
    "snap_value",
]

#: The cube edge.
L = sp.Symbol("L", positive=True)
#: Angular rate components.
W = sp.symbols("w_x w_y w_z", real=True)
#: q(w) in the order of gfopt.geometry.OMEGA_PRODUCTS.
Q = (W[0] ** 2, W[1] ** 2, W[2] ** 2, W[0] * W[1], W[0] * W[2], W[1] * W[2])

_SURDS = (sp.Integer(1), sp.sqrt(2), sp.sqrt(3), sp.sqrt(6))
_MAX_DENOMINATOR = 1000


def snap_value(value: float, tolerance: float = 1e-9) -> tuple[sp.Expr, bool]:
    """The shortest exact number within `tolerance` of `value`, if there is one.

    Tries ``p/q * s`` for ``s`` in 1, sqrt(2), sqrt(3), sqrt(6) with
    ``q <= 1000``.  Returns ``(expr, True)`` on success and
    ``(Rational(value), False)`` (the float's exact binary value) otherwise.
    """
    v = float(value)
    if v == 0.0:
        return sp.Integer(0), True
    for surd in _SURDS:
        ratio = sp.Rational(v / float(surd)).limit_denominator(_MAX_DENOMINATOR)
        candidate = ratio * surd
        if abs(float(candidate) - v) <= tolerance and abs(ratio.p) <= 10**6:
            return candidate, True
    return sp.Rational(v), False


@dataclasses.dataclass(frozen=True)
class ExactGeometry:
    """Exact positions (dimensionless, in units of ``scale``) and directions."""

    positions: sp.Matrix  # N x 3, dimensionless when on a cube (units of L/2)
    directions: sp.Matrix  # N x 3
    scale: sp.Expr  # L/2 on a cube, else 1 (positions already in the layout's unit)
    snapped: bool


def exact_geometry(layout: Layout, *, snap: bool = True, tolerance: float = 1e-9) -> ExactGeometry:
    """Exact positions and directions of `layout`.

    Args:
        snap: snap values to short exact numbers (see :func:`snap_value`);
            otherwise use the exact rational value of each float.
        tolerance: largest change snapping may make to a coordinate.

    Directions that snap to vectors of exact unit length are kept; a snapped
    direction whose exact length is not 1 is divided by its exact length.
    """
    half = layout.half_edge
    positions = np.asarray(layout.positions) / (half if half else 1.0)
    all_snapped = True

    def exact(v: float) -> sp.Expr:
        nonlocal all_snapped
        if not snap:
            return sp.Rational(float(v))
        e, ok = snap_value(v, tolerance)
        all_snapped &= ok
        return e

    pos = sp.Matrix([[exact(v) for v in row] for row in positions])
    dirs = []
    for row in np.asarray(layout.directions):
        d = sp.Matrix([[exact(v) for v in row]])
        if snap:
            norm2 = sp.nsimplify(sum(x * x for x in d))
            if norm2 != 1:
                d = d / sp.sqrt(norm2)
        dirs.append(d)
    directions = sp.Matrix.vstack(*dirs)
    scale = L / 2 if half else sp.Integer(1)
    return ExactGeometry(pos, directions, scale, all_snapped if snap else False)


def snap_layout(layout: Layout, tolerance: float = 1e-9) -> Layout:
    """`layout` with every coordinate replaced by the float of its snapped value."""
    geom = exact_geometry(layout, snap=True, tolerance=tolerance)
    half = layout.half_edge or 1.0
    pos = np.array(geom.positions.evalf(20).tolist(), dtype=np.float64) * half
    dirs = np.array(geom.directions.evalf(20).tolist(), dtype=np.float64)
    return layout.replace(positions=pos, directions=dirs)


def _cross(r: sp.Matrix, t: sp.Matrix) -> list[sp.Expr]:
    return [r[1] * t[2] - r[2] * t[1], r[2] * t[0] - r[0] * t[2], r[0] * t[1] - r[1] * t[0]]


def _centripetal_row(r: sp.Matrix, t: sp.Matrix) -> list[sp.Expr]:
    dot = sum(r[k] * t[k] for k in range(3))
    return [
        t[0] * r[0] - dot,
        t[1] * r[1] - dot,
        t[2] * r[2] - dot,
        t[0] * r[1] + t[1] * r[0],
        t[0] * r[2] + t[2] * r[0],
        t[1] * r[2] + t[2] * r[1],
    ]


def _simplify(m: sp.Matrix) -> sp.Matrix:
    if all(e.is_Rational for e in m):
        return m
    return m.applyfunc(lambda e: sp.nsimplify(sp.radsimp(sp.expand(e))))


def _solve_exact(G: sp.Matrix, B: sp.Matrix) -> sp.Matrix:
    """G^-1 B exactly, over the smallest domain sympy finds (QQ, QQ<sqrt2>, ...)."""
    dG = DomainMatrix.from_Matrix(G)
    dB = DomainMatrix.from_Matrix(B)
    dG, dB = dG.unify(dB)
    dom = dG.domain
    if dom.is_Field is False:
        dom = dom.get_field()
        dG, dB = dG.convert_to(dom), dB.convert_to(dom)
    return _simplify((dG.inv() * dB).to_Matrix())


@dataclasses.dataclass(frozen=True)
class SymbolicAnalysis:
    """Exact matrices and equations of a layout.

    ``J``, ``K``, ``S``, ``C`` carry the symbol :data:`L` when the layout
    lives on a cube.  ``equations`` maps each unknown (``wdot_x`` ...
    ``a_z``) to its expression in the sensor ids, ``L`` and ``w_x, w_y, w_z``.

    When every coordinate snapped to a short exact number (``snapped``), or
    snapping was switched off (exact rationals of the floats), the
    equations and ``offending_terms`` are exact and so is the decoupling
    decision.  Otherwise the equations carry coefficients rounded to 10
    significant digits (``rounded``), ``offending_terms`` lists only the w terms above
    :data:`gfopt.geometry.COUPLING_TOL` (the decision is then numeric, see
    :attr:`check`), and ``exact_offending_terms`` keeps the exact answer for
    the stored binary values.
    """

    layout_name: str
    sensor_ids: tuple[str, ...]
    J: sp.Matrix
    K: sp.Matrix
    S: sp.Matrix
    C: sp.Matrix
    equations: Mapping[str, sp.Expr]
    offending_terms: Mapping[str, tuple[str, ...]]
    exact_offending_terms: Mapping[str, tuple[str, ...]]
    rounded: bool
    snapped: bool
    on_cube: bool

    @property
    def check(self) -> str:
        """``"exact"`` when the decoupling was decided on exact values, else ``"numeric"``."""
        return "numeric" if self.rounded else "exact"

    @property
    def exactly_decoupled(self) -> dict[str, bool]:
        """The exact decision on the stored values, even where they did not snap."""
        t = self.exact_offending_terms
        return {
            "angular": not any(t[u] for u in UNKNOWNS[:3]),
            "linear": not any(t[u] for u in UNKNOWNS[3:]),
        }

    @property
    def decoupled_angular(self) -> bool:
        """True when wdot is free of w terms (rows 0-2 of C vanish exactly)."""
        return all(not self.offending_terms[u] for u in UNKNOWNS[:3])

    @property
    def decoupled_linear(self) -> bool:
        """True when p is free of w terms (rows 3-5 of C vanish exactly)."""
        return all(not self.offending_terms[u] for u in UNKNOWNS[3:])

    @property
    def decoupled(self) -> dict[str, bool]:
        return {"angular": self.decoupled_angular, "linear": self.decoupled_linear}

    def numeric(self, name: str, edge: float | None = None) -> np.ndarray:
        """Matrix `name` (J, K, S or C) as floats, with ``L = edge`` (default: the layout's)."""
        matrix = getattr(self, name)
        subs = {L: edge} if edge is not None else {}
        return np.array(matrix.subs(subs).evalf(30).tolist(), dtype=np.float64)


def _exact_equations(S, C, signals, q):
    equations: dict[str, sp.Expr] = {}
    for row, unknown in enumerate(UNKNOWNS):
        signal_part = sp.factor_terms(sp.expand((S.row(row) * signals)[0]))
        omega_terms = [-C[row, k] * q[k] for k in range(6) if C[row, k] != 0]
        equations[unknown] = sp.Add(*omega_terms, signal_part)
    return equations


def _rounded_equations(S_hat, C_hat, scale, signals, q, digits: int = 10):
    from gfopt.geometry import COUPLING_TOL

    S_num = np.array(S_hat.evalf(30).tolist(), dtype=np.float64)
    C_num = np.array(C_hat.evalf(30).tolist(), dtype=np.float64)
    equations: dict[str, sp.Expr] = {}
    offending: dict[str, tuple[str, ...]] = {}
    for row, unknown in enumerate(UNKNOWNS):
        coeffs = S_num[row]
        keep = np.abs(coeffs) > 1e-12 * np.max(np.abs(coeffs))
        # Angular rows: S = S_hat / (L/2), C = C_hat; linear rows: S = S_hat, C = (L/2) C_hat.
        s_factor, c_factor = (1 / scale, 1) if row < 3 else (1, scale)
        omega = [
            -sp.Float(C_num[row, k], digits) * c_factor * q[k]
            for k in range(6)
            if abs(C_num[row, k]) > COUPLING_TOL
        ]
        signal = [
            sp.Float(v, digits) * s_factor * a for v, a, k in zip(coeffs, signals, keep) if k
        ]
        # Unevaluated, so that the printers keep the sensors in layout order.
        equations[unknown] = sp.Add(*omega, *signal, evaluate=False)
        offending[unknown] = tuple(str(t) for t in omega)
    return equations, offending


def analyse(layout: Layout, *, snap: bool = True, tolerance: float = 1e-9) -> SymbolicAnalysis:
    """Exact J, K, S, C, equations and decoupling of `layout`.

    Raises:
        RankDeficientError: (via the numeric check first) when rank J < 6.
    """
    from gfopt.geometry import analyse as numeric_analyse

    numeric_analyse(layout)  # rank check with a clear message
    geom = exact_geometry(layout, snap=snap, tolerance=tolerance)
    n = layout.n_sensors
    rows_m, rows_d, rows_k = [], [], []
    for i in range(n):
        r = geom.positions.row(i)
        t = geom.directions.row(i)
        rows_m.append(_cross(r, t))
        rows_d.append(list(t))
        rows_k.append(_centripetal_row(r, t))
    J_hat = sp.Matrix([m + d for m, d in zip(rows_m, rows_d)])
    K_hat = sp.Matrix(rows_k)
    G = _simplify(J_hat.T * J_hat)
    S_hat = _solve_exact(G, J_hat.T)
    C_hat = _simplify(S_hat * K_hat)
    s = geom.scale
    T = sp.diag(s, s, s, 1, 1, 1)
    T_inv = sp.diag(1 / s, 1 / s, 1 / s, 1, 1, 1)
    J = J_hat * T
    K = K_hat * s
    S = T_inv * S_hat
    C = sp.diag(1, 1, 1, s, s, s) * C_hat
    signals = sp.Matrix([sp.Symbol(i) for i in layout.ids])
    q = sp.Matrix(Q)
    exact_terms = {
        u: tuple(str(sp.simplify(-C[row, k] * q[k])) for k in range(6) if C[row, k] != 0)
        for row, u in enumerate(UNKNOWNS)
    }
    rounded = snap and not geom.snapped
    if not rounded:
        equations, offending = _exact_equations(S, C, signals, q), exact_terms
    else:
        # Coordinates that are not short exact numbers (an optimiser's output): the exact
        # answer on the floats' binary values carries round-off terms of order 1e-16, which
        # say nothing about the design.  Print rounded coefficients and the w terms that
        # are numerically significant; `exact_offending_terms` keeps the exact answer.
        equations, offending = _rounded_equations(S_hat, C_hat, s, signals, q)
    return SymbolicAnalysis(
        layout_name=layout.name,
        sensor_ids=layout.ids,
        J=J,
        K=K,
        S=S,
        C=C,
        equations=equations,
        offending_terms=offending,
        exact_offending_terms=exact_terms,
        rounded=rounded,
        snapped=geom.snapped,
        on_cube=layout.half_edge is not None,
    )


def decoupling(layout: Layout, *, snap: bool = True) -> dict[str, bool]:
    """Exactly which parts of the estimator are free of w terms."""
    return analyse(layout, snap=snap).decoupled


# -- printers -------------------------------------------------------------------
_LHS_TEXT = {
    "wdot_x": "wdot_x",
    "wdot_y": "wdot_y",
    "wdot_z": "wdot_z",
    "a_x": "a_x",
    "a_y": "a_y",
    "a_z": "a_z",
}
_LHS_LATEX = {
    "wdot_x": r"\dot{\omega}_x",
    "wdot_y": r"\dot{\omega}_y",
    "wdot_z": r"\dot{\omega}_z",
    "a_x": "a_x",
    "a_y": "a_y",
    "a_z": "a_z",
}


def _order(analysis: SymbolicAnalysis) -> str | None:
    # Rounded equations are built unevaluated in layout order; exact ones print canonically.
    return "none" if analysis.rounded else None


def _sstr(analysis: SymbolicAnalysis, unknown: str) -> str:
    return sp.sstr(analysis.equations[unknown], order=_order(analysis))


def equations_text(analysis: SymbolicAnalysis) -> str:
    """One line per unknown, ``name = expression`` (sympy's plain printer)."""
    return "\n".join(f"{_LHS_TEXT[u]} = {_sstr(analysis, u)}" for u in UNKNOWNS)


def equations_latex(analysis: SymbolicAnalysis) -> str:
    """A LaTeX ``cases`` block in the paper's notation (``a_{ij}``, ``\\omega``)."""
    names = {W[0]: r"\omega_x", W[1]: r"\omega_y", W[2]: r"\omega_z"}
    lines = [
        f"{_LHS_LATEX[u]} &= "
        f"{sp.latex(analysis.equations[u], symbol_names=names, order=_order(analysis))}"
        for u in UNKNOWNS
    ]
    return "\\begin{aligned}\n" + " \\\\\n".join(lines) + "\n\\end{aligned}"


def equations_json(analysis: SymbolicAnalysis) -> dict[str, str]:
    """``{unknown: expression string}``; each string parses with :func:`sympy.sympify`."""
    return {u: _sstr(analysis, u) for u in UNKNOWNS}


def parse_equations(payload: Mapping[str, str], sensor_ids: tuple[str, ...]) -> dict[str, sp.Expr]:
    """Parse :func:`equations_json` output back into expressions (for checks and tools)."""
    local = {i: sp.Symbol(i) for i in sensor_ids}
    local.update({"L": L, "w_x": W[0], "w_y": W[1], "w_z": W[2]})
    return {u: sp.sympify(payload[u], locals=local) for u in UNKNOWNS}


def to_json_text(analysis: SymbolicAnalysis) -> str:
    """The equations as indented JSON text."""
    return json.dumps(equations_json(analysis), indent=2) + "\n"

