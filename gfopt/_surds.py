"""Exact arithmetic in Q(sqrt 2, sqrt 3): the numbers snapped layouts are made of.

A snapped coordinate is ``p/q * s`` with ``s`` in 1, sqrt 2, sqrt 3, sqrt 6
(:func:`gfopt.symbolic.snap_value`), and the exact rational of a float is
``p/q``.  Every entry of J, K, J^T J, its inverse, S and C is then a number
``a + b sqrt 2 + c sqrt 3 + d sqrt 6`` with rational a, b, c, d: a field
element with four :class:`fractions.Fraction` components.  Working on these
directly (instead of sympy expressions or an algebraic-field domain, whose
primitive element and minimal polynomial make every operation expensive)
keeps the exact layer linear in the number of elements.
"""

from __future__ import annotations

import math
from fractions import Fraction

import sympy as sp

__all__ = ["Surd", "least_squares", "matmul", "solve", "to_matrix", "transpose"]

_ZERO = Fraction(0)
#: The basis surds, in component order.
_BASIS = (sp.Integer(1), sp.sqrt(2), sp.sqrt(3), sp.sqrt(6))
_INDEX = {b: k for k, b in enumerate(_BASIS)}


class Surd:
    """``a + b sqrt 2 + c sqrt 3 + d sqrt 6`` with rational a, b, c, d (immutable)."""

    __slots__ = ("v",)

    def __init__(self, a=_ZERO, b=_ZERO, c=_ZERO, d=_ZERO) -> None:
        self.v = (Fraction(a), Fraction(b), Fraction(c), Fraction(d))

    @classmethod
    def from_expr(cls, expr: sp.Expr) -> Surd:
        """A sympy ``Rational`` or ``Rational * sqrt(k)`` (k = 2, 3, 6) as a field element."""
        coeff, surd = sp.sympify(expr).as_coeff_Mul()
        if surd not in _INDEX or not coeff.is_Rational:
            raise ValueError(f"{expr} is not a rational multiple of 1, sqrt 2, sqrt 3 or sqrt 6")
        parts = [_ZERO] * 4
        parts[_INDEX[surd]] = Fraction(int(coeff.p), int(coeff.q))
        return cls(*parts)

    def to_expr(self) -> sp.Expr:
        """The number as a sympy expression (a sum of rational multiples of the surds)."""
        return sp.Add(
            *(sp.Rational(x.numerator, x.denominator) * b for x, b in zip(self.v, _BASIS) if x)
        )

    def __bool__(self) -> bool:
        return any(self.v)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Surd) and self.v == other.v

    def __hash__(self) -> int:
        return hash(self.v)

    def __repr__(self) -> str:
        return f"Surd({self.to_expr()})"

    def __add__(self, other: Surd) -> Surd:
        return Surd(*(x + y for x, y in zip(self.v, other.v)))

    def __sub__(self, other: Surd) -> Surd:
        return Surd(*(x - y for x, y in zip(self.v, other.v)))

    def __neg__(self) -> Surd:
        return Surd(*(-x for x in self.v))

    def __mul__(self, other: Surd) -> Surd:
        # sqrt2 sqrt3 = sqrt6, sqrt2 sqrt6 = 2 sqrt3, sqrt3 sqrt6 = 3 sqrt2.
        a, b, c, d = self.v
        e, f, g, h = other.v
        return Surd(
            a * e + 2 * b * f + 3 * c * g + 6 * d * h,
            a * f + b * e + 3 * (c * h + d * g),
            a * g + c * e + 2 * (b * h + d * f),
            a * h + d * e + b * g + c * f,
        )

    def inverse(self) -> Surd:
        """``1 / x`` by two conjugations: over sqrt 2, then over sqrt 3."""
        a, b, c, d = self.v
        # x = (a + c r3) + (b + d r3) r2; x * x' = m + n r3 with x' = (a + c r3) - (b + d r3) r2.
        conj2 = Surd(a, -b, c, -d)
        m = a * a + 3 * c * c - 2 * b * b - 6 * d * d
        n = 2 * a * c - 4 * b * d
        norm = m * m - 3 * n * n
        if norm == 0:
            raise ZeroDivisionError("inverse of zero")
        return conj2 * Surd(m / norm, 0, -n / norm, 0)


def transpose(a: list[list[Surd]]) -> list[list[Surd]]:
    return [list(col) for col in zip(*a)]


def matmul(a: list[list[Surd]], b: list[list[Surd]]) -> list[list[Surd]]:
    """The matrix product of two lists of rows."""
    cols = transpose(b)
    out = []
    for row in a:
        out.append([_dot(row, col) for col in cols])
    return out


def _dot(x: list[Surd], y: list[Surd]) -> Surd:
    total = Surd()
    for p, q in zip(x, y):
        if p and q:
            total = total + p * q
    return total


def solve(g: list[list[Surd]], b: list[list[Surd]]) -> list[list[Surd]]:
    """``g^-1 b`` by Gauss-Jordan elimination (g square and invertible)."""
    n = len(g)
    rows = [list(g[i]) + list(b[i]) for i in range(n)]
    for col in range(n):
        pivot = next((r for r in range(col, n) if rows[r][col]), None)
        if pivot is None:
            raise ZeroDivisionError("singular matrix")
        rows[col], rows[pivot] = rows[pivot], rows[col]
        inv = rows[col][col].inverse()
        rows[col] = [x * inv for x in rows[col]]
        for r in range(n):
            factor = rows[r][col]
            if r != col and factor:
                rows[r] = [x - factor * y for x, y in zip(rows[r], rows[col])]
    return [row[n:] for row in rows]


def _ints(x: Surd, scale: int) -> tuple[int, int, int, int]:
    return tuple(int(c * scale) for c in x.v)


def _imul(x: tuple, y: tuple) -> tuple[int, int, int, int]:
    a, b, c, d = x
    e, f, g, h = y
    return (
        a * e + 2 * b * f + 3 * c * g + 6 * d * h,
        a * f + b * e + 3 * (c * h + d * g),
        a * g + c * e + 2 * (b * h + d * f),
        a * h + d * e + b * g + c * f,
    )


def _imatmul(a: list[list[tuple]], b: list[list[tuple]]) -> list[list[tuple]]:
    """Product of matrices of integer-component numbers."""
    cols = list(zip(*b))
    out = []
    for row in a:
        out_row = []
        for col in cols:
            acc = [0, 0, 0, 0]
            for x, y in zip(row, col):
                if any(x) and any(y):
                    p = _imul(x, y)
                    acc[0] += p[0]
                    acc[1] += p[1]
                    acc[2] += p[2]
                    acc[3] += p[3]
            out_row.append(tuple(acc))
        out.append(out_row)
    return out


def _lcm_of_denominators(rows: list[list[Surd]]) -> int:
    return math.lcm(1, *(c.denominator for row in rows for x in row for c in x.v))


def least_squares(
    j: list[list[Surd]], k: list[list[Surd]]
) -> tuple[list[list[Surd]], list[list[Surd]]]:
    """``S = (J^T J)^-1 J^T`` and ``C = S K``, exactly.

    Fraction-free where it matters: with ``d`` the common denominator of J
    and K and ``G_int = (dJ)^T (dJ)``, ``G_int^-1 = A / delta`` (A integer);
    then ``S = d A (dJ)^T / delta`` and ``C = A (dJ)^T (dK) / delta``, so the
    N-long products run on integers and only 6 x 6 work needs fractions.
    """
    d = _lcm_of_denominators(j + k)
    j_int = [[_ints(x, d) for x in row] for row in j]
    k_int = [[_ints(x, d) for x in row] for row in k]
    jt_int = [list(col) for col in zip(*j_int)]
    g_int = _imatmul(jt_int, j_int)
    n = len(g_int)
    identity = [[Surd(1) if r == c else Surd() for c in range(n)] for r in range(n)]
    g_inv = solve([[Surd(*x) for x in row] for row in g_int], identity)
    delta = _lcm_of_denominators(g_inv)
    a = [[_ints(x, delta) for x in row] for row in g_inv]
    p = _imatmul(a, jt_int)
    s = [[Surd(*(Fraction(c * d, delta) for c in x)) for x in row] for row in p]
    c = [[Surd(*(Fraction(v, delta) for v in x)) for x in row] for row in _imatmul(p, k_int)]
    return s, c


def to_matrix(a: list[list[Surd]]) -> sp.Matrix:
    """A sympy matrix of the same numbers."""
    return sp.Matrix([[x.to_expr() for x in row] for row in a])
