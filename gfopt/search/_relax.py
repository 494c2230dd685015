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

**Certificate over the whole mount set** (no decoupling).  For any
``Y >= 0`` and any design with information ``M = sum_i j_i j_i^T``,
``tr M^-1 >= 2 tr Y^(1/2) - tr(Y M)`` (the minimum over ``M > 0`` of
``tr M^-1 + tr YM`` is ``2 tr Y^(1/2)``), and
``tr(Y M) = sum_i j_i^T Y j_i <= N phi*`` with
``phi* = max over the mount set of j^T Y j``.  Scaling ``Y`` optimally,

    GDOP^2 >= (tr Y^(1/2))^2 / (N phi*).

For free directions ``max_theta j^T Y j = lambda_max(Q(r))`` with
``Q(r) = G(r)^T Y G(r)``; for axis directions it is the largest of the three
diagonal entries.  ``phi*`` is bounded above by its maximum over a grid plus
``L rho``: ``||Q(r) - Q(r')|| <= (2 sqrt(3) ||Y_11|| + 2 ||Y_12||) |r - r'|``
(``||[r x]|| = |r| <= sqrt 3``) and ``rho`` is the covering radius of the
grid.  ``Y = M*^-2`` from the candidate relaxation makes the bound tight
when the candidates contain an optimal support (Kiefer's equivalence
theorem: ``max_x j^T M*^-2 j = tr M*^-1 / N``).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time

import cvxpy as cp
import numpy as np

from gfopt.search._mounts import AXES, MOUNTS, POINT_CAPACITY
from gfopt.search._problem import SearchProblem

__all__ = ["CandidateSet", "Relaxation", "candidate_set", "certified_bound", "relax"]


def _cross_matrix(r: np.ndarray) -> np.ndarray:
    """``[r x]`` with ``[r x] v = r x v`` (batched over leading axes)."""
    r = np.asarray(r, float)
    z = np.zeros(r.shape[:-1])
    x, y, w = r[..., 0], r[..., 1], r[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def _centripetal_rows(r: np.ndarray, th: np.ndarray) -> np.ndarray:
    dot = np.sum(r * th, axis=-1)
    sq = th * r - dot[..., None]
    pr = np.stack(
        [
            th[..., 0] * r[..., 1] + th[..., 1] * r[..., 0],
            th[..., 0] * r[..., 2] + th[..., 2] * r[..., 0],
            th[..., 1] * r[..., 2] + th[..., 2] * r[..., 1],
        ],
        -1,
    )
    return np.concatenate([sq, pr], -1)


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


@dataclasses.dataclass(frozen=True)
class CandidateSet:
    """Candidates for the relaxation: per candidate, its point index and direction."""

    points: np.ndarray  # (P, 3)
    point_of: np.ndarray  # (C,) index into points
    directions: np.ndarray  # (C, 3) or (C, 3, 3) for chips (identity rotation)
    info: np.ndarray  # (C, 6, 6) information F_i
    coupling: np.ndarray  # (C, 6, 6) contribution to J^T K
    capacity: float  # the most weight one point may carry


def candidate_set(problem: SearchProblem, per_edge: int = 5) -> CandidateSet:
    """Grid of the mount set (``per_edge`` ticks per free coordinate) times directions."""
    m = MOUNTS[problem.mount]
    pts = m.grid(per_edge)
    if problem.triaxial:
        G = np.concatenate([-_cross_matrix(pts), np.broadcast_to(np.eye(3), (len(pts), 3, 3))], 1)
        # J rows of a chip with axes Theta (rows): Theta @ G^T ... with G = [[-[c x]]^T ...]
        # Row of axis theta: [(c x theta)^T, theta^T] = theta^T [[c x]^T, I]... see _chip_blocks.
        Jt = np.concatenate([np.transpose(_cross_matrix(pts), (0, 2, 1)), np.broadcast_to(np.eye(3), (len(pts), 3, 3))], 2)
        info = np.einsum("pki,pkj->pij", Jt, Jt)
        Kc = np.stack([_centripetal_rows(pts, np.broadcast_to(AXES[k], pts.shape)) for k in range(3)], 1)
        coupling = np.einsum("pki,pkj->pij", Jt, Kc)
        del G
        return CandidateSet(
            points=pts,
            point_of=np.arange(len(pts)),
            directions=np.broadcast_to(np.eye(3), (len(pts), 3, 3)).copy(),
            info=info,
            coupling=coupling,
            capacity=1.0,
        )
    dirs = candidate_directions(problem.aligned)
    point_of = np.repeat(np.arange(len(pts)), len(dirs))
    th = np.tile(dirs, (len(pts), 1))
    r = pts[point_of]
    j = np.concatenate([np.cross(r, th), th], 1)
    k = _centripetal_rows(r, th)
    return CandidateSet(
        points=pts,
        point_of=point_of,
        directions=th,
        info=np.einsum("ci,cj->cij", j, j),
        coupling=np.einsum("ci,cj->cij", j, k),
        capacity=float(POINT_CAPACITY) if m.discrete else math.inf,
    )


@dataclasses.dataclass(frozen=True)
class Relaxation:
    """Result of a candidate relaxation."""

    criterion: str  # "A" or "E"
    decoupled: bool
    value: float  # A: lower bound on GDOP (sqrt of the optimum); E: max lambda_min
    weights: np.ndarray
    candidates: CandidateSet
    information: np.ndarray  # sum w_i F_i at the optimum
    status: str
    seconds: float

    @property
    def kappa_bound(self) -> float:
        """For E: the implied lower bound ``sqrt(N / (6 lambda*))`` on kappa."""
        n = float(np.sum(self.weights)) * (3 if self.candidates.directions.ndim == 3 else 1)
        return math.sqrt(n / (6 * self.value)) if self.criterion == "E" else math.nan

    def rounded(self, n_units: int) -> np.ndarray:
        """Indices of the ``n_units`` largest weights that respect point capacity."""
        order = np.argsort(-self.weights, kind="stable")
        used: dict[int, int] = {}
        chosen = []
        cap = self.candidates.capacity
        for i in order:
            p = int(self.candidates.point_of[i])
            if used.get(p, 0) + 1 > cap:
                continue
            used[p] = used.get(p, 0) + 1
            chosen.append(int(i))
            if len(chosen) == n_units:
                break
        return np.asarray(chosen)

    def sampled(self, n_units: int, rng: np.random.Generator) -> np.ndarray:
        """A randomised rounding: ``n_units`` candidates drawn with probability ~ w."""
        p = np.clip(self.weights, 0, None) + 1e-9
        return rng.choice(len(p), size=n_units, replace=False, p=p / p.sum())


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
    cands = candidates if candidates is not None else candidate_set(problem, per_edge)
    if decoupled is None:
        decoupled = problem.decouple == "full"
    n = problem.n_units
    c = len(cands.info)
    w = cp.Variable(c)
    M = sum_info = cp.reshape(cands.info.reshape(c, 36).T @ w, (6, 6), order="F")
    cons = [w >= 0, w <= 1, cp.sum(w) == n]
    if np.isfinite(cands.capacity):
        npts = len(cands.points)
        A = np.zeros((npts, c))
        A[cands.point_of, np.arange(c)] = 1.0
        cons.append(A @ w <= cands.capacity)
    if decoupled:
        cons.append(cands.coupling.reshape(c, 36).T @ w == 0)
    M = (sum_info + sum_info.T) / 2
    if criterion == "A":
        prob = cp.Problem(cp.Minimize(cp.tr_inv(M)), cons)
    elif criterion == "E":
        prob = cp.Problem(cp.Maximize(cp.lambda_min(M)), cons)
    else:
        raise ValueError(f"criterion must be 'A' or 'E', got {criterion!r}")
    t0 = time.perf_counter()
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.SolverError:
        prob.solve(solver=cp.SCS, eps=1e-9, max_iters=200000)
    seconds = time.perf_counter() - t0
    weights = np.clip(np.asarray(w.value if w.value is not None else np.zeros(c)), 0.0, 1.0)
    info = np.einsum("c,cij->ij", weights, cands.info)
    if prob.status not in ("optimal", "optimal_inaccurate"):
        value = math.inf if criterion == "A" else 0.0
    elif criterion == "A":
        # The solver's objective is only accurate to its tolerance; a lower
        # bound must not be rounded up, so take the smaller of the reported
        # optimum and the value at the returned (feasible) weights, minus the
        # solver's duality-gap tolerance.
        value = math.sqrt(max(0.0, min(float(prob.value), float(np.trace(np.linalg.inv(info))))) * (1 - 1e-7))
    else:
        value = float(prob.value) * (1 + 1e-7)
    return Relaxation(criterion, bool(decoupled), value, weights, cands, info, prob.status, seconds)


def certified_bound(problem: SearchProblem, Y: np.ndarray, *, per_edge: int = 201) -> float:
    """The certified lower bound on GDOP over the whole mount set from a dual matrix ``Y``.

    See the module docstring.  Valid for any symmetric PSD ``Y``.
    """
    Y = (np.asarray(Y, float) + np.asarray(Y, float).T) / 2
    evals, evecs = np.linalg.eigh(Y)
    evals = np.clip(evals, 0.0, None)
    Y = (evecs * evals) @ evecs.T
    tr_sqrt = float(np.sum(np.sqrt(evals)))
    m = MOUNTS[problem.mount]
    pts = m.grid(per_edge)
    S = _cross_matrix(pts)  # [r x]
    # j = [[r x]; I] theta = G theta
    G = np.concatenate([S, np.broadcast_to(np.eye(3), S.shape)], 1)  # (P, 6, 3)
    Q = np.einsum("pki,kl,plj->pij", G, Y, G)
    if problem.triaxial:
        phi = np.trace(Q, axis1=1, axis2=2)
        factor = 3.0
    elif problem.aligned:
        phi = np.max(np.diagonal(Q, axis1=1, axis2=2), axis=1)
        factor = 1.0
    else:
        phi = np.linalg.eigvalsh(Q)[:, -1]
        factor = 1.0
    lip = factor * (2 * math.sqrt(3) * np.linalg.norm(Y[:3, :3], 2) + 2 * np.linalg.norm(Y[:3, 3:], 2))
    step = 2.0 / (per_edge - 1)
    rho = 0.0 if m.discrete else step * math.sqrt(m.n_free) / 2
    phi_max = float(np.max(phi)) + lip * rho
    # Guard against rounding in the eigen-decompositions.
    phi_max *= 1 + 1e-12
    bound2 = tr_sqrt**2 / (problem.n_units * phi_max)
    return math.sqrt(bound2)
