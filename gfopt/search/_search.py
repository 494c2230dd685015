"""The search driver, in named stages: relax -> seed -> explore -> polish -> swap -> verify.

Each stage is a function that takes and returns a small typed record:

* :func:`relax_stage` -> :class:`Relaxed` (the bounds, and the relaxation whose
  roundings seed the search);
* :func:`seed_stage` -> :class:`Starts` (designs from the relaxation and the
  exact corner optimum);
* :func:`explore_stage` -> :class:`Exploration` (batched multistart);
* :func:`polish_stage` -> :class:`Designs` (tight augmented Lagrangian + KKT Newton);
* :func:`swap_stage` -> :class:`Swapped` (one-move neighbours of discrete choices);
* :func:`verify_stage` -> :class:`Verified` (the layout and its decoupling check).

A finite design space skips seed to swap: :func:`enumerate_stage` scores every
design.  :func:`search` strings the stages together into one :class:`SearchResult`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from gfopt import _display
from gfopt._blas import one_blas_thread
from gfopt.errors import GfoptError
from gfopt.geometry import COUPLING_TOL, DecouplingCheck, LayoutMetrics, analyse, coupling_matrix
from gfopt.layout import Layout
from gfopt.search._continuous import (
    EXPLORE,
    MU0,
    POLISH,
    Settings,
    batch_solver,
    random_starts,
)
from gfopt.search._discrete import exact_search, n_designs
from gfopt.search._model import DesignSpace
from gfopt.search._mounts import MOUNTS, proper_axis_rotations
from gfopt.search._polish import kkt_refine
from gfopt.search._problem import SearchProblem
from gfopt.search._relax import Relaxation, certified_bound, relax

__all__ = [
    "Bounds",
    "Designs",
    "Exploration",
    "Relaxed",
    "SearchResult",
    "Starts",
    "Swapped",
    "Verified",
    "analytic_bound",
    "check_budget",
    "enumerate_stage",
    "explore_stage",
    "polish_stage",
    "relax_stage",
    "search",
    "seed_stage",
    "swap_stage",
    "verify_stage",
]

#: Exploration results with coupling below this are worth polishing.
NEAR_FEASIBLE = 1e-2
#: Exploration results this close to decoupled count for the progress display.
PROGRESS_FEASIBLE = 1e-6
#: How many of the best exploration results are polished.
POLISH_COUNT = 8
#: Rounds of local swaps (discrete choices: axes, points) around the winner.
SWAP_ROUNDS = 4

Progress = Callable[[str, float, float, float], None]


# -- records --------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Bounds:
    """Lower bounds on GDOP (at half-edge 1); ``None`` where a bound was not obtained.

    Attributes:
        analytic: the trace bound :func:`analytic_bound` (valid for every design).
        relaxation: the dual bound of the A-optimal relaxation over the
            candidate grid, with the decoupling constraint when
            ``decouple == "full"``.  It bounds the designs drawn from the grid;
            it bounds the whole design space only when the grid is the design
            space (``candidates_exhaustive``).  ``None`` unless the solve ended
            ``optimal``.
        relaxation_uncoupled: the same without the decoupling constraint.
        certified: the dual certificate over the whole mount set (no
            decoupling); see :func:`gfopt.search.certified_bound`.
        candidates_exhaustive: the candidate grid is the whole design space.
        exact: the exact optimum over the decoupled designs of a finite design
            space, when enumerated and some design is decoupled.
        kappa: a lower bound on kappa over the candidate grid (E-optimal dual).
    """

    analytic: float
    relaxation: float | None = None
    relaxation_uncoupled: float | None = None
    certified: float | None = None
    candidates_exhaustive: bool = False
    exact: float | None = None
    kappa: float | None = None

    def _valid(self, coupled: bool) -> dict[str, float]:
        """The bounds valid over the whole design space, by name."""
        rel = self.relaxation_uncoupled if coupled else self.relaxation
        vals = {
            "analytic": self.analytic,
            "certified": self.certified,
            "relaxation": rel if self.candidates_exhaustive else None,
            "exact": None if coupled else self.exact,
        }
        return {k: v for k, v in vals.items() if v is not None}

    @property
    def best(self) -> float:
        """The largest bound valid over the whole design space (with its constraints)."""
        return max(self._valid(False).values())

    @property
    def best_source(self) -> str:
        """Which bound :attr:`best` is: analytic, certified, relaxation or exact."""
        valid = self._valid(False)
        return max(valid, key=valid.__getitem__)

    @property
    def best_uncoupled(self) -> float:
        """The largest bound valid without the decoupling constraint."""
        return max(self._valid(True).values())

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d.update(best=self.best, best_source=self.best_source, best_uncoupled=self.best_uncoupled)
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
    check: DecouplingCheck

    # Display (gfopt/_display.py): an HTML table, and plain text saying the same.
    __repr__ = _display.text_repr
    _repr_html_ = _display.html_repr

    @property
    def gdop(self) -> float:
        return self.metrics.gdop

    @property
    def kappa(self) -> float:
        return self.metrics.kappa

    @property
    def gap(self) -> float | None:
        """GDOP minus the best valid bound; ``None`` when no decoupled layout was found."""
        return self.metrics.gdop - self.bounds.best if self.feasible else None

    def summary(self, layout_path: str | None = None) -> dict[str, Any]:
        """The summary as plain data (``gfopt search --json``)."""
        m, b = self.metrics, self.bounds
        return {
            "problem": self.problem.options(),
            "kappa": m.kappa,
            "gdop": m.gdop,
            "gdop_angular": m.gdop_angular,
            "gdop_linear": m.gdop_linear,
            "decoupled": self.feasible,
            "coupling": m.coupling_label,
            "violation": self.violation,
            "decoupling_check": self.check.to_dict(),
            "bound": b.best,
            "bound_source": b.best_source,
            "bounds": b.as_dict(),
            "gap": self.gap,
            "starts": self.starts,
            "method": self.method,
            "seed": self.seed,
            "seconds": self.seconds,
            "time_limited": self.time_limited,
            "layout": layout_path,
        }


class Starts(NamedTuple):
    """Designs to start local solves from (host arrays; leading axis: the design)."""

    x: np.ndarray
    slots: np.ndarray
    axes: np.ndarray

    @staticmethod
    def concat(parts: list[Starts]) -> Starts:
        return Starts(*(np.concatenate([getattr(p, f) for p in parts]) for f in Starts._fields))


class Design(NamedTuple):
    """One design and its score."""

    x: np.ndarray
    slots: np.ndarray
    axes: np.ndarray
    objective: float
    violation: float

    def better_than(self, other: Design) -> bool:
        """Decoupled beats coupled; then the objective (decoupled) or the residual (coupled)."""
        if self.violation <= COUPLING_TOL:
            return other.violation > COUPLING_TOL or self.objective < other.objective - 1e-9
        return other.violation > COUPLING_TOL and self.violation < other.violation


@dataclasses.dataclass(frozen=True)
class Designs:
    """Solved designs with their scores (host arrays; leading axis: the design)."""

    x: np.ndarray
    slots: np.ndarray
    axes: np.ndarray
    objective: np.ndarray
    violation: np.ndarray

    def __len__(self) -> int:
        return len(self.objective)

    def take(self, idx) -> Designs:
        return Designs(*(getattr(self, f.name)[idx] for f in dataclasses.fields(self)))

    def design(self, i: int) -> Design:
        return Design(
            self.x[i],
            self.slots[i],
            self.axes[i],
            float(self.objective[i]),
            float(self.violation[i]),
        )

    def ranked(self, tol: float) -> np.ndarray:
        """Indices: residual <= tol by objective, then the rest by residual."""
        feas = self.violation <= tol
        order_f = np.argsort(np.where(feas, self.objective, np.inf), kind="stable")
        order_v = np.argsort(np.where(feas, np.inf, self.violation), kind="stable")
        n_feas = int(feas.sum())
        return np.concatenate([order_f[:n_feas], order_v[: len(self) - n_feas]])

    def best(self) -> Design:
        """The best design: decoupled by objective first, else the least coupled."""
        return self.design(int(self.ranked(COUPLING_TOL)[0]))

    @staticmethod
    def concat(parts: list[Designs]) -> Designs:
        return Designs(
            *(
                np.concatenate([getattr(p, f.name) for p in parts])
                for f in dataclasses.fields(Designs)
            )
        )


class Relaxed(NamedTuple):
    """Output of :func:`relax_stage`."""

    bounds: Bounds
    seeding: Relaxation | None


class Exploration(NamedTuple):
    """Output of :func:`explore_stage`."""

    designs: Designs
    history: tuple[tuple[float, int, float], ...]
    time_limited: bool


class Swapped(NamedTuple):
    """Output of :func:`swap_stage`: the best design and how many neighbours were solved."""

    best: Design
    tried: int


class Outcome(NamedTuple):
    """The geometry a search settled on, before the layout is built."""

    positions: np.ndarray
    directions: np.ndarray
    objective: float
    feasible: bool
    violation: float
    starts: int
    method: str


class Verified(NamedTuple):
    """Output of :func:`verify_stage`."""

    layout: Layout
    check: DecouplingCheck


# -- bounds -------------------------------------------------------------------------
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


def relax_stage(
    problem: SearchProblem,
    *,
    exact: float | None = None,
    relaxation: bool = True,
    certify: bool = True,
) -> Relaxed:
    """Bounds (analytic, relaxation duals, certificate) and the relaxation that seeds the search."""
    analytic = analytic_bound(problem)
    if not relaxation:
        return Relaxed(Bounds(analytic=analytic, exact=exact), None)
    rel_c = relax(problem, criterion="A", decoupled=problem.decouple == "full")
    rel_u = rel_c if problem.decouple != "full" else relax(problem, criterion="A", decoupled=False)
    # The E-optimal relaxation (a kappa bound and kappa seeds) only where kappa counts.
    rel_e = relax(problem, criterion="E", decoupled=False) if problem.objective != "gdop" else None
    cert = None
    if certify and np.linalg.eigvalsh(rel_u.information)[0] > 0:
        # Any Y >= 0 gives a valid certificate; M*^-2 makes it tight.
        Minv = np.linalg.inv(rel_u.information)
        cert = certified_bound(problem, Minv @ Minv)
    kappa = None if rel_e is None or rel_e.kappa_bound is None else max(1.0, rel_e.kappa_bound)
    bounds = Bounds(
        analytic=analytic,
        relaxation=rel_c.value,
        relaxation_uncoupled=rel_u.value,
        certified=cert,
        candidates_exhaustive=problem.discrete,
        exact=exact,
        kappa=kappa,
    )
    # Seeds: E-optimal roundings for kappa, A-optimal ones otherwise.
    return Relaxed(bounds, rel_e if problem.objective == "kappa" else rel_c)


# -- seeds --------------------------------------------------------------------------
def _no_starts(space: DesignSpace) -> Starts:
    n = space.problem.n_units
    return Starts(
        np.zeros((0, space.n_params)), np.zeros((0, n), np.int32), np.zeros((0, n), np.int32)
    )


def _relaxation_seeds(space: DesignSpace, rel: Relaxation, count: int, rng) -> list[Starts]:
    """Designs from the relaxation: the deterministic rounding and randomised ones."""
    p = space.problem
    picks = [rel.rounded(p.n_units)] + [rel.sampled(p.n_units, rng) for _ in range(count - 1)]
    c = rel.candidates
    return [
        Starts(*(v[None] for v in space.encode(c.positions[idx], c.directions[idx])))
        for idx in picks
        if len(idx) == p.n_units
    ]


def _corner_seeds(space: DesignSpace) -> list[Starts]:
    """The exact optimum on the corners, as a start, where that is a finite search.

    Corners belong to the surface, the edges and the solid cube; with axis
    directions (or chips, whose rotation does not matter) the corner problem
    is finite and solved exactly in seconds, and it is a strong start for a
    combinatorial choice (the axes) that local search handles poorly.
    """
    problem = space.problem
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
    return [Starts(*(v[None] for v in space.encode(res.positions, res.directions)))]


def seed_stage(space: DesignSpace, seeding: Relaxation | None, starts: int, rng) -> Starts:
    """Starts from the relaxation's roundings and from the exact corner optimum."""
    seeds = []
    if seeding is not None and seeding.status in ("optimal", "optimal_inaccurate"):
        # A seed need not be accurate: an inaccurate solve still rounds to good starts.
        seeds = _relaxation_seeds(space, seeding, min(8, max(1, starts // 8)), rng)
    seeds += _corner_seeds(space)
    return Starts.concat(seeds) if seeds else _no_starts(space)


# -- local solves ---------------------------------------------------------------------
def solve_batches(
    problem: SearchProblem,
    starts: Starts,
    weight: float,
    batch_size: int,
    settings: Settings = EXPLORE,
) -> tuple[Designs, np.ndarray]:
    """Solve designs in fixed-size batches (padding the last), so one compilation serves all.

    Returns the solved designs and their GDOP.
    """
    import jax.numpy as jnp

    fn = batch_solver(problem, settings)
    n = len(starts.x)
    lam = jnp.zeros((batch_size, DesignSpace(problem).n_constraints))
    mu = jnp.full((batch_size,), MU0)
    w = jnp.full((batch_size,), weight, jnp.float64)
    parts, gdops = [], []
    for start in range(0, n, batch_size):
        stop = min(n, start + batch_size)
        idx = np.concatenate([np.arange(start, stop), np.full(batch_size - (stop - start), start)])
        out = fn(
            jnp.asarray(starts.x[idx]),
            jnp.asarray(starts.slots[idx]),
            jnp.asarray(starts.axes[idx]),
            w,
            lam,
            mu,
        )
        keep = slice(0, stop - start)
        parts.append(
            Designs(
                np.asarray(out.x)[keep],
                starts.slots[start:stop],
                starts.axes[start:stop],
                np.asarray(out.objective)[keep],
                np.asarray(out.violation)[keep],
            )
        )
        gdops.append(np.asarray(out.gdop)[keep])
    return Designs.concat(parts), np.concatenate(gdops)


def _batch_starts(problem: SearchProblem, key, b: int, batch_size: int, seeds: Starts) -> Starts:
    """Batch `b` of random starts; the seeds replace the first starts of batch 0."""
    import jax

    x, s, a = (np.array(v) for v in random_starts(problem, jax.random.fold_in(key, b), batch_size))
    if b == 0:
        k = min(batch_size, len(seeds.x))
        x[:k], s[:k], a[:k] = seeds.x[:k], seeds.slots[:k], seeds.axes[:k]
    return Starts(x, s, a)


def explore_stage(
    problem: SearchProblem,
    seeds: Starts,
    *,
    starts: int,
    seed: int,
    batch_size: int,
    weight: float,
    t0: float,
    time_limit: float | None,
    report: Progress,
) -> Exploration:
    """Batched multistart from `seeds` and random starts; no batch begins after the time limit."""
    import jax

    key = jax.random.PRNGKey(seed)
    parts, history, done, best = [], [], 0, math.inf
    time_limited = False
    for b in range(math.ceil(starts / batch_size)):
        if time_limit is not None and b > 0 and time.perf_counter() - t0 > time_limit:
            time_limited = True
            break
        batch = _batch_starts(problem, key, b, batch_size, seeds)
        take = min(batch_size, starts - done)
        solved, gdop = solve_batches(problem, batch, weight, batch_size)
        parts.append(solved.take(slice(0, take)))
        done += take
        ok = parts[-1].violation <= PROGRESS_FEASIBLE
        if ok.any():
            best = min(best, float(np.min(gdop[:take][ok])))
        history.append((time.perf_counter() - t0, done, best))
        report("search", done, starts, best)
    return Exploration(Designs.concat(parts), tuple(history), time_limited)


def polish_stage(problem: SearchProblem, designs: Designs, weight: float) -> Designs:
    """The most promising designs, polished: tight augmented Lagrangian, then KKT Newton steps."""
    chosen = designs.take(designs.ranked(NEAR_FEASIBLE)[:POLISH_COUNT])
    solved, _ = solve_batches(problem, chosen, weight, POLISH_COUNT, POLISH)
    # Padded to POLISH_COUNT (repeating the first), so one compilation serves every call.
    n = len(solved)
    pad = np.concatenate([np.arange(n), np.zeros(POLISH_COUNT - n, int)])
    x, figures = kkt_refine(problem, solved.x[pad], solved.slots[pad], solved.axes[pad], weight)
    x, f, v = (
        np.array(x[:n]),
        figures.objective[:n].astype(float),
        figures.violation[:n].astype(float),
    )
    return Designs(x, solved.slots, solved.axes, f, v)


def _neighbours(problem: SearchProblem, slots: np.ndarray, axes: np.ndarray) -> list:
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


def swap_stage(
    problem: SearchProblem,
    best: Design,
    *,
    weight: float,
    batch_size: int,
    report: Callable[[int], None],
) -> Swapped:
    """Local swaps of the discrete choices around `best`, while they improve (at most SWAP_ROUNDS)."""
    tried = 0
    for _ in range(SWAP_ROUNDS):
        nb = _neighbours(problem, best.slots, best.axes)
        if not nb:
            break
        starts = Starts(
            np.repeat(best.x[None], len(nb), axis=0),
            np.stack([n[0] for n in nb]).astype(np.int32),
            np.stack([n[1] for n in nb]).astype(np.int32),
        )
        explored, _ = solve_batches(problem, starts, weight, batch_size)
        tried += len(nb)
        candidate = polish_stage(problem, explored, weight).best()
        report(tried)
        if not candidate.better_than(best):
            break
        best = candidate
    return Swapped(best, tried)


def _continuous_outcome(
    problem: SearchProblem,
    space: DesignSpace,
    seeds: Starts,
    exploration: Exploration,
    swapped: Swapped,
) -> Outcome:
    """The search's answer; with nothing decoupled, the best objective of everything tried."""
    import jax.numpy as jnp

    best = swapped.best
    if best.violation > COUPLING_TOL:
        # Nothing decoupled: the best layout is then the best objective
        # among everything tried (exploration and polish), coupled or not.
        explored = exploration.designs
        j = int(np.argmin(explored.objective))
        if explored.objective[j] < best.objective:
            best = explored.design(j)
    pos, dirs = space.geometry(jnp.asarray(best.x), jnp.asarray(best.slots), jnp.asarray(best.axes))
    n_starts = len(exploration.designs) + swapped.tried
    method = (
        f"multistart ({n_starts} starts, {len(seeds.x)} seeded by the relaxation or the exact "
        "corner optimum) + KKT polish"
    )
    return Outcome(
        np.asarray(pos),
        np.asarray(dirs),
        best.objective,
        best.violation <= COUPLING_TOL,
        best.violation,
        n_starts,
        method,
    )


def enumerate_stage(problem: SearchProblem, report: Progress) -> tuple[Outcome, float | None]:
    """Score every design of a finite space: the outcome and the exact optimum (GDOP) if decoupled."""
    res = exact_search(problem, progress=lambda f: report("enumerate", f, 1.0, math.nan))
    exact = math.sqrt(res.objective) if problem.objective == "gdop" and res.feasible else None
    positions = np.repeat(res.positions, 3, axis=0) if problem.triaxial else res.positions
    directions = res.directions.reshape(-1, 3)
    violation, (lo, hi) = 0.0, problem.coupling_rows
    if not res.feasible and hi > lo:
        violation = float(np.max(np.abs(coupling_matrix(positions, directions)[lo:hi])))
    outcome = Outcome(
        positions,
        directions,
        res.objective,
        res.feasible,
        violation,
        res.designs,
        f"exact enumeration of {n_designs(problem)} designs",
    )
    return outcome, exact


# -- verification -------------------------------------------------------------------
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


def _snap(layout: Layout) -> Layout:
    """The layout snapped to short exact values, if that keeps its GDOP and decoupling.

    The stored coordinates are then the floats nearest the exact values, so
    the exact layer's decision is about the stored layout itself (``exact``).
    """
    from gfopt import symbolic

    try:
        candidate = symbolic.snap_layout(layout)
        before, after = analyse(layout), analyse(candidate)
    except GfoptError:  # snapping broke the layout (a direction, the rank): keep the floats
        return layout
    if abs(after.gdop - before.gdop) <= 1e-9 and after.coupling_label in (
        before.coupling_label,
        "none",
    ):
        return candidate
    return layout


def verify_stage(problem: SearchProblem, outcome: Outcome, *, name: str, source: dict) -> Verified:
    """Build the layout; snap it and decide its decoupling exactly where it snaps."""
    notes = (
        ""
        if outcome.feasible
        else (
            f"recursive: no layout decoupled in the {problem.decouple} sense was found; "
            f"this is the best found (largest residual {outcome.violation:.3g})"
        )
    )
    if not outcome.feasible:
        source = {**source, "recursive": True}
    from gfopt import symbolic

    layout = _build_layout(
        problem, outcome.positions, outcome.directions, name=name, source=source, notes=notes
    )
    if outcome.feasible:
        layout = _snap(layout)
    return Verified(layout, symbolic.decoupling_check(layout))


# -- the driver ---------------------------------------------------------------------
class Found(NamedTuple):
    """What the stages before verification found."""

    outcome: Outcome
    bounds: Bounds
    history: tuple[tuple[float, int, float], ...]
    time_limited: bool


def _continuous_search(
    problem: SearchProblem,
    relaxed: Relaxed,
    *,
    starts: int,
    seed: int,
    batch_size: int,
    weight: float,
    t0: float,
    time_limit: float | None,
    report: Progress,
) -> Found:
    """seed -> explore -> polish -> swap, for a design space with continuous parameters."""
    space = DesignSpace(problem)
    seeds = seed_stage(space, relaxed.seeding, starts, np.random.default_rng(seed))
    exploration = explore_stage(
        problem,
        seeds,
        starts=starts,
        seed=seed,
        batch_size=batch_size,
        weight=weight,
        t0=t0,
        time_limit=time_limit,
        report=report,
    )
    best = polish_stage(problem, exploration.designs, weight).best()
    n, shown = len(exploration.designs), exploration.history[-1][2]
    swapped = swap_stage(
        problem,
        best,
        weight=weight,
        batch_size=batch_size,
        report=lambda k: report("swaps", n + k, n + k, shown),
    )
    outcome = _continuous_outcome(problem, space, seeds, exploration, swapped)
    return Found(outcome, relaxed.bounds, exploration.history, exploration.time_limited)


def _discrete_search(
    problem: SearchProblem, *, relaxation: bool, certify: bool, t0: float, report: Progress
) -> Found:
    """enumerate, then the bounds, for a finite design space."""
    outcome, exact = enumerate_stage(problem, report)
    bounds = relax_stage(problem, exact=exact, relaxation=relaxation, certify=certify).bounds
    return Found(outcome, bounds, ((time.perf_counter() - t0, outcome.starts, math.nan),), False)


def check_budget(starts: int, seed: int, time_limit: float | None) -> None:
    if starts < 1:
        raise GfoptError(f"must be at least 1, got {starts}", where="--starts")
    if seed < 0:
        raise GfoptError(f"must be a non-negative integer, got {seed}", where="--seed")
    if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
        raise GfoptError(
            f"must be a positive number of seconds, got {time_limit}", where="--time-limit"
        )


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
        time_limit: seconds, counted from the call (bounds included), after
            which no further batch of starts begins.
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

    Raises:
        GfoptError: a budget that cannot be run (no starts, a negative seed,
            a time limit that is not a positive number).
    """
    check_budget(starts, seed, time_limit)
    t0 = time.perf_counter()
    weight = problem.weight if weight is None else float(weight)
    report = progress or (lambda *a: None)
    # Tiny systems only: a second BLAS thread spins more than it computes (gfopt/_blas.py).
    with one_blas_thread():
        if problem.discrete:
            found = _discrete_search(
                problem, relaxation=relaxation, certify=certify, t0=t0, report=report
            )
        else:
            relaxed = relax_stage(problem, relaxation=relaxation, certify=certify)
            found = _continuous_search(
                problem,
                relaxed,
                starts=starts,
                seed=seed,
                batch_size=batch_size,
                weight=weight,
                t0=t0,
                time_limit=time_limit,
                report=report,
            )
        return _verified_result(problem, found, name=name, seed=seed, weight=weight, t0=t0)


def _verified_result(
    problem: SearchProblem, found: Found, *, name: str | None, seed: int, weight: float, t0: float
) -> SearchResult:
    """verify, then the :class:`SearchResult` of what the stages found."""
    outcome = found.outcome
    options = {**problem.options(), "weight": weight}
    source = {
        "generator": "gfopt search",
        "options": options,
        "seed": seed,
        "starts": outcome.starts,
        "method": outcome.method,
    }
    default_name = (
        f"search-chips{problem.n_units}" if problem.triaxial else f"search-n{problem.n_units}"
    )
    verified = verify_stage(problem, outcome, name=name or default_name, source=source)
    return SearchResult(
        problem=problem,
        layout=verified.layout,
        metrics=analyse(verified.layout),
        objective=outcome.objective,
        feasible=outcome.feasible,
        violation=outcome.violation,
        bounds=found.bounds,
        starts=outcome.starts,
        seconds=time.perf_counter() - t0,
        time_limited=found.time_limited,
        method=outcome.method,
        seed=seed,
        history=found.history,
        check=verified.check,
    )
