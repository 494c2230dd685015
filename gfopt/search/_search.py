"""The search driver: relaxation seeds, batched multistart, polish, verification."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from gfopt.geometry import LayoutMetrics, analyse
from gfopt.layout import Layout
from gfopt.search._continuous import EXPLORE, MU0, POLISH, batch_solver, random_starts
from gfopt.search._discrete import exact_search, n_designs
from gfopt.search._model import DesignSpace
from gfopt.search._mounts import MOUNTS, proper_axis_rotations
from gfopt.search._polish import kkt_refine, scorer
from gfopt.search._problem import SearchProblem
from gfopt.search._relax import Relaxation, certified_bound, relax

__all__ = ["FEASIBLE_TOL", "Bounds", "SearchResult", "analytic_bound", "search"]

#: A design counts as decoupled (numerically) when its coupling rows are below this.
FEASIBLE_TOL = 1e-10
#: Near-feasible exploration results worth polishing.
NEAR_FEASIBLE = 1e-2
#: How many of the best exploration results are polished.
POLISH_COUNT = 8
#: Rounds of local swaps (discrete choices: axes, points) around the winner.
SWAP_ROUNDS = 4

Progress = Callable[[str, float, float, float], None]


@dataclasses.dataclass(frozen=True)
class Bounds:
    """Lower bounds on GDOP (at half-edge 1).

    Attributes:
        analytic: :func:`gfopt.gdop_lower_bound` (valid for every design in the cube).
        relaxation: A-optimal relaxation over the candidate grid, with the
            decoupling constraint when ``decouple == "full"``.  It bounds the
            designs drawn from the grid; it bounds the whole design space only
            when the grid is the design space (``candidates_exhaustive``).
        relaxation_uncoupled: the same without the decoupling constraint.
        certified: the dual certificate over the whole mount set (no
            decoupling); see :func:`gfopt.search.certified_bound`.
        candidates_exhaustive: the candidate grid is the whole design space.
        exact: the exact optimum of a finite design space, when enumerated.
        kappa: a lower bound on kappa over the candidate grid (E-optimal).
    """

    analytic: float
    relaxation: float | None = None
    relaxation_uncoupled: float | None = None
    certified: float | None = None
    candidates_exhaustive: bool = False
    exact: float | None = None
    kappa: float | None = None

    @property
    def best(self) -> float:
        """The largest bound valid over the whole design space (with its constraints)."""
        vals = [self.analytic]
        if self.certified is not None:
            vals.append(self.certified)
        if self.candidates_exhaustive and self.relaxation is not None:
            vals.append(self.relaxation)
        if self.exact is not None:
            vals.append(self.exact)
        return max(vals)

    @property
    def best_uncoupled(self) -> float:
        """The largest bound valid without the decoupling constraint."""
        vals = [self.analytic]
        if self.certified is not None:
            vals.append(self.certified)
        if self.candidates_exhaustive and self.relaxation_uncoupled is not None:
            vals.append(self.relaxation_uncoupled)
        return max(vals)

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["best"] = self.best
        d["best_uncoupled"] = self.best_uncoupled
        return d


@dataclasses.dataclass(frozen=True)
class SearchResult:
    """What a search found and how far from optimal it may be."""

    problem: SearchProblem
    layout: Layout
    metrics: LayoutMetrics
    objective: float
    feasible: bool
    violation: float
    bounds: Bounds
    starts: int
    seconds: float
    time_limited: bool
    method: str
    seed: int
    history: tuple[tuple[float, int, float], ...]
    symbolic: dict[str, Any] | None

    @property
    def gdop(self) -> float:
        return self.metrics.gdop

    @property
    def kappa(self) -> float:
        return self.metrics.kappa

    @property
    def gap(self) -> float:
        """GDOP minus the best valid bound."""
        return self.metrics.gdop - self.bounds.best


# -- helpers ------------------------------------------------------------------------
def _run_batches(problem, space, x, slots, axes, weight, batch_size, settings=EXPLORE):
    """Solve designs in fixed-size batches (padding the last), so one compilation serves all.

    Returns numpy arrays ``(x, lam, mu, f, viol, gdop, kappa)``.
    """
    fn = batch_solver(problem, settings)
    n = x.shape[0]
    lam = np.zeros((n, space.n_constraints))
    mu = np.full(n, MU0)
    outs = []
    for start in range(0, n, batch_size):
        stop = min(n, start + batch_size)
        idx = np.concatenate([np.arange(start, stop), np.full(batch_size - (stop - start), start)])
        w = jnp.full((batch_size,), weight, jnp.float64)
        out = fn(
            jnp.asarray(x[idx]),
            jnp.asarray(slots[idx]),
            jnp.asarray(axes[idx]),
            w,
            jnp.asarray(lam[idx]),
            jnp.asarray(mu[idx]),
        )
        outs.append([np.asarray(o)[: stop - start] for o in out])
    return [np.concatenate([o[i] for o in outs]) for i in range(7)]


def _rank(f: np.ndarray, viol: np.ndarray, tol: float) -> np.ndarray:
    """Indices ordered: feasible (viol <= tol) by objective, then the rest by violation."""
    feas = viol <= tol
    key_f = np.where(feas, f, np.inf)
    order_f = np.argsort(key_f, kind="stable")
    order_v = np.argsort(np.where(feas, np.inf, viol), kind="stable")
    n_feas = int(feas.sum())
    return np.concatenate([order_f[:n_feas], order_v[: len(f) - n_feas]])


def _seeds_from_relaxation(space: DesignSpace, rel: Relaxation, count: int, rng) -> list:
    """Designs from the relaxation: the deterministic rounding and randomised ones."""
    p = space.problem
    picks = [rel.rounded(p.n_units)]
    for _ in range(count - 1):
        picks.append(rel.sampled(p.n_units, rng))
    seeds = []
    c = rel.candidates
    for idx in picks:
        if len(idx) != p.n_units:
            continue
        pos = c.points[c.point_of[idx]]
        dirs = c.directions[idx]
        seeds.append(space.encode(pos, dirs))
    return seeds


def _corner_seeds(problem: SearchProblem, space: DesignSpace) -> list:
    """The exact optimum on the corners, as a start, where that is a finite search.

    Corners belong to the surface, the edges and the solid cube; with axis
    directions (or chips, whose rotation does not matter) the corner problem
    is finite and solved exactly in seconds, and it is a strong start for a
    combinatorial choice (the axes) that local search handles poorly.
    """
    if problem.mount not in ("surface", "edges", "interior"):
        return []
    if not (problem.aligned or problem.triaxial):
        return []
    capacity = 8 if problem.triaxial else 24
    if problem.n_units > capacity:
        return []
    res = exact_search(dataclasses.replace(problem, mount="corners"))
    if not res.feasible:
        return []
    return [space.encode(res.positions, res.directions)]


def _neighbours(problem: SearchProblem, slots: np.ndarray, axes: np.ndarray):
    """Designs one discrete move away: another axis (aligned) or another point (points)."""
    m = MOUNTS[problem.mount]
    out = []
    if problem.aligned and not problem.triaxial:
        for i in range(problem.n_units):
            for a in range(3):
                if a != axes[i]:
                    new = axes.copy()
                    new[i] = a
                    out.append((slots, new))
    if m.discrete and not problem.triaxial:
        counts = np.bincount(slots, minlength=m.n_slots)
        for i in range(problem.n_units):
            for s in range(m.n_slots):
                if s != slots[i] and counts[s] < 3:
                    new = slots.copy()
                    new[i] = s
                    out.append((new, axes))
    return out


def _canonical_directions(d: np.ndarray) -> np.ndarray:
    """Flip each direction so its largest component is positive (sign changes no metric)."""
    d = np.asarray(d, float).copy()
    k = np.argmax(np.abs(d) > np.abs(d).max(axis=1, keepdims=True) - 1e-12, axis=1)
    s = np.sign(d[np.arange(len(d)), k])
    d *= np.where(s == 0, 1.0, s)[:, None]
    d[np.abs(d) < 1e-15] = 0.0
    return d


def _build_layout(problem: SearchProblem, positions, directions, *, name, source, notes) -> Layout:
    positions = np.asarray(positions, float).copy()
    positions[np.abs(positions) < 1e-15] = 0.0
    # Clamp rounding just outside the cube back onto it.
    positions = np.clip(positions, -1.0, 1.0)
    common = dict(name=name, length_unit="normalised", cube_edge=2.0, source=source, notes=notes)
    if problem.triaxial:
        centres = positions[::3]
        # A chip's rotation changes neither J^T J nor C (docs/search.md), so
        # each chip is given the axis-aligned rotation nearest to the one
        # found: same metrics, and exact values the symbolic layer can use.
        rots = proper_axis_rotations()
        triads = np.array(directions, float).reshape(-1, 3, 3)
        triads = np.stack([rots[int(np.argmax(np.einsum("kij,ij->k", rots, t)))] for t in triads])
        return Layout.from_chips(centres, triads, **common)
    n = len(positions)
    return Layout(
        ids=tuple(f"a{i + 1}" for i in range(n)),
        positions=positions,
        directions=_canonical_directions(directions),
        **common,
    )


def _symbolic_check(layout: Layout) -> tuple[Layout, dict[str, Any] | None]:
    """Snap the layout to exact values and decide decoupling exactly, if the layer exists."""
    try:
        from gfopt import symbolic  # the exact layer (sympy)
    except ImportError:
        return layout, None
    snapped = layout
    try:
        candidate = symbolic.snap_layout(layout)
        before, after = analyse(layout), analyse(candidate)
        if abs(after.gdop - before.gdop) <= 1e-9 and after.coupling_label in (
            before.coupling_label,
            "none",
        ):
            snapped = candidate
    except Exception as exc:  # noqa: BLE001 - a failed snap leaves the float layout
        return layout, {"available": True, "error": f"snap failed: {exc}"}
    if not symbolic.exact_geometry(snapped, snap=True).snapped:
        # Some coordinate has no short exact form: the exact layer would only
        # restate the float residual (at a high price), so report that instead.
        return snapped, {
            "available": True,
            "snapped": False,
            "decoupled_angular": False,
            "decoupled_linear": False,
            "offending_terms": [],
            "note": "coordinates do not snap to short exact values; decoupling holds to "
            "rounding only (see the numeric residual)",
        }
    report = symbolic.analyse(snapped, snap=True)
    terms = [f"{u}: {t}" for u, ts in dict(report.offending_terms).items() for t in ts]
    return snapped, {
        "available": True,
        "snapped": bool(report.snapped),
        "decoupled_angular": bool(report.decoupled_angular),
        "decoupled_linear": bool(report.decoupled_linear),
        "offending_terms": terms,
    }


#: Largest |r x theta|^2 an element can have on each mount set at half-edge 1,
#: for free and for axis directions (chips: the largest |c|^2, see below).
_MOMENT_ARM2 = {
    # mount: (free directions, axis directions, chip |c|^2)
    "surface": (3.0, 2.0, 3.0),
    "edges": (3.0, 2.0, 3.0),
    "corners": (3.0, 2.0, 3.0),
    "interior": (3.0, 2.0, 3.0),
    "faces": (1.0, 1.0, 1.0),
}


def analytic_bound(problem: SearchProblem) -> float:
    """The trace bound ``GDOP^2 >= 9 / tr A + 9 / tr D`` for the problem's design space.

    Single-axis: ``tr D = N`` and ``tr A = sum |r_i x theta_i|^2 <= N rho^2``, where
    ``rho^2`` is 3 on a cube's corners (``|r|^2 <= 3``), 2 when theta is a body
    axis (``|r x e_k|^2 = |r|^2 - r_k^2 <= 2``) and 1 at face centres.  Chips:
    ``tr D = 3M`` and ``tr A = 2 sum |c_i|^2``.  With ``rho^2 = 3`` this is
    :func:`gfopt.gdop_lower_bound`.
    """
    free, axis, chip = _MOMENT_ARM2[problem.mount]
    if problem.triaxial:
        m = problem.n_units
        return math.sqrt(3.0 / m + 9.0 / (2.0 * m * chip))
    n = problem.n_units
    rho2 = axis if problem.aligned else free
    return math.sqrt(9.0 / n + 9.0 / (n * rho2))


def _bounds(problem, *, exact=None, with_relaxation=True, certify=True):
    analytic = analytic_bound(problem)
    if not with_relaxation:
        return Bounds(analytic=analytic, exact=exact), None
    rel_c = relax(problem, criterion="A", decoupled=problem.decouple == "full")
    rel_u = rel_c if problem.decouple != "full" else relax(problem, criterion="A", decoupled=False)
    # The E-optimal relaxation (a kappa bound and kappa seeds) only where kappa counts.
    rel_e = relax(problem, criterion="E", decoupled=False) if problem.objective != "gdop" else None
    cert = None
    if certify and np.isfinite(rel_u.value):
        Minv = np.linalg.inv(rel_u.information)
        cert = certified_bound(problem, Minv @ Minv)
    m = MOUNTS[problem.mount]
    exhaustive = m.discrete and (problem.aligned or problem.triaxial)
    bounds = Bounds(
        analytic=analytic,
        relaxation=rel_c.value,
        relaxation_uncoupled=rel_u.value,
        certified=cert,
        candidates_exhaustive=exhaustive,
        exact=exact,
        kappa=None if rel_e is None else max(1.0, rel_e.kappa_bound),
    )
    # Seeds: E-optimal roundings for kappa, A-optimal ones otherwise.
    return bounds, (rel_e if problem.objective == "kappa" else rel_c)


# -- the driver ---------------------------------------------------------------------
def search(
    problem: SearchProblem,
    *,
    starts: int = 256,
    seed: int = 0,
    time_limit: float | None = None,
    batch_size: int = 64,
    relaxation: bool = True,
    certify: bool = True,
    weight: float | None = None,
    progress: Progress | None = None,
    name: str | None = None,
) -> SearchResult:
    """Search for the best layout of `problem`.

    Args:
        problem: what to search for.
        starts: local-search starts (the first few come from the relaxation).
        seed: seeds every random choice; the same seed gives the same layout
            (unless `time_limit` cuts the exploration short).
        time_limit: seconds after which no further batch of starts begins.
        batch_size: starts solved together by one compiled ``vmap``.
        relaxation: solve the cvxpy relaxation (bounds and seeds).
        certify: compute the certified bound over the whole mount set.
        weight: the weight of kappa for ``objective="weighted"`` (default
            ``problem.weight``).
        progress: ``callback(stage, done, total, best_gdop)``.
        name: the layout's name.

    Returns:
        A :class:`SearchResult`; ``feasible`` is False when no decoupled
        layout was found (the best layout is still returned, marked recursive).
    """
    if starts < 1:
        raise ValueError("starts must be at least 1")
    t0 = time.perf_counter()
    weight = problem.weight if weight is None else float(weight)
    report = progress or (lambda *a: None)
    space = DesignSpace(problem)
    history: list[tuple[float, int, float]] = []
    time_limited = False

    if problem.discrete:
        res = exact_search(problem, progress=lambda f: report("enumerate", f, 1.0, math.nan))
        exact_value = math.sqrt(res.objective) if problem.objective == "gdop" else None
        bounds, _ = _bounds(problem, exact=exact_value, with_relaxation=relaxation, certify=certify)
        positions = np.repeat(res.positions, 3, axis=0) if problem.triaxial else res.positions
        directions = res.directions.reshape(-1, 3)
        feasible, violation, objective = res.feasible, 0.0 if res.feasible else math.inf, res.objective
        n_starts, method = res.designs, f"exact enumeration of {n_designs(problem)} designs"
        history.append((time.perf_counter() - t0, n_starts, math.nan))
    else:
        bounds, rel = _bounds(problem, with_relaxation=relaxation, certify=certify)
        rng = np.random.default_rng(seed)
        seeds = []
        if rel is not None and rel.status in ("optimal", "optimal_inaccurate"):
            seeds = _seeds_from_relaxation(space, rel, min(8, max(1, starts // 8)), rng)
        seeds += _corner_seeds(problem, space)
        key = jax.random.PRNGKey(seed)
        n_batches = math.ceil(starts / batch_size)
        xs, ss, aa, fs, vs = [], [], [], [], []
        done = 0
        best = math.inf
        for b in range(n_batches):
            if time_limit is not None and b > 0 and time.perf_counter() - t0 > time_limit:
                time_limited = True
                break
            x, s, a = (
                np.asarray(v) for v in random_starts(problem, jax.random.fold_in(key, b), batch_size)
            )
            x, s, a = x.copy(), s.copy(), a.copy()
            if b == 0:
                for i, (sx, sslot, sax) in enumerate(seeds[:batch_size]):
                    x[i], s[i], a[i] = sx, sslot, sax
            take = min(batch_size, starts - done)
            out = _run_batches(problem, space, x, s, a, weight, batch_size)
            xo, _, _, f, v, g, _ = (o[:take] for o in out)
            xs.append(xo), ss.append(s[:take]), aa.append(a[:take]), fs.append(f), vs.append(v)
            done += take
            ok = v <= 1e-6
            if ok.any():
                best = min(best, float(np.min(g[ok])))
            history.append((time.perf_counter() - t0, done, best))
            report("search", done, starts, best)
        X, S, A = np.concatenate(xs), np.concatenate(ss), np.concatenate(aa)
        F, V = np.concatenate(fs), np.concatenate(vs)
        X0, S0, A0, F0, V0 = X, S, A, F, V
        n_starts = done
        # Polish the most promising results.
        o = _rank(F, V, NEAR_FEASIBLE)[:POLISH_COUNT]
        X, S, A, F, V = _polish(problem, space, X[o], S[o], A[o], weight)
        i = int(_rank(F, V, FEASIBLE_TOL)[0])
        bx, bs, ba, bf, bv = X[i], S[i], A[i], F[i], V[i]
        # Local swaps of the discrete choices around the winner.
        for _ in range(SWAP_ROUNDS):
            nb = _neighbours(problem, bs, ba)
            if not nb:
                break
            nx = np.repeat(bx[None], len(nb), axis=0)
            ns = np.stack([n[0] for n in nb]).astype(np.int32)
            na = np.stack([n[1] for n in nb]).astype(np.int32)
            out = _run_batches(problem, space, nx, ns, na, weight, batch_size)
            n_starts += len(nb)
            o = _rank(out[3], out[4], NEAR_FEASIBLE)[:POLISH_COUNT]
            PX, PS, PA, PF, PV = _polish(problem, space, out[0][o], ns[o], na[o], weight)
            j = int(_rank(PF, PV, FEASIBLE_TOL)[0])
            improved = (PV[j] <= FEASIBLE_TOL and (bv > FEASIBLE_TOL or PF[j] < bf - 1e-9)) or (
                bv > FEASIBLE_TOL and PV[j] < bv
            )
            report("swaps", n_starts, n_starts, best)
            if not improved:
                break
            bx, bs, ba, bf, bv = PX[j], PS[j], PA[j], PF[j], PV[j]
        if bv > FEASIBLE_TOL:
            # Nothing decoupled: the best layout is then the best objective
            # among everything tried (exploration and polish), coupled or not.
            j = int(np.argmin(F0))
            if F0[j] < bf:
                bx, bs, ba, bf, bv = X0[j], S0[j], A0[j], F0[j], V0[j]
        pos, dirs = space.geometry(jnp.asarray(bx), jnp.asarray(bs), jnp.asarray(ba))
        positions, directions = np.asarray(pos), np.asarray(dirs)
        feasible = bool(bv <= FEASIBLE_TOL)
        violation, objective = float(bv), float(bf)
        method = (
            f"multistart ({n_starts} starts, {len(seeds)} seeded by the relaxation or the exact "
            "corner optimum) + KKT polish"
        )

    options = problem.options()
    options["weight"] = weight
    source = {
        "generator": "gfopt search",
        "options": options,
        "seed": seed,
        "starts": n_starts,
        "method": method,
    }
    label = "" if feasible else (
        f"recursive: no layout decoupled in the {problem.decouple} sense was found; "
        f"this is the best found (largest residual {violation:.3g})"
    )
    layout_name = name or (
        f"search-chips{problem.n_units}" if problem.triaxial else f"search-n{problem.n_units}"
    )
    if not feasible:
        source["recursive"] = True
    layout = _build_layout(problem, positions, directions, name=layout_name, source=source, notes=label)
    symbolic_report = None
    if feasible:
        layout, symbolic_report = _symbolic_check(layout)
    metrics = analyse(layout)
    seconds = time.perf_counter() - t0
    return SearchResult(
        problem=problem,
        layout=layout,
        metrics=metrics,
        objective=objective,
        feasible=feasible,
        violation=violation,
        bounds=bounds,
        starts=n_starts,
        seconds=seconds,
        time_limited=time_limited,
        method=method,
        seed=seed,
        history=tuple(history),
        symbolic=symbolic_report,
    )


def _polish(problem, space, X, S, A, weight):
    """The augmented Lagrangian with tight settings, then Newton on the KKT system."""
    out = _run_batches(problem, space, X, S, A, weight, POLISH_COUNT, POLISH)
    PX = out[0].copy()
    n = len(X)
    F, V = np.empty(n), np.empty(n)
    w = jnp.asarray(weight, jnp.float64)
    score = scorer(problem)
    for i in range(n):
        Si, Ai = jnp.asarray(S[i]), jnp.asarray(A[i])
        PX[i] = kkt_refine(problem, jnp.asarray(PX[i]), Si, Ai, weight)
        f, v, _, _ = score(jnp.asarray(PX[i]), Si, Ai, w)
        F[i], V[i] = float(f), float(v)
    return PX, S, A, F, V
