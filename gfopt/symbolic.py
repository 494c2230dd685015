"""Symbolic layer: exact J, K, S, C and the closed-form estimator equations.

The numeric layer (:mod:`gfopt.geometry`) answers in floating point; this
module answers exactly, with sympy, where the layout allows it.  Each
coordinate of a layout is first *snapped* to a short exact number where one
lies within :data:`SNAP_TOL` (a rational with a small denominator, or such a
rational times ``sqrt(2)``, ``sqrt(3)`` or ``sqrt(6)``; a direction snaps when
its three components do and the result has exact length 1).  Three cases,
reported as a :class:`gfopt.geometry.DecouplingCheck`:

``exact``
    Every coordinate snaps, and every stored float is its exact value (to
    rounding): the matrices, equations and decoupling are exact for the
    stored layout.
``snapped``
    Every coordinate snaps, but some stored value is off its exact value by
    more than rounding: the answer is exact for the nearby exact layout, and
    the check gives the largest distance moved and the float residual of the
    stored layout.
``numeric``
    Some coordinate does not snap (an optimiser's output, measured data): S
    and C come from the numeric layer in floats, the equations carry
    coefficients rounded to 10 significant digits and the decoupling is
    decided on the float C at :func:`gfopt.geometry.coupling_tolerance`.
    No exact arithmetic runs on long rationals, so this answers in a time
    that grows only with N.

When the layout lives on a cube, positions are written as multiples of
``L/2`` with the symbol ``L`` for the cube edge.  Because ``J = [L/2 M, D]``
with dimensionless ``M = r_hat x theta``, ``J^T J = T G T`` with
``T = diag(L/2 I, I)``; hence ``S = T^-1 G^-1 J_hat^T`` and ``C = S K =
diag(I, L/2 I) C_hat``: the exact work is done once on numbers and ``L`` is
attached at the end.

The equations are those of the paper's eqs (25)-(26) and its appendix:

    unknown = sum_j S[unknown, j] a_j - sum_k C[unknown, k] q_k(w),

in the sensor ids, ``L`` and ``w_x, w_y, w_z``.  A part (angular: rows 0-2,
linear: rows 3-5) is *non-recursive* when its rows of ``C`` are zero; the
terms that remain are listed as offending terms.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from collections.abc import Callable, Mapping
from fractions import Fraction

import numpy as np
import sympy as sp
from sympy.core.mul import _keep_coeff

from gfopt import _surds
from gfopt._surds import Surd
from gfopt.geometry import (
    UNKNOWNS,
    DecouplingCheck,
    LayoutMetrics,
    centripetal_matrix,
    coupling_residual,
    coupling_tolerance,
    estimator_matrix,
    numeric_check,
    regression_matrix,
)
from gfopt.layout import Layout

__all__ = [
    "L",
    "Q",
    "SNAP_TOL",
    "DecouplingCheck",
    "SymbolicAnalysis",
    "W",
    "analyse",
    "decoupling",
    "decoupling_check",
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
_ROOTS = tuple(float(s) for s in _SURDS)
_MAX_DENOMINATOR = 1000
#: Largest change snapping may make to a coordinate: positions in units of the
#: half-edge on a cube (else of the length unit), directions as unit vectors.
SNAP_TOL = 1e-9


def snap_value(value: float, tolerance: float = SNAP_TOL) -> tuple[sp.Expr, bool]:
    """The shortest exact number within `tolerance` of `value`, if there is one.

    Tries ``p/q * s`` for ``s`` in 1, sqrt(2), sqrt(3), sqrt(6) with
    ``q <= 1000``.  Returns ``(expr, True)`` on success and
    ``(Rational(value), False)`` (the float's exact binary value) otherwise.
    """
    v = float(value)
    if v == 0.0:
        return sp.Integer(0), True
    for surd, root in zip(_SURDS, _ROOTS):
        ratio = Fraction(v / root).limit_denominator(_MAX_DENOMINATOR)
        # A float pre-check (with slack for its rounding) spares building sympy numbers.
        if abs(ratio.numerator) <= 10**6 and abs(float(ratio) * root - v) <= 2 * tolerance:
            candidate = sp.Rational(ratio.numerator, ratio.denominator) * surd
            if abs(float(candidate) - v) <= tolerance:
                return candidate, True
    return sp.Rational(v), False


@dataclasses.dataclass(frozen=True)
class ExactGeometry:
    """Exact positions (dimensionless, in units of ``scale``) and directions.

    ``snapped``: every coordinate snapped (and every direction to an exact
    unit vector).  ``max_distance``: the largest change snapping made to a
    coordinate that snapped (0.0 without snapping).  ``stored_exact``: every
    coordinate snapped and each stored float is its exact value to rounding.
    """

    positions: sp.Matrix  # N x 3, dimensionless when on a cube (units of L/2)
    directions: sp.Matrix  # N x 3
    scale: sp.Expr  # L/2 on a cube, else 1 (positions already in the layout's unit)
    snapped: bool
    max_distance: float = 0.0
    stored_exact: bool = False


def _snap_row(values: np.ndarray, tolerance: float, unit: bool):
    """Snap one row; returns (exprs, all snapped, largest move, all within rounding)."""
    exprs, ok = zip(*(snap_value(v, tolerance) for v in values))
    exprs, snapped = list(exprs), all(ok)
    if unit and snapped and sp.expand(sum(x * x for x in exprs)) != 1:
        snapped = False  # not an exact unit vector: no exact direction nearby
    moves = [abs(float(e) - float(v)) for e, v, k in zip(exprs, values, ok) if k]
    rounding = all(m <= 2 * np.spacing(abs(float(v))) for m, v in zip(moves, values))
    return exprs, snapped, max(moves, default=0.0), snapped and rounding


def exact_geometry(
    layout: Layout, *, snap: bool = True, tolerance: float = SNAP_TOL
) -> ExactGeometry:
    """Exact positions and directions of `layout`.

    Args:
        snap: snap values to short exact numbers (see :func:`snap_value`);
            otherwise use the exact rational value of each float.
        tolerance: largest change snapping may make to a coordinate.

    Values that do not snap are kept as the exact rationals of the floats
    (and then ``snapped`` is False).  Only the accelerometers enter.
    """
    layout = layout.accelerometers()
    half = layout.half_edge
    positions = np.asarray(layout.positions) / (half if half else 1.0)
    scale = L / 2 if half else sp.Integer(1)
    if not snap:
        exact = lambda rows: sp.Matrix([[sp.Rational(float(v)) for v in row] for row in rows])
        return ExactGeometry(exact(positions), exact(layout.directions), scale, False)
    rows = [_snap_row(row, tolerance, unit=False) for row in positions]
    rows += [_snap_row(row, tolerance, unit=True) for row in np.asarray(layout.directions)]
    n = layout.n_sensors
    return ExactGeometry(
        positions=sp.Matrix([r[0] for r in rows[:n]]),
        directions=sp.Matrix([r[0] for r in rows[n:]]),
        scale=scale,
        snapped=all(r[1] for r in rows),
        max_distance=max(r[2] for r in rows),
        stored_exact=all(r[3] for r in rows),
    )


def snap_layout(layout: Layout, tolerance: float = SNAP_TOL) -> Layout:
    """`layout` with every coordinate that snaps replaced by the float of its snapped value."""
    geom = exact_geometry(layout, snap=True, tolerance=tolerance)
    half = layout.half_edge or 1.0
    pos = np.array(geom.positions.evalf(20).tolist(), dtype=np.float64) * half
    dirs = np.array(geom.directions.evalf(20).tolist(), dtype=np.float64)
    return layout.replace(positions=pos, directions=dirs)


def _cross(r: sp.Matrix, t: sp.Matrix) -> list[sp.Expr]:
    return [r[1] * t[2] - r[2] * t[1], r[2] * t[0] - r[0] * t[2], r[0] * t[1] - r[1] * t[0]]


def _centripetal_row(r: sp.Matrix, t: sp.Matrix) -> list[sp.Expr]:
    dot = r[0] * t[0] + r[1] * t[1] + r[2] * t[2]
    return [
        t[0] * r[0] - dot,
        t[1] * r[1] - dot,
        t[2] * r[2] - dot,
        t[0] * r[1] + t[1] * r[0],
        t[0] * r[2] + t[2] * r[0],
        t[1] * r[2] + t[2] * r[1],
    ]


def _field_rows(geom: ExactGeometry) -> tuple[list[list[Surd]], list[list[Surd]]]:
    """Rows of J_hat and K_hat (positions in units of the scale) in exact arithmetic."""
    to_field = lambda m: [[Surd.from_expr(e) for e in m.row(i)] for i in range(m.rows)]
    rows_j, rows_k = [], []
    for r, t in zip(to_field(geom.positions), to_field(geom.directions)):
        rows_j.append(_cross(r, t) + t)
        rows_k.append(_centripetal_row(r, t))
    return rows_j, rows_k


def _scaled_jk(J_hat, K_hat, s):
    """``J = J_hat diag(s I, I)`` and ``K = s K_hat``: the scale ``s`` (``L/2`` on a cube) attached."""
    if s == 1:
        return J_hat, K_hat
    J = sp.Matrix(J_hat.rows, 6, lambda i, k: J_hat[i, k] * s if k < 3 else J_hat[i, k])
    return J, K_hat.applyfunc(lambda e: e * s)


def _scaled_sc(S_hat, C_hat, s):
    """``S = diag(I/s, I) S_hat`` and ``C = diag(I, s I) C_hat``, entry by entry."""
    if s == 1:
        return S_hat, C_hat
    S = sp.Matrix(6, S_hat.cols, lambda r, j: S_hat[r, j] / s if r < 3 else S_hat[r, j])
    C = sp.Matrix(6, 6, lambda r, k: C_hat[r, k] * s if r >= 3 else C_hat[r, k])
    return S, C


def _terms(C: sp.Matrix) -> dict[str, tuple[str, ...]]:
    """The w terms ``-C[row, k] q_k`` of each unknown whose coefficient is not zero."""
    return {
        u: tuple(str(-C[row, k] * Q[k]) for k in range(6) if C[row, k] != 0)
        for row, u in enumerate(UNKNOWNS)
    }


def _exact_coupling(geom: ExactGeometry) -> sp.Matrix:
    """The exact C (with the scale attached) of exact geometry."""
    _, c_rows = _surds.least_squares(*_field_rows(geom))
    s = geom.scale
    return sp.Matrix(6, 6, lambda r, k: c_rows[r][k].to_expr() * (s if r >= 3 else 1))


@dataclasses.dataclass(frozen=True)
class SymbolicAnalysis:
    """Matrices and equations of a layout, exact where :attr:`decoupling` says so.

    ``J``, ``K``, ``S``, ``C`` carry the symbol :data:`L` when the layout
    lives on a cube.  ``equations`` maps each unknown (``wdot_x`` ...
    ``a_z``) to its expression in the sensor ids, ``L`` and ``w_x, w_y, w_z``.

    ``decoupling`` says how the decoupling was decided (``exact``,
    ``snapped`` or ``numeric``, see the module docstring).  In the
    ``numeric`` case (``rounded``) J and K are the exact rationals of the
    stored floats, S and C are floats, the equations carry coefficients
    rounded to 10 significant digits and ``offending_terms`` lists the w
    terms above :func:`gfopt.geometry.coupling_tolerance`;
    ``exact_offending_terms`` gives the exact answer for the stored binary
    values (computed on first use, in rational arithmetic).
    """

    layout_name: str
    sensor_ids: tuple[str, ...]
    equations: Mapping[str, sp.Expr]
    offending_terms: Mapping[str, tuple[str, ...]]
    decoupling: DecouplingCheck
    rounded: bool
    snapped: bool
    on_cube: bool
    #: Makes (J, K, S, C) on first use: a report needs the equations, not the matrices.
    _matrices: Callable[[], tuple[sp.Matrix, ...]] = dataclasses.field(
        default=None, repr=False, compare=False
    )
    _stored: ExactGeometry | None = dataclasses.field(default=None, repr=False, compare=False)

    @functools.cached_property
    def _made(self) -> tuple[sp.Matrix, ...]:
        return self._matrices()

    @property
    def J(self) -> sp.Matrix:
        """The regression matrix (N x 6)."""
        return self._made[0]

    @property
    def K(self) -> sp.Matrix:
        """The centripetal matrix (N x 6)."""
        return self._made[1]

    @property
    def S(self) -> sp.Matrix:
        """The estimator matrix (6 x N)."""
        return self._made[2]

    @property
    def C(self) -> sp.Matrix:
        """The coupling matrix (6 x 6)."""
        return self._made[3]

    @property
    def check(self) -> str:
        """How the decoupling was decided: ``"exact"``, ``"snapped"`` or ``"numeric"``."""
        return self.decoupling.kind

    @functools.cached_property
    def exact_offending_terms(self) -> Mapping[str, tuple[str, ...]]:
        """The w terms of the exact C of the stored values, even where they did not snap."""
        if self._stored is None:
            return self.offending_terms
        return _terms(_exact_coupling(self._stored))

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
        """True when wdot is free of w terms (rows 0-2 of C vanish)."""
        return self.decoupling.angular

    @property
    def decoupled_linear(self) -> bool:
        """True when p is free of w terms (rows 3-5 of C vanish)."""
        return self.decoupling.linear

    @property
    def decoupled(self) -> dict[str, bool]:
        return self.decoupling.decoupled

    def numeric(self, name: str, edge: float | None = None) -> np.ndarray:
        """Matrix `name` (J, K, S or C) as floats, with ``L = edge`` (default: the layout's)."""
        matrix = getattr(self, name)
        subs = {L: edge} if edge is not None else {}
        return np.array(matrix.subs(subs).evalf(30).tolist(), dtype=np.float64)


def _signal_sum(coeffs: list[Surd], signals: list[sp.Symbol], factor: sp.Expr) -> sp.Expr:
    """``factor * sum_j coeffs_j a_j`` with the rational content of the coefficients pulled out.

    E.g. ``(-a11 - a13 + a21 + a23)/(4*L)``: the gcd of every rational part
    goes in front (with the surd, when all coefficients are multiples of one),
    each coefficient is written out over 1, sqrt 2, sqrt 3, sqrt 6.
    """
    parts = [c for x in coeffs for c in x.v if c]
    if not parts:
        return sp.Integer(0)
    g = Fraction(math.gcd(*(c.numerator for c in parts)), math.lcm(*(c.denominator for c in parts)))
    used = {k for x in coeffs for k, c in enumerate(x.v) if c}
    common = _SURDS[used.pop()] if len(used) == 1 else sp.Integer(1)  # e.g. all multiples of sqrt 2
    terms = [
        sp.Rational(c / g) * (surd / common) * a
        for x, a in zip(coeffs, signals)
        for c, surd in zip(x.v, _SURDS)
        if c
    ]
    # As factor_terms writes it: the rational in front of an unexpanded sum.
    return _keep_coeff(sp.Rational(g), sp.Add(*terms) * factor * common)


def _exact_equations(s_rows: list[list[Surd]], C: sp.Matrix, signals, scale) -> dict[str, sp.Expr]:
    """``unknown = sum_j S[unknown, j] a_j - sum_k C[unknown, k] q_k`` (S_hat rows, scaled C)."""
    equations: dict[str, sp.Expr] = {}
    for row, unknown in enumerate(UNKNOWNS):
        signal_part = _signal_sum(s_rows[row], signals, 1 / scale if row < 3 else sp.Integer(1))
        omega_terms = [-C[row, k] * Q[k] for k in range(6) if C[row, k] != 0]
        equations[unknown] = sp.Add(*omega_terms, signal_part)
    return equations


def _rounded_equations(S_hat, C_hat, scale, signals, significant, digits: int = 10):
    """Equations with coefficients rounded to `digits`; w terms only where `significant`."""
    equations: dict[str, sp.Expr] = {}
    offending: dict[str, tuple[str, ...]] = {}
    for row, unknown in enumerate(UNKNOWNS):
        coeffs = S_hat[row]
        keep = np.abs(coeffs) > 1e-12 * np.max(np.abs(coeffs))
        # Angular rows: S = S_hat / (L/2), C = C_hat; linear rows: S = S_hat, C = (L/2) C_hat.
        # The number in the factor (1/2) goes into the float (exactly: a power of two).
        s_factor, c_factor = (1 / scale, sp.Integer(1)) if row < 3 else (sp.Integer(1), scale)
        (s_num, s_sym), (c_num, c_sym) = s_factor.as_coeff_Mul(), c_factor.as_coeff_Mul()
        omega = [
            sp.Mul(sp.Float(-C_hat[row, k] * float(c_num), digits), c_sym, Q[k])
            for k in range(6)
            if significant[row, k]
        ]
        signal = [
            sp.Mul(sp.Float(v * float(s_num), digits), s_sym, a)
            for v, a, k in zip(coeffs, signals, keep)
            if k
        ]
        # Unevaluated, so that the printers keep the sensors in layout order.
        equations[unknown] = sp.Add(*omega, *signal, evaluate=False)
        offending[unknown] = tuple(str(t) for t in omega)
    return equations, offending


def _exact_analysis(layout: Layout, metrics: LayoutMetrics, geom: ExactGeometry, snap: bool):
    """The analysis of a layout whose coordinates are all exact numbers."""
    rows_j, rows_k = _field_rows(geom)
    s_rows, c_rows = _surds.least_squares(rows_j, rows_k)
    C = _scaled_sc(sp.zeros(6, 1), _surds.to_matrix(c_rows), geom.scale)[1]
    terms = _terms(C)
    exact = geom.stored_exact or not snap
    check = DecouplingCheck(
        kind="exact" if exact else "snapped",
        angular=not any(terms[u] for u in UNKNOWNS[:3]),
        linear=not any(terms[u] for u in UNKNOWNS[3:]),
        residual=coupling_residual(metrics.coupling),
        max_snap_distance=0.0 if exact else geom.max_distance,
    )
    signals = [sp.Symbol(i) for i in layout.ids]

    def matrices():
        J, K = _scaled_jk(_surds.to_matrix(rows_j), _surds.to_matrix(rows_k), geom.scale)
        return J, K, _scaled_sc(_surds.to_matrix(s_rows), C, geom.scale)[0], C

    return SymbolicAnalysis(
        layout_name=layout.name,
        sensor_ids=layout.ids,
        equations=_exact_equations(s_rows, C, signals, geom.scale),
        offending_terms=terms,
        decoupling=check,
        rounded=False,
        snapped=geom.snapped,
        on_cube=layout.half_edge is not None,
        _matrices=matrices,
    )


def _numeric_analysis(layout: Layout, metrics: LayoutMetrics):
    """The analysis of a layout some of whose coordinates are not short exact numbers.

    The exact answer on the floats' binary values carries round-off terms of
    order 1e-16, which say nothing about the design, and costs rational
    arithmetic on long numbers: S and C come from floats instead.
    """
    stored = exact_geometry(layout, snap=False)
    half = layout.half_edge or 1.0
    positions = np.asarray(layout.positions)
    hat_positions = positions / half
    J_num = regression_matrix(hat_positions, layout.directions)
    S_hat = estimator_matrix(J_num)
    C_hat = S_hat @ centripetal_matrix(hat_positions, layout.directions)
    tol = np.array(coupling_tolerance(positions))[[0, 0, 0, 1, 1, 1], None]
    significant = np.abs(metrics.coupling) > tol
    signals = sp.Matrix([sp.Symbol(i) for i in layout.ids])
    equations, offending = _rounded_equations(S_hat, C_hat, stored.scale, signals, significant)

    def matrices():  # J and K exact (rationals of the floats), S and C floats
        J_hat, K_hat = (_surds.to_matrix(m) for m in _field_rows(stored))
        S_C = _scaled_sc(sp.Matrix(S_hat), sp.Matrix(C_hat), stored.scale)
        return (*_scaled_jk(J_hat, K_hat, stored.scale), *S_C)

    return SymbolicAnalysis(
        layout_name=layout.name,
        sensor_ids=layout.ids,
        equations=equations,
        offending_terms=offending,
        decoupling=numeric_check(metrics.coupling, positions),
        rounded=True,
        snapped=False,
        on_cube=layout.half_edge is not None,
        _matrices=matrices,
        _stored=stored,
    )


def analyse(layout: Layout, *, snap: bool = True, tolerance: float = SNAP_TOL) -> SymbolicAnalysis:
    """J, K, S, C, equations and decoupling of `layout`, exact where it can be.

    With `snap`, coordinates are snapped to short exact numbers (see the
    module docstring for the three outcomes); without, the exact rationals
    of the stored floats are used throughout (exact, and slower).

    Raises:
        RankDeficientError: (via the numeric check first) when rank J < 6.
    """
    from gfopt.geometry import analyse as numeric_analyse

    layout = layout.accelerometers()  # the gyro-free estimator's equations
    metrics = numeric_analyse(layout)  # rank check with a clear message
    geom = exact_geometry(layout, snap=snap, tolerance=tolerance)
    if snap and not geom.snapped:
        return _numeric_analysis(layout, metrics)
    return _exact_analysis(layout, metrics, geom, snap)


def decoupling_check(layout: Layout, *, tolerance: float = SNAP_TOL) -> DecouplingCheck:
    """How `layout` is decoupled and how that was decided (``exact``, ``snapped``, ``numeric``).

    The entry point for reports (``gfopt show``, the search summary): a small
    typed record with the decision per part, the float residual of the
    stored layout and the largest distance snapping moved it.
    """
    return analyse(layout, tolerance=tolerance).decoupling


def decoupling(layout: Layout, *, snap: bool = True) -> dict[str, bool]:
    """Which parts of the estimator are free of w terms (see :func:`decoupling_check`)."""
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
