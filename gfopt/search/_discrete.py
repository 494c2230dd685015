"""Exact search of finite design spaces by enumeration.

A problem is finite when elements sit at points (``corners``, ``faces``) and
either their directions are body axes (``--aligned``) or they are triaxial
chips (whose rotation changes neither ``J^T J`` nor ``C``; see
``docs/search.md``).  The candidates are then (point, axis) pairs (each used
at most once, so a point holds at most three elements) or points (one chip
each), at most 24 of them, and every subset of the right size is scored:
its information ``sum F_i`` and ``J^T K = sum j_i k_i^T`` are sums of
per-candidate terms, so a chunk of subsets is one matrix product.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from gfopt.geometry import COUPLING_TOL
from gfopt.search._candidates import CandidateSet, chip_candidates, element_candidates
from gfopt.search._mounts import AXES, MOUNTS
from gfopt.search._problem import SearchProblem

__all__ = ["MAX_CANDIDATES", "ExactResult", "exact_search"]

#: Enumerate by bit masks up to this many candidates (2^24 masks).
MAX_CANDIDATES = 24


@dataclasses.dataclass(frozen=True)
class ExactResult:
    """The optimum of a finite design space."""

    positions: np.ndarray  # (n_units, 3) points
    directions: np.ndarray  # (n_units, 3) axes (identity rows for chips)
    objective: float
    feasible: bool
    designs: int  # subsets scored
    feasible_designs: int


def _popcount(x: np.ndarray) -> np.ndarray:
    x = x - ((x >> 1) & 0x55555555)
    x = (x & 0x33333333) + ((x >> 2) & 0x33333333)
    x = (x + (x >> 4)) & 0x0F0F0F0F
    return (x * 0x01010101 & 0xFFFFFFFF) >> 24


def candidates(problem: SearchProblem) -> CandidateSet:
    """The finite design space's candidates: (point, axis) pairs, or a chip per point."""
    pts = MOUNTS[problem.mount].base
    return chip_candidates(pts) if problem.triaxial else element_candidates(pts, AXES)


def n_designs(problem: SearchProblem) -> int:
    """How many subsets an exact search scores."""
    pts = MOUNTS[problem.mount].base
    c = len(pts) if problem.triaxial else 3 * len(pts)
    return math.comb(c, problem.n_units)


def _score_chunk(problem: SearchProblem, masks: np.ndarray, info: np.ndarray, coup: np.ndarray):
    """Objective of each mask (``inf`` unless decoupled and of full rank) and the masks kept.

    Returns ``(masks, objective)``; full decoupling is checked as ``J^T K = 0``
    first (no solve), which also drops most masks before any eigenvalue.
    """
    lo, hi = problem.coupling_rows
    bits = np.arange(info.shape[0], dtype=np.int64)
    sel = ((masks[:, None] >> bits[None, :]) & 1).astype(np.float64)
    if (lo, hi) == (0, 6):
        # Full decoupling C = 0 is J^T K = 0 (J^T J is invertible): no solve needed.
        keep = np.max(np.abs(sel @ coup), axis=1) <= COUPLING_TOL
        masks, sel = masks[keep], sel[keep]
    M = (sel @ info).reshape(-1, 6, 6)
    f = np.full(len(masks), np.inf)
    if not len(M):
        return masks, f
    ev = np.linalg.eigvalsh(M)
    ok = ev[:, 0] > 1e-9 * ev[:, -1]
    if hi > lo and (lo, hi) != (0, 6):
        JK = (sel @ coup).reshape(-1, 6, 6)
        Cm = np.full_like(JK, np.inf)
        Cm[ok] = np.linalg.solve(M[ok], JK[ok])
        ok &= np.max(np.abs(Cm[:, lo:hi, :]), axis=(1, 2)) <= COUPLING_TOL
    if not ok.any():
        return masks, f
    g2 = np.trace(np.linalg.inv(M[ok]), axis1=1, axis2=2)
    kap = np.sqrt(ev[ok, -1] / ev[ok, 0])
    if problem.objective == "gdop":
        f[ok] = g2
    elif problem.objective == "kappa":
        f[ok] = kap
    else:
        f[ok] = np.sqrt(g2) + problem.weight * kap
    return masks, f


def exact_search(problem: SearchProblem, *, chunk: int = 1 << 18, progress=None) -> ExactResult:
    """Score every design of a finite problem; return the best (first in mask order on ties).

    Args:
        problem: a problem with ``problem.discrete``.
        chunk: masks per vectorised chunk.
        progress: optional ``callback(done_fraction)``.
    """
    if not problem.discrete:
        raise ValueError("exact_search needs a finite design space")
    cands = candidates(problem)
    c = len(cands.info)
    if c > MAX_CANDIDATES:
        raise ValueError(f"{c} candidates is too many to enumerate")
    info, coup = cands.info.reshape(c, 36), cands.coupling.reshape(c, 36)
    best_f, best_mask = math.inf, None
    total = 1 << c
    scored = feasible_count = 0
    for start in range(0, total, chunk):
        masks = np.arange(start, min(total, start + chunk), dtype=np.int64)
        masks = masks[_popcount(masks) == problem.n_units]
        if progress is not None:
            progress(min(1.0, (start + chunk) / total))
        scored += len(masks)
        masks, f = _score_chunk(problem, masks, info, coup)
        feasible_count += int(np.isfinite(f).sum())
        if len(f) and np.isfinite(f).any():
            i = int(np.argmin(f))
            if f[i] < best_f - 1e-12:
                best_f, best_mask = float(f[i]), int(masks[i])
    if best_mask is None:
        # Nothing feasible: return the best-GDOP design of any coupling.
        relaxed = dataclasses.replace(problem, decouple="none")
        res = exact_search(relaxed, chunk=chunk)
        return dataclasses.replace(res, feasible=False, designs=scored, feasible_designs=0)
    chosen = [k for k in range(c) if (best_mask >> k) & 1]
    return ExactResult(
        cands.positions[chosen], cands.directions[chosen], best_f, True, scored, feasible_count
    )
