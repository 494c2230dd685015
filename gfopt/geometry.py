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

Figures of merit: ``kappa(J)``, the 2-norm condition number (eq 23), and
``GDOP(J) = sqrt(tr (J^T J)^-1)`` (eq 24), split into the angular part
``sqrt(tr [(J^T J)^-1]_{0:3,0:3})`` and the linear part (rows 3-5).

Everything here is written with :mod:`jax.numpy` in float64 and is
differentiable; :func:`analyse` is the checked, user-facing entry point that
returns plain numbers.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from gfopt.errors import RankDeficientError
from gfopt.layout import Layout

if TYPE_CHECKING:
    from jaxtyping import Array, Float

__all__ = [
    "COUPLING_TOL",
    "OMEGA_PRODUCTS",
    "RANK_TOL",
    "UNKNOWNS",
    "LayoutMetrics",
    "analyse",
    "centripetal_matrix",
    "condition_number",
    "coupling_matrix",
    "estimator_matrix",
    "gdop",
    "gdop_lower_bound",
    "gdop_parts",
    "information_matrix",
    "omega_products",
    "regression_matrix",
    "specific_force",
]

#: Order of the unknowns: angular acceleration then linear specific force.
UNKNOWNS = ("wdot_x", "wdot_y", "wdot_z", "a_x", "a_y", "a_z")
#: Order of the centripetal products q(w).
OMEGA_PRODUCTS = ("w_x**2", "w_y**2", "w_z**2", "w_x*w_y", "w_x*w_z", "w_y*w_z")

#: J is treated as rank-deficient when sigma_min / sigma_max falls below this.
RANK_TOL = 1e-9
#: A coupling entry counts as zero (numerically) below this, relative to the
#: layout's size.  The symbolic layer decides exactly.
COUPLING_TOL = 1e-9


def _namespace(*arrays):
    """NumPy for NumPy inputs (no compilation), jax.numpy for anything else.

    The geometry functions are written once against the array API that both
    share, so that they are differentiable and jittable when given JAX arrays
    or tracers, and cheap when given plain arrays (reports, the CLI).
    """
    if all(isinstance(a, (np.ndarray, np.generic, float, int, list, tuple)) for a in arrays):
        return np
    import jax.numpy as jnp  # only here: the CLI's NumPy paths start without JAX

    return jnp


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
    x = xp.concatenate([xp.asarray(w_dot, dtype=xp.float64), xp.asarray(p, dtype=xp.float64)], axis=-1)
    return x @ J.T + omega_products(w) @ K.T


def information_matrix(J: Float[Array, "n 6"]) -> Float[Array, "6 6"]:
    """``J^T J`` (the Fisher information for unit white noise)."""
    return J.T @ J


def estimator_matrix(J: Float[Array, "n 6"]) -> Float[Array, "6 n"]:
    """S = (J^T J)^-1 J^T, the least-squares left inverse (eq 22)."""
    import jax.numpy as jnp

    return jnp.linalg.solve(information_matrix(J), J.T)


def coupling_matrix(
    positions: Float[Array, "n 3"], directions: Float[Array, "n 3"]
) -> Float[Array, "6 6"]:
    """C = S K: ``[w_dot; p] = S a - C q(w)``."""
    J = regression_matrix(positions, directions)
    return estimator_matrix(J) @ centripetal_matrix(positions, directions)


def condition_number(J: Float[Array, "n 6"]) -> Float[Array, ""]:
    """kappa(J) = sigma_max / sigma_min (eq 23)."""
    import jax.numpy as jnp

    s = jnp.linalg.svd(J, compute_uv=False)
    return s[0] / s[-1]


def gdop_parts(J: Float[Array, "n 6"]) -> tuple[Array, Array, Array]:
    """(GDOP, angular GDOP, linear GDOP) from the diagonal of (J^T J)^-1."""
    import jax.numpy as jnp

    diag = jnp.diag(jnp.linalg.inv(information_matrix(J)))
    return jnp.sqrt(jnp.sum(diag)), jnp.sqrt(jnp.sum(diag[:3])), jnp.sqrt(jnp.sum(diag[3:]))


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

    @property
    def decoupled(self) -> dict[str, bool]:
        """``{"angular": ..., "linear": ...}`` (True = free of w terms)."""
        return {"angular": self.decoupled_angular, "linear": self.decoupled_linear}

    @property
    def coupling_label(self) -> str:
        """'none', 'angular', 'linear' or 'both': which parts hold w terms."""
        a, b = not self.decoupled_angular, not self.decoupled_linear
        return {(False, False): "none", (True, False): "angular", (False, True): "linear"}.get(
            (a, b), "both"
        )


def analyse(layout: Layout) -> LayoutMetrics:
    """Compute κ, GDOP (whole, angular, linear), the bound and the coupling.

    Raises:
        RankDeficientError: J has rank below 6; the message names an
            unobservable combination of the unknowns.
    """
    positions = np.asarray(layout.positions)
    directions = np.asarray(layout.directions)
    J = regression_matrix(positions, directions)  # NumPy in, NumPy out: no compilation
    _, s, vt = np.linalg.svd(J)
    if s[-1] <= RANK_TOL * s[0]:
        rank = int(np.sum(s > RANK_TOL * s[0]))
        null = vt[-1]
        k = int(np.argmax(np.abs(null)))
        null = null * np.sign(null[k])
        combo = " + ".join(
            f"{v:.3g}*{name}" for v, name in zip(null, UNKNOWNS) if abs(v) > 1e-6
        ).replace("+ -", "- ")
        raise RankDeficientError(
            f"regression matrix J has rank {rank} < 6; unobservable: {combo}",
            where=f"layout {layout.name}",
        )
    kappa = float(s[0] / s[-1])
    diag = np.diag(np.linalg.inv(J.T @ J))
    C = np.linalg.solve(J.T @ J, J.T) @ centripetal_matrix(positions, directions)
    total, ang, lin = (float(np.sqrt(v)) for v in (diag.sum(), diag[:3].sum(), diag[3:].sum()))
    size = max(1.0, float(np.max(np.abs(positions))))
    tol = COUPLING_TOL * size
    bound = gap = None
    if layout.half_edge is not None:
        bound = gdop_lower_bound(layout.n_sensors, layout.half_edge, triaxial=layout.is_triaxial)
        gap = total - bound
    return LayoutMetrics(
        n_sensors=layout.n_sensors,
        kappa=kappa,
        gdop=total,
        gdop_angular=ang,
        gdop_linear=lin,
        gdop_bound=bound,
        gdop_gap=gap,
        singular_values=tuple(float(v) for v in s),
        coupling=C,
        decoupled_angular=bool(np.all(np.abs(C[:3]) <= tol)),
        decoupled_linear=bool(np.all(np.abs(C[3:]) <= tol)),
    )
