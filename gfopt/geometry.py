"""Numeric layer: regression matrix, centripetal terms, estimator and metrics.

Notation (the paper's eqs 20-24).  An element at body position ``r`` with unit
sensing direction ``theta`` on a rigid body with angular rate ``w`` reads the
specific force

    a = theta^T p + theta^T [w_dot x] r + theta^T [w x]^2 r
      = [(r x theta)^T, theta^T] [w_dot; p] + K(r, theta) . q(w),

where ``p`` is the specific force at the body origin and
``q(w) = (wx^2, wy^2, wz^2, wx wy, wx wz, wy wz)``.  For N elements,
``a = J [w_dot; p] + K q(w)`` with the regression matrix ``J`` (N x 6, row
``i = [(r_i x theta_i)^T, theta_i^T]``) and the centripetal matrix ``K``
(N x 6).  Least squares gives ``[w_dot; p] = S a - C q(w)`` with
``S = (J^T J)^-1 J^T`` and the coupling matrix ``C = S K`` (6 x 6).  A layout
is *non-recursive* (decoupled) in its angular part when rows 0-2 of ``C``
vanish and in its linear part when rows 3-5 vanish.

``S`` is computed from a QR factorisation ``J = Q R`` as ``R^-1 Q^T`` (never
from the normal equations, which square the condition number), and
``(J^T J)^-1 = S S^T``.

Figures of merit: ``kappa(J)``, the 2-norm condition number (eq 23), and
``GDOP(J) = sqrt(tr (J^T J)^-1)`` (eq 24), split into the angular part
``sqrt(tr [(J^T J)^-1]_{0:3,0:3})`` and the linear part (rows 3-5).

This module is the one home of J, K, S, C, the metrics, the decoupling
tolerance and the coupling label.  Each array function is written once
against the array API that NumPy and :mod:`jax.numpy` share: NumPy in gives
NumPy out (no compilation), JAX arrays or tracers in give JAX arrays out
(differentiable, jittable).  :func:`analyse` is the checked, user-facing entry
point that returns plain numbers.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from gfopt import _display
from gfopt.errors import RankDeficientError
from gfopt.layout import Layout

if TYPE_CHECKING:
    from jaxtyping import Array, Float

__all__ = [
    "COUPLING_TOL",
    "DECOUPLING_KINDS",
    "KAPPA_LIMIT",
    "OMEGA_PRODUCTS",
    "RANK_TOL",
    "SAMPLE_UNKNOWNS",
    "UNKNOWNS",
    "DecouplingCheck",
    "LayoutMetrics",
    "SampleObservability",
    "analyse",
    "centripetal_matrix",
    "check_rank",
    "condition_number",
    "coupling_label",
    "coupling_matrix",
    "coupling_residual",
    "coupling_tolerance",
    "decoupled_parts",
    "estimator_matrix",
    "gdop",
    "gdop_lower_bound",
    "gdop_parts",
    "information_matrix",
    "layout_scale",
    "numeric_check",
    "omega_products",
    "regression_matrix",
    "sample_observability",
    "specific_force",
]

#: Order of the unknowns: angular acceleration then linear specific force.
UNKNOWNS = ("wdot_x", "wdot_y", "wdot_z", "a_x", "a_y", "a_z")
#: Order of the centripetal products q(w).
OMEGA_PRODUCTS = ("w_x**2", "w_y**2", "w_z**2", "w_x*w_y", "w_x*w_z", "w_y*w_z")

#: Largest condition number kappa(J) = sigma_max / sigma_min that :func:`analyse`
#: accepts.  S and C come from a QR solve whose relative round-off is about
#: ``eps * kappa`` (2e-10 at the limit), below :data:`COUPLING_TOL`, so that a
#: decoupling decision at that tolerance still means something beyond it.
KAPPA_LIMIT = 1e6
#: The rank of J is the number of its singular values above ``RANK_TOL * sigma_max``,
#: so a layout beyond :data:`KAPPA_LIMIT` has rank below 6 and is refused.
RANK_TOL = 1.0 / KAPPA_LIMIT
#: The one decoupling tolerance, relative to the layout's scale (see
#: :func:`coupling_tolerance`): an entry of C counts as zero when it is at most
#: this large in the angular rows (dimensionless) and at most this times the
#: layout's scale in the linear rows (which carry a length).  The numeric
#: decoupling decisions in gfopt use this one constant, through
#: :func:`coupling_tolerance` wherever C is in a layout's own units.
COUPLING_TOL = 1e-9

#: How each unobservable unknown reads in an error message.
_UNKNOWN_WORDS = {
    "wdot_x": "angular acceleration about x",
    "wdot_y": "angular acceleration about y",
    "wdot_z": "angular acceleration about z",
    "a_x": "specific force along x",
    "a_y": "specific force along y",
    "a_z": "specific force along z",
}


# -- the decoupling decision ------------------------------------------------------
def layout_scale(positions) -> float:
    """The layout's scale: its largest absolute position coordinate (1 if all are zero)."""
    size = float(np.max(np.abs(np.asarray(positions)))) if np.size(positions) else 0.0
    return size if size > 0 else 1.0


def coupling_tolerance(positions) -> tuple[float, float]:
    """(angular, linear) absolute tolerances on the entries of C for these positions.

    Rows 0-2 of C map ``q(w)`` (1/s^2) to angular acceleration (1/s^2): they
    are dimensionless.  Rows 3-5 map it to specific force and carry a length,
    so they scale with the layout.  Hence ``(COUPLING_TOL, COUPLING_TOL *
    layout_scale(positions))``: the same decision for a layout in any unit.
    """
    return COUPLING_TOL, COUPLING_TOL * layout_scale(positions)


def coupling_residual(C) -> tuple[float, float]:
    """(angular, linear): the largest |entry| of rows 0-2 and of rows 3-5 of C."""
    C = np.asarray(C)
    return float(np.max(np.abs(C[:3]))), float(np.max(np.abs(C[3:])))


def decoupled_parts(C, positions) -> tuple[bool, bool]:
    """(angular decoupled, linear decoupled), decided on floats at :func:`coupling_tolerance`."""
    residual = coupling_residual(C)
    tol = coupling_tolerance(positions)
    return residual[0] <= tol[0], residual[1] <= tol[1]


def coupling_label(decoupled_angular: bool, decoupled_linear: bool) -> str:
    """'none', 'angular', 'linear' or 'both': which parts of the estimator hold w terms."""
    return {(True, True): "none", (False, True): "angular", (True, False): "linear"}.get(
        (bool(decoupled_angular), bool(decoupled_linear)), "both"
    )


#: The kinds of decoupling decision, from strongest to weakest.
DECOUPLING_KINDS = ("exact", "snapped", "numeric")


@dataclasses.dataclass(frozen=True)
class DecouplingCheck:
    """How the decoupling of a layout was decided, and what was decided.

    Attributes:
        kind: ``"exact"``: decided exactly, and the stored coordinates are the
            exact numbers (each is the float nearest its exact value).
            ``"snapped"``: decided exactly for the nearby exact layout that the
            coordinates snap to; the stored layout is off it by up to
            `max_snap_distance`, and its own float C is `residual`.
            ``"numeric"``: the coordinates are not all short exact numbers;
            decided on the float C of the stored layout at
            :func:`coupling_tolerance`.
        angular: True when the angular part (rows 0-2 of C) is free of w terms.
        linear: True when the linear part (rows 3-5 of C) is free of w terms.
        residual: ``(angular, linear)`` largest |C| entry of the stored
            layout, in floats (layout units).
        max_snap_distance: the largest change snapping made to a coordinate
            (positions in units of the half-edge on a cube, else of the
            layout's length unit; directions as unit vectors); 0.0 for
            ``exact``, None for ``numeric``.
    """

    kind: str
    angular: bool
    linear: bool
    residual: tuple[float, float]
    max_snap_distance: float | None

    def __post_init__(self) -> None:
        if self.kind not in DECOUPLING_KINDS:
            raise ValueError(f"kind must be one of {DECOUPLING_KINDS}, got {self.kind!r}")

    @property
    def decoupled(self) -> dict[str, bool]:
        """``{"angular": ..., "linear": ...}`` (True = free of w terms)."""
        return {"angular": self.angular, "linear": self.linear}

    @property
    def label(self) -> str:
        """The coupling label (:func:`coupling_label`)."""
        return coupling_label(self.angular, self.linear)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: kind, decoupled, residual, max_snap_distance."""
        return {
            "kind": self.kind,
            "decoupled": self.decoupled,
            "residual": {"angular": self.residual[0], "linear": self.residual[1]},
            "max_snap_distance": self.max_snap_distance,
        }

    def describe(self) -> str:
        """One phrase saying how the decision was made, for a summary line."""
        worst = max(self.residual)
        if self.kind == "exact":
            return "exact: decided exactly on the stored values"
        if self.kind == "snapped":
            return (
                "snapped: decided exactly for the exact layout within "
                f"{self.max_snap_distance:.1e} of the stored one, whose largest |C| entry is "
                f"{worst:.1e}"
            )
        return (
            "numeric: decided on floats, the coordinates are not short exact numbers; "
            f"largest |C| entry {worst:.1e}"
        )


def numeric_check(C, positions) -> DecouplingCheck:
    """The ``numeric`` :class:`DecouplingCheck` of a float coupling matrix C."""
    angular, linear = decoupled_parts(C, positions)
    return DecouplingCheck("numeric", angular, linear, coupling_residual(C), None)


# -- J, K, S, C ---------------------------------------------------------------------
def _namespace(*arrays):
    """NumPy for NumPy inputs (no compilation), jax.numpy for anything else."""
    if all(isinstance(a, (np.ndarray, np.generic, float, int, list, tuple)) for a in arrays):
        return np
    import jax.numpy as jnp  # only here: the CLI's NumPy paths start without JAX

    return jnp


def _mT(x):
    """Transpose of the last two axes (works on stacks of matrices)."""
    return x.swapaxes(-1, -2)


def regression_matrix(
    positions: Float[Array, "n 3"], directions: Float[Array, "n 3"]
) -> Float[Array, "n 6"]:
    """J (N x 6): row i is ``[(r_i x theta_i)^T, theta_i^T]`` (eq 21)."""
    xp = _namespace(positions, directions)
    positions = xp.asarray(positions, dtype=xp.float64)
    directions = xp.asarray(directions, dtype=xp.float64)
    return xp.concatenate([xp.cross(positions, directions), directions], axis=-1)


def centripetal_matrix(
    positions: Float[Array, "n 3"], directions: Float[Array, "n 3"]
) -> Float[Array, "n 6"]:
    """K (N x 6) with ``theta_i^T [w x]^2 r_i = K_i . q(w)``.

    From ``[w x]^2 r = w (w . r) - |w|^2 r``:
    ``theta^T [w x]^2 r = (theta . w)(r . w) - |w|^2 (theta . r)``, whose
    coefficients on ``q = (wx^2, wy^2, wz^2, wx wy, wx wz, wy wz)`` are
    ``theta_k r_k - theta . r`` for the squares and ``theta_j r_k + theta_k r_j``
    for the products.
    """
    xp = _namespace(positions, directions)
    r = xp.asarray(positions, dtype=xp.float64)
    th = xp.asarray(directions, dtype=xp.float64)
    dot = xp.sum(r * th, axis=-1)
    squares = th * r - dot[..., None]
    products = xp.stack(
        [
            th[..., 0] * r[..., 1] + th[..., 1] * r[..., 0],
            th[..., 0] * r[..., 2] + th[..., 2] * r[..., 0],
            th[..., 1] * r[..., 2] + th[..., 2] * r[..., 1],
        ],
        axis=-1,
    )
    return xp.concatenate([squares, products], axis=-1)


def omega_products(w: Float[Array, "... 3"]) -> Float[Array, "... 6"]:
    """q(w) = (wx^2, wy^2, wz^2, wx wy, wx wz, wy wz)."""
    xp = _namespace(w)
    w = xp.asarray(w, dtype=xp.float64)
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    return xp.stack([x * x, y * y, z * z, x * y, x * z, y * z], axis=-1)


def specific_force(
    positions: Float[Array, "n 3"],
    directions: Float[Array, "n 3"],
    w: Float[Array, "... 3"],
    w_dot: Float[Array, "... 3"],
    p: Float[Array, "... 3"],
) -> Float[Array, "... n"]:
    """Exact readings ``a = J [w_dot; p] + K q(w)`` (eq 21) for batches of states."""
    xp = _namespace(positions, directions, w, w_dot, p)
    J = regression_matrix(positions, directions)
    K = centripetal_matrix(positions, directions)
    x = xp.concatenate(
        [xp.asarray(w_dot, dtype=xp.float64), xp.asarray(p, dtype=xp.float64)], axis=-1
    )
    return x @ _mT(J) + omega_products(w) @ _mT(K)


def information_matrix(J: Float[Array, "n 6"]) -> Float[Array, "6 6"]:
    """``J^T J`` (the Fisher information for unit white noise)."""
    xp = _namespace(J)
    J = xp.asarray(J, dtype=xp.float64)
    return _mT(J) @ J


def estimator_matrix(J: Float[Array, "n 6"]) -> Float[Array, "6 n"]:
    """S = (J^T J)^-1 J^T, the least-squares left inverse (eq 22), as ``R^-1 Q^T`` from ``J = QR``.

    NumPy in, NumPy out; JAX in, JAX out (differentiable for full-rank J).
    Accepts stacks of matrices ``(..., n, 6)``.
    """
    xp = _namespace(J)
    Q, R = xp.linalg.qr(xp.asarray(J, dtype=xp.float64))
    return xp.linalg.solve(R, _mT(Q))


def coupling_matrix(
    positions: Float[Array, "n 3"], directions: Float[Array, "n 3"]
) -> Float[Array, "6 6"]:
    """C = S K: ``[w_dot; p] = S a - C q(w)``."""
    J = regression_matrix(positions, directions)
    return estimator_matrix(J) @ centripetal_matrix(positions, directions)


def condition_number(J: Float[Array, "n 6"]) -> Float[Array, ""]:
    """kappa(J) = sigma_max / sigma_min (eq 23)."""
    xp = _namespace(J)
    s = xp.linalg.svd(xp.asarray(J, dtype=xp.float64), compute_uv=False)
    return s[..., 0] / s[..., -1]


def gdop_parts(J: Float[Array, "n 6"]) -> tuple[Array, Array, Array]:
    """(GDOP, angular GDOP, linear GDOP) from the diagonal of ``(J^T J)^-1 = S S^T``."""
    xp = _namespace(J)
    S = estimator_matrix(J)
    diag = xp.sum(S * S, axis=-1)
    return (
        xp.sqrt(xp.sum(diag, axis=-1)),
        xp.sqrt(xp.sum(diag[..., :3], axis=-1)),
        xp.sqrt(xp.sum(diag[..., 3:], axis=-1)),
    )


def gdop(J: Float[Array, "n 6"]) -> Float[Array, ""]:
    """GDOP(J) = sqrt(tr (J^T J)^-1) (eq 24)."""
    return gdop_parts(J)[0]


def gdop_lower_bound(n_sensors: int, half_edge: float = 1.0, *, triaxial: bool = False) -> float:
    """A lower bound on GDOP for elements inside a cube of half-edge `half_edge`.

    Write ``J^T J = [[A, B], [B^T, D]]`` with ``A = sum m_i m_i^T``
    (``m_i = r_i x theta_i``) and ``D = sum theta_i theta_i^T``.  The diagonal
    blocks of the inverse are inverses of Schur complements, which dominate
    ``A^-1`` and ``D^-1``; and for a positive definite 3 x 3 matrix
    ``tr X^-1 >= 9 / tr X`` (arithmetic against harmonic mean of eigenvalues).
    So ``GDOP^2 >= 9 / tr A + 9 / tr D``.

    * N single-axis elements: ``tr D = N`` and ``|m_i|^2 <= |r_i|^2 <= 3 h^2``,
      so ``GDOP^2 >= 9/N + 3/(N h^2)``.
    * M triaxial chips (N = 3M): each chip adds ``D = I`` and
      ``A = |c|^2 I - c c^T`` (trace ``2 |c|^2 <= 6 h^2``), so
      ``GDOP^2 >= 3/M + 3/(2 M h^2)``.  Four chips at alternate corners of the
      cube (a regular tetrahedron) attain it: ``sqrt(9/8)`` for ``h = 1``.
    """
    if n_sensors < 6:
        raise ValueError(f"at least 6 sensors are needed, got {n_sensors}")
    if not half_edge > 0:
        raise ValueError(f"half-edge must be positive, got {half_edge}")
    h2 = half_edge * half_edge
    if triaxial:
        if n_sensors % 3:
            raise ValueError(f"{n_sensors} elements do not form whole triaxial chips")
        m = n_sensors // 3
        return math.sqrt(3.0 / m + 3.0 / (2.0 * m * h2))
    return math.sqrt(9.0 / n_sensors + 3.0 / (n_sensors * h2))


# -- the checked entry point ----------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class LayoutMetrics:
    """Numbers that describe a layout (all floats in the layout's units)."""

    n_sensors: int
    kappa: float
    gdop: float
    gdop_angular: float
    gdop_linear: float
    gdop_bound: float | None
    gdop_gap: float | None
    singular_values: tuple[float, ...]
    coupling: np.ndarray
    decoupled_angular: bool
    decoupled_linear: bool

    # Display (gfopt/_display.py): an HTML table, and plain text saying the same.
    __repr__ = _display.text_repr
    _repr_html_ = _display.html_repr

    @property
    def decoupled(self) -> dict[str, bool]:
        """``{"angular": ..., "linear": ...}`` (True = free of w terms)."""
        return {"angular": self.decoupled_angular, "linear": self.decoupled_linear}

    @property
    def coupling_label(self) -> str:
        """'none', 'angular', 'linear' or 'both': which parts hold w terms."""
        return coupling_label(self.decoupled_angular, self.decoupled_linear)

    @property
    def coupling_residual(self) -> tuple[float, float]:
        """(angular, linear) largest |C| entry."""
        return coupling_residual(self.coupling)


def _unobservable(null_space: np.ndarray) -> str:
    """Name what the rows of `null_space` (orthonormal, 6 wide) leave unobserved."""
    # Unknowns that lie in the null space on their own (projection of e_k ~ 1).
    alone = [u for k, u in enumerate(UNKNOWNS) if np.sum(null_space[:, k] ** 2) > 1 - 1e-6]
    if alone:
        words = ", ".join(_UNKNOWN_WORDS[u] for u in alone)
        return f"{', '.join(alone)} ({words} {'is' if len(alone) == 1 else 'are'} not observed)"
    null = null_space[-1]
    null = null * np.sign(null[int(np.argmax(np.abs(null)))])
    combo = " + ".join(
        f"{v:.3g}*{name}" for v, name in zip(null, UNKNOWNS) if abs(v) > 1e-6
    ).replace("+ -", "- ")
    return f"{combo} (this combination is not observed)"


def check_rank(J: np.ndarray, where: str) -> np.ndarray:
    """J's singular values, after refusing a J of rank below 6 at :data:`RANK_TOL`.

    Raises:
        RankDeficientError: naming what is not observed, with `where` in front.
    """
    _, s, vt = np.linalg.svd(J)
    if len(s) == 6 and s[-1] > RANK_TOL * s[0]:
        return s
    rank = int(np.sum(s > RANK_TOL * s[0])) if s[0] > 0 else 0
    kappa = s[0] / s[-1] if len(s) == 6 and s[-1] > 0 else math.inf
    raise RankDeficientError(
        f"regression matrix J has rank {rank} < 6 (kappa {kappa:.3g}; the limit is "
        f"{KAPPA_LIMIT:.0e}); unobservable: {_unobservable(vt[rank:])}",
        where=where,
    )


def analyse(layout: Layout) -> LayoutMetrics:
    """Compute κ, GDOP (whole, angular, linear), the bound and the coupling.

    Raises:
        RankDeficientError: J has rank below 6, counting singular values below
            ``RANK_TOL * sigma_max`` as zero (i.e. κ above :data:`KAPPA_LIMIT`);
            the message names what is not observed.

    A layout with gyros is analysed through its accelerometers
    (:meth:`Layout.accelerometers`): these are the gyro-free estimator's numbers.
    """
    layout = layout.accelerometers()
    positions = np.asarray(layout.positions)
    directions = np.asarray(layout.directions)
    J = regression_matrix(positions, directions)  # NumPy in, NumPy out: no compilation
    s = check_rank(J, f"layout {layout.name}")
    total, ang, lin = (float(v) for v in gdop_parts(J))
    C = coupling_matrix(positions, directions)
    decoupled_angular, decoupled_linear = decoupled_parts(C, positions)
    bound = gap = None
    if layout.half_edge is not None:
        bound = gdop_lower_bound(layout.n_sensors, layout.half_edge, triaxial=layout.is_triaxial)
        gap = total - bound
    return LayoutMetrics(
        n_sensors=layout.n_sensors,
        kappa=float(s[0] / s[-1]),
        gdop=total,
        gdop_angular=ang,
        gdop_linear=lin,
        gdop_bound=bound,
        gdop_gap=gap,
        singular_values=tuple(float(v) for v in s),
        coupling=C,
        decoupled_angular=decoupled_angular,
        decoupled_linear=decoupled_linear,
    )


# -- what one sample determines ----------------------------------------------------
#: Relative singular value of the scaled one-sample design below which a
#: combination counts as undetermined (as :data:`gfopt.crb.RANK_TOL`).
SAMPLE_RANK_TOL = 1e-9
#: The unknowns of one gyro-free sample, in order: J's six, then q(w).
SAMPLE_UNKNOWNS = UNKNOWNS + OMEGA_PRODUCTS


@dataclasses.dataclass(frozen=True)
class SampleObservability:
    """What one sample of the accelerometers (and gyros) determines.

    One gyro-free sample is linear in 12 unknowns, ``a = [J K] (wdot, p, q(w))``
    (:data:`SAMPLE_UNKNOWNS`).  The design is scaled so that every column has
    the units of specific force per unit of (layout scale x unknown): the
    angular and centripetal columns are divided by :func:`layout_scale`.

    Attributes:
        rank: rank of the scaled ``[J K]`` (12 when one sample separates all).
        undetermined: the null space as combinations of :data:`SAMPLE_UNKNOWNS`.
        weakest: the three weakest combinations, ``(relative singular value,
            combination)``, weakest first.
        gyro_rank: rank of the gyro directions (3: the gyros measure w alone,
            and q(w) is known); 0 without gyros.
    """

    rank: int
    undetermined: tuple[str, ...]
    weakest: tuple[tuple[float, str], ...]
    gyro_rank: int

    def describe(self) -> list[str]:
        """Lines for ``gfopt show``."""
        lines = [f"one sample, gyro-free: rank {self.rank} of 12 in (wdot, a, w products)"]
        lines += [f"  undetermined: {c}" for c in self.undetermined]
        lines += [f"  weak ({s:.3g} of the strongest): {c}" for s, c in self.weakest]
        lines.append("  w itself only up to its sign: w and -w give the same products")
        if self.gyro_rank:
            lines.append(
                f"with the gyros: w measured directly (rank {self.gyro_rank} of 3), "
                "then J alone gives wdot and a"
            )
        return lines

    def to_dict(self) -> dict[str, Any]:
        return {
            "rank": self.rank,
            "unknowns": list(SAMPLE_UNKNOWNS),
            "undetermined": list(self.undetermined),
            "weakest": [{"relative_singular_value": s, "combination": c} for s, c in self.weakest],
            "gyro_rank": self.gyro_rank,
        }


def _sample_combination(v: np.ndarray) -> str:
    v = v * np.sign(v[int(np.argmax(np.abs(v)))])
    terms = [(c, n) for c, n in zip(v, SAMPLE_UNKNOWNS) if abs(c) > 0.05]
    return " + ".join(f"{c:.2f}*{n}" for c, n in terms).replace("+ -", "- ")


def sample_observability(layout: Layout) -> SampleObservability:
    """What one sample of `layout` leaves undetermined (see :class:`SampleObservability`)."""
    acc = layout.accelerometers()
    positions, directions = np.asarray(acc.positions), np.asarray(acc.directions)
    J = regression_matrix(positions, directions)
    K = centripetal_matrix(positions, directions)
    scale = layout_scale(positions)
    A = np.hstack([J[:, :3] / scale, J[:, 3:], K / scale])
    _, s, vt = np.linalg.svd(A, full_matrices=True)
    s = np.concatenate([s, np.zeros(12 - len(s))])
    rel = s / s[0]
    rank = int(np.sum(rel > SAMPLE_RANK_TOL))
    undetermined = tuple(_sample_combination(v) for v in vt[rank:])
    weakest = tuple(
        (float(rel[k]), _sample_combination(vt[k])) for k in range(rank - 1, max(rank - 4, 0), -1)
    )
    gyro = np.asarray(layout.directions)[list(layout.gyro_indices)]
    gyro_rank = int(np.linalg.matrix_rank(gyro)) if len(gyro) else 0
    return SampleObservability(rank, undetermined, weakest, gyro_rank)
