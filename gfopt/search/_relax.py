"""Convex relaxations (cvxpy) and certified lower bounds.

**Candidate relaxation** (Joshi & Boyd, "Sensor selection via convex
optimization", IEEE TSP 57(2), 2009).  Take a finite candidate set of
elements ``(r_i, theta_i)`` (a grid of the mount set times a set of
directions) with rows ``j_i = [r_i x theta_i; theta_i]`` and information
``F_i = j_i j_i^T``.  Choosing N of them is relaxed to weights
``0 <= w_i <= 1`` with ``sum w = N``:

* A-optimal: minimise ``tr (sum w_i F_i)^-1`` (``cvxpy.tr_inv``: convex in
  the PSD matrix argument, hence in ``w``; an SDP);
* E-optimal: maximise ``lambda_min(sum w_i F_i)`` (``cvxpy.lambda_min``:
  concave, an SDP).

Every 0/1 selection is feasible, so the A-optimal value is a lower bound on
GDOP^2 of every design drawn from the candidates; and as
``kappa^2 = lambda_max / lambda_min >= (tr M / 6) / lambda_min`` with
``tr M >= N``, the E-optimal value ``l*`` bounds ``kappa >= sqrt(N / (6 l*))``.
Full decoupling ``C = (J^T J)^-1 J^T K = 0`` is ``J^T K = 0``, i.e.
``sum w_i j_i k_i^T = 0``: *linear* in ``w``, so it is added as 36 linear
equalities and the bound stays convex.  (Angular or linear decoupling alone
is not linear in ``w``; those searches are bounded without it.)  Triaxial
chips are candidates as a whole: chip ``i`` at ``c_i`` has
``F_i = G_i G_i^T`` with ``G_i = [[c_i x]; I]`` whatever its rotation.

**Which numbers are bounds.**  A solver's primal objective is accurate only
to its tolerance, so the value reported is the *dual* (Lagrangian) bound
below, evaluated by this module for the solver's dual point; it holds for
any dual point, accurate or not.  Only a solve that ends ``optimal``
contributes a bound (``optimal_inaccurate`` and failures give ``None``);
the primal-dual gap is reported beside it.

**Dual bound of the candidate relaxation.**  For any ``Y >= 0``,
``tr M^-1 >= 2 tr Y^(1/2) - tr(Y M)`` (below), and ``tr(Y M(w)) = sum w_i a_i``
with ``a_i = tr(Y F_i)``.  On the feasible weights ``J^T K(w) = B w = 0``, so
``sum w_i a_i = sum w_i (a_i + (B^T nu)_i)`` for any ``nu``, which is at most
its maximum ``phi`` over ``0 <= w <= 1``, ``sum w = N`` and the point
capacities (a laminar, hence integral, polytope: greedy solves it exactly).
Scaling ``Y`` optimally gives ``GDOP^2 >= (tr Y^(1/2))^2 / phi`` for every
selection.  ``Y = M*^-2`` and ``nu`` from the solver make it tight.  The
E-optimal bound is dual in the same way: ``lambda_min(M) <= tr(Z M) / tr Z``
for any ``Z >= 0``, maximised over the same polytope.

**Certificate over the whole mount set** (no decoupling).  For any
``Y >= 0`` and any design with information ``M = sum_i j_i j_i^T``,
``tr M^-1 >= 2 tr Y^(1/2) - tr(Y M)`` (the minimum over ``M > 0`` of
``tr M^-1 + tr YM`` is ``2 tr Y^(1/2)``), and
``tr(Y M) = sum_i j_i^T Y j_i <= N phi*`` with
``phi* = max over the mount set of j^T Y j``.  Scaling ``Y`` optimally,

    GDOP^2 >= (tr Y^(1/2))^2 / (N phi*).

For free directions ``max_theta j^T Y j = lambda_max(Q(r))`` with
``Q(r) = G(r)^T Y G(r)``; for axis directions it is the largest of the three
diagonal entries.  (for chips, the trace of ``Q``).  Each is a maximum of convex quadratics in
``r`` (``G(r) theta`` is affine in ``r``), hence convex, so over the cube its
maximum is at a corner; every continuous mount set contains the corners and
lies in the cube, so ``phi*`` is the maximum over the 8 corners, exactly (over
the points themselves for ``faces`` and ``corners``).  ``Y = M*^-2`` from the candidate relaxation makes the bound tight
when the candidates contain an optimal support (Kiefer's equivalence
theorem: ``max_x j^T M*^-2 j = tr M*^-1 / N``).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time

import numpy as np

from gfopt.search._cache import cached_arrays
from gfopt.search._candidates import CandidateSet, chip_candidates, chip_rows, element_candidates
from gfopt.search._mounts import AXES, MOUNTS, POINT_CAPACITY
from gfopt.search._problem import SearchProblem

__all__ = ["CandidateSet", "Relaxation", "candidate_set", "certified_bound", "relax"]

#: Relative safety margin on a computed bound (rounding in its float evaluation).
BOUND_MARGIN = 1e-10


def candidate_directions(aligned: bool) -> np.ndarray:
    """Directions up to sign: the 3 axes, or axes + 6 face + 4 body diagonals (13)."""
    if aligned:
        return AXES.copy()
    dirs = [tuple(v) for v in AXES]
    for a, b in itertools.combinations(range(3), 2):
        for s in (1.0, -1.0):
            v = np.zeros(3)
            v[a], v[b] = 1.0, s
            dirs.append(tuple(v / math.sqrt(2)))
    for s1, s2 in itertools.product((1.0, -1.0), repeat=2):
        dirs.append(tuple(np.array([1.0, s1, s2]) / math.sqrt(3)))
    return np.asarray(dirs)


def candidate_set(problem: SearchProblem, per_edge: int = 5) -> CandidateSet:
    """Grid of the mount set (``per_edge`` ticks per free coordinate) times directions."""
    m = MOUNTS[problem.mount]
    pts = m.grid(per_edge)
    if problem.triaxial:
        return chip_candidates(pts)
    capacity = float(POINT_CAPACITY) if m.discrete else math.inf
    return element_candidates(pts, candidate_directions(problem.aligned), capacity)


@dataclasses.dataclass(frozen=True)
class Relaxation:
    """Result of a candidate relaxation.

    ``value`` is a bound valid for every selection from the candidates (A: a
    lower bound on GDOP; E: an upper bound on lambda_min), or ``None`` when
    the solve did not end ``optimal``.  ``duality_gap`` is the relative gap
    between the primal value at the solver's weights and that bound.
    ``from_cache``: the solver's output was read from the persistent cache
    (:func:`gfopt.search._cache.cached_arrays`; ``seconds`` is then the
    original solve's time); the bound is evaluated afresh either way.
    """

    criterion: str  # "A" or "E"
    decoupled: bool
    value: float | None
    weights: np.ndarray
    candidates: CandidateSet
    information: np.ndarray  # sum w_i F_i at the optimum
    status: str
    seconds: float
    n_sensors: int
    duality_gap: float | None = None
    from_cache: bool = False

    @property
    def kappa_bound(self) -> float | None:
        """For E: ``sqrt(N / (6 lambda*))``, a lower bound on kappa (``tr M >= N``)."""
        if self.criterion != "E" or self.value is None:
            return None
        return math.sqrt(self.n_sensors / (6 * self.value))

    def rounded(self, n_units: int) -> np.ndarray:
        """Indices of the ``n_units`` largest weights that respect point capacity."""
        return _greedy(self.weights, self.candidates, n_units)

    def sampled(self, n_units: int, rng: np.random.Generator) -> np.ndarray:
        """A randomised rounding: ``n_units`` candidates drawn with probability ~ w."""
        p = np.clip(self.weights, 0, None) + 1e-9
        return rng.choice(len(p), size=n_units, replace=False, p=p / p.sum())


def _greedy(values: np.ndarray, cands: CandidateSet, n: int) -> np.ndarray:
    """The ``n`` candidates of largest value that respect point capacity (stable order).

    The capacities and ``sum w = n`` form a laminar system, so this greedy
    choice also maximises ``values . w`` over the fractional polytope.
    """
    used: dict[int, int] = {}
    chosen = []
    for i in np.argsort(-values, kind="stable"):
        p = int(cands.point_of[i])
        if used.get(p, 0) + 1 > cands.capacity:
            continue
        used[p] = used.get(p, 0) + 1
        chosen.append(int(i))
        if len(chosen) == n:
            break
    return np.asarray(chosen, dtype=np.int64)


def _polytope_max(values: np.ndarray, cands: CandidateSet, n: int) -> float:
    """``max values . w`` over ``0 <= w <= 1``, ``sum w = n``, point capacities."""
    chosen = _greedy(values, cands, n)
    return float(np.sum(values[chosen])) if len(chosen) == n else math.inf


def _psd_part(Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(Y, eigenvalues)`` of the nearest symmetric PSD matrix (negative eigenvalues clipped)."""
    Y = (np.asarray(Y, float) + np.asarray(Y, float).T) / 2
    evals, evecs = np.linalg.eigh(Y)
    evals = np.clip(evals, 0.0, None)
    return (evecs * evals) @ evecs.T, evals


def _multiplier_shifts(cands: CandidateSet, decoupled: bool, nu) -> list[np.ndarray]:
    """Per-candidate shifts ``B^T nu`` to try (any shift gives a valid bound)."""
    shifts = [np.zeros(len(cands.info))]
    if decoupled and nu is not None:
        b = cands.coupling.reshape(len(cands.info), 36) @ np.asarray(nu, float).ravel()
        shifts += [b, -b]
    return shifts


def a_dual_bound(
    cands: CandidateSet, n: int, Y: np.ndarray, *, decoupled: bool = False, nu=None
) -> float | None:
    """The dual lower bound on GDOP over selections of `n` candidates, from ``Y >= 0``.

    See the module docstring; `nu` (36 entries) multiplies ``J^T K = 0`` when
    `decoupled`.  ``None`` when ``Y`` gives no bound.
    """
    Y, evals = _psd_part(Y)
    tr_sqrt = float(np.sum(np.sqrt(evals)))
    a = np.einsum("ij,cij->c", Y, cands.info)
    phis = [
        _polytope_max(a + shift, cands, n) for shift in _multiplier_shifts(cands, decoupled, nu)
    ]
    phi = min(phis) * (1 + BOUND_MARGIN)
    if not (tr_sqrt > 0 and 0 < phi < math.inf):
        return None
    return math.sqrt(tr_sqrt**2 / phi) * (1 - BOUND_MARGIN)


def e_dual_bound(cands: CandidateSet, n: int, Z: np.ndarray) -> float | None:
    """An upper bound on ``max lambda_min`` over selections of `n` candidates, from ``Z >= 0``."""
    Z, evals = _psd_part(Z)
    if not np.sum(evals) > 0:
        return None
    phi = _polytope_max(np.einsum("ij,cij->c", Z, cands.info), cands, n)
    return phi / float(np.sum(evals)) * (1 + BOUND_MARGIN) if math.isfinite(phi) else None


def relax(
    problem: SearchProblem,
    *,
    criterion: str = "A",
    decoupled: bool | None = None,
    per_edge: int = 5,
    candidates: CandidateSet | None = None,
) -> Relaxation:
    """Solve the A- or E-optimal relaxation over a candidate grid.

    Args:
        problem: the search problem (its mount set, alignment, chips, N).
        criterion: ``"A"`` (GDOP) or ``"E"`` (lambda_min, for kappa).
        decoupled: add ``J^T K = 0``; default: when ``problem.decouple == "full"``.
        per_edge: grid ticks per free coordinate of the mount set.
    """
    if criterion not in ("A", "E"):
        raise ValueError(f"criterion must be 'A' or 'E', got {criterion!r}")
    cands = candidates if candidates is not None else candidate_set(problem, per_edge)
    if decoupled is None:
        decoupled = problem.decouple == "full"
    n = problem.n_units
    key = (
        criterion,
        bool(decoupled),
        n,
        float(cands.capacity),
        cands.info,
        cands.coupling,
        cands.point_of,
    )
    solution, cached = cached_arrays(
        "relaxations",
        key,
        lambda: _solve(cands, n, criterion, bool(decoupled)),
        versions=("cvxpy", "clarabel", "scs"),
    )
    weights = np.clip(solution["weights"], 0.0, 1.0)
    info = np.einsum("c,cij->ij", weights, cands.info)
    nu = solution["multipliers"] if decoupled and solution["multipliers"].size else None
    status = str(solution["status"])
    value, gap = _dual_value(status, criterion, cands, n, info, nu, decoupled)
    return Relaxation(
        criterion,
        bool(decoupled),
        value,
        weights,
        cands,
        info,
        status,
        float(solution["seconds"]),
        problem.n_sensors,
        gap,
        cached,
    )


def _solve(cands: CandidateSet, n: int, criterion: str, decoupled: bool) -> dict[str, np.ndarray]:
    """Solve the relaxation SDP: the solver's weights, coupling multipliers, status and time."""
    import cvxpy as cp

    c = len(cands.info)
    w = cp.Variable(c)
    sum_info = cp.reshape(cands.info.reshape(c, 36).T @ w, (6, 6), order="F")
    cons = [w >= 0, w <= 1, cp.sum(w) == n]
    if np.isfinite(cands.capacity):
        A = np.zeros((len(cands.points), c))
        A[cands.point_of, np.arange(c)] = 1.0
        cons.append(A @ w <= cands.capacity)
    coupling = cands.coupling.reshape(c, 36).T @ w == 0
    if decoupled:
        cons.append(coupling)
    M = (sum_info + sum_info.T) / 2
    if criterion == "A":
        prob = cp.Problem(cp.Minimize(cp.tr_inv(M)), cons)
    else:
        prob = cp.Problem(cp.Maximize(cp.lambda_min(M)), cons)
    t0 = time.perf_counter()
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.SolverError:
        prob.solve(solver=cp.SCS, eps=1e-9, max_iters=200000)
    seconds = time.perf_counter() - t0
    nu = coupling.dual_value if decoupled else None
    return {
        "weights": np.asarray(w.value if w.value is not None else np.zeros(c), dtype=np.float64),
        "multipliers": np.zeros(0) if nu is None else np.asarray(nu, dtype=np.float64),
        "status": np.asarray(str(prob.status)),
        "seconds": np.asarray(seconds),
    }


def _dual_value(status, criterion, cands, n, info, nu, decoupled):
    """``(bound, relative primal-dual gap)`` at the solver's point; ``(None, None)`` unless optimal."""
    evals = np.linalg.eigvalsh(info)
    if status != "optimal" or not evals[0] > 0:
        return None, None
    if criterion == "A":
        Minv = np.linalg.inv(info)
        value = a_dual_bound(cands, n, Minv @ Minv, decoupled=decoupled, nu=nu)
        primal = math.sqrt(float(np.trace(Minv)))
        return value, None if value is None else (primal - value) / primal
    vecs = np.linalg.eigh(info)[1]
    near = evals <= evals[0] * (1 + 1e-6) + 1e-12
    Z = vecs[:, near] @ vecs[:, near].T
    value = e_dual_bound(cands, n, Z)
    return value, None if value is None else (value - float(evals[0])) / value


def certified_bound(problem: SearchProblem, Y: np.ndarray) -> float:
    """The certified lower bound on GDOP over the whole mount set from a dual matrix ``Y``.

    See the module docstring: ``phi*`` is a maximum of convex functions of
    the position, attained at the mount set's hull vertices (the cube's
    corners, or the points of a discrete set), so no grid is needed.  Valid
    for any symmetric ``Y`` (its PSD part is used).
    """
    Y, evals = _psd_part(Y)
    tr_sqrt = float(np.sum(np.sqrt(evals)))
    Gt = chip_rows(MOUNTS[problem.mount].hull_vertices())  # G(r)^T, (P, 3, 6)
    Q = np.einsum("pki,ij,plj->pkl", Gt, Y, Gt)  # G^T Y G, (P, 3, 3)
    if problem.triaxial:
        phi = np.trace(Q, axis1=1, axis2=2)
    elif problem.aligned:
        phi = np.max(np.diagonal(Q, axis1=1, axis2=2), axis=1)
    else:
        phi = np.linalg.eigvalsh(Q)[:, -1]
    phi_max = float(np.max(phi)) * (1 + BOUND_MARGIN)
    return math.sqrt(tr_sqrt**2 / (problem.n_units * phi_max)) * (1 - BOUND_MARGIN)
