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

from gfopt.search._mounts import AXES, MOUNTS
from gfopt.search._problem import SearchProblem
from gfopt.search._relax import _centripetal_rows

__all__ = ["MAX_CANDIDATES", "ExactResult", "exact_search"]

#: Enumerate by bit masks up to this many candidates (2^24 masks).
MAX_CANDIDATES = 24
#: A coupling entry at most this large counts as zero (entries of exact
#: designs are sums of small integers and halves, evaluated to rounding).
ZERO = 1e-9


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


def candidates(problem: SearchProblem):
    """``(points (C,3), axes (C,3) or None, info (C,36), coupling (C,36))``."""
    pts = MOUNTS[problem.mount].base
    if problem.triaxial:
        Jt = np.concatenate(
            [np.transpose(_cross(pts), (0, 2, 1)), np.broadcast_to(np.eye(3), (len(pts), 3, 3))], 2
        )
        K = np.stack([_centripetal_rows(pts, np.broadcast_to(AXES[k], pts.shape)) for k in range(3)], 1)
        info = np.einsum("pki,pkj->pij", Jt, Jt)
        coup = np.einsum("pki,pkj->pij", Jt, K)
        return pts, None, info.reshape(-1, 36), coup.reshape(-1, 36)
    r = np.repeat(pts, 3, axis=0)
    th = np.tile(AXES, (len(pts), 1))
    j = np.concatenate([np.cross(r, th), th], 1)
    k = _centripetal_rows(r, th)
    return r, th, np.einsum("ci,cj->cij", j, j).reshape(-1, 36), np.einsum("ci,cj->cij", j, k).reshape(-1, 36)


def _cross(r: np.ndarray) -> np.ndarray:
    z = np.zeros(len(r))
    x, y, w = r[:, 0], r[:, 1], r[:, 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def n_designs(problem: SearchProblem) -> int:
    """How many subsets an exact search scores."""
    pts = MOUNTS[problem.mount].base
    c = len(pts) if problem.triaxial else 3 * len(pts)
    return math.comb(c, problem.n_units)


def exact_search(problem: SearchProblem, *, chunk: int = 1 << 18, progress=None) -> ExactResult:
    """Score every design of a finite problem; return the best (first in mask order on ties).

    Args:
        problem: a problem with ``problem.discrete``.
        chunk: masks per vectorised chunk.
        progress: optional ``callback(done_fraction)``.
    """
    if not problem.discrete:
        raise ValueError("exact_search needs a finite design space")
    r, th, info, coup = candidates(problem)
    c = len(info)
    if c > MAX_CANDIDATES:
        raise ValueError(f"{c} candidates is too many to enumerate")
    lo, hi = problem.coupling_rows
    bits = np.arange(c, dtype=np.int64)
    best = (math.inf, None, False)
    total = 1 << c
    scored = feasible_count = 0
    for start in range(0, total, chunk):
        masks = np.arange(start, min(total, start + chunk), dtype=np.int64)
        masks = masks[_popcount(masks) == problem.n_units]
        if progress is not None:
            progress(min(1.0, (start + chunk) / total))
        if not len(masks):
            continue
        sel = ((masks[:, None] >> bits[None, :]) & 1).astype(np.float64)
        scored += len(masks)
        keep = np.ones(len(masks), bool)
        if (lo, hi) == (0, 6):
            # Full decoupling C = 0 is J^T K = 0 (J^T J is invertible): no solve needed.
            keep = np.max(np.abs(sel @ coup), axis=1) <= ZERO
            masks, sel = masks[keep], sel[keep]
        M = (sel @ info).reshape(-1, 6, 6)
        ev = np.linalg.eigvalsh(M) if len(M) else np.zeros((0, 6))
        ok = ev[:, 0] > 1e-9 * ev[:, -1] if len(M) else np.zeros(0, bool)
        if hi > lo and (lo, hi) != (0, 6) and len(M):
            JK = (sel @ coup).reshape(-1, 6, 6)
            Cm = np.full_like(JK, np.inf)
            Cm[ok] = np.linalg.solve(M[ok], JK[ok])
            ok &= np.max(np.abs(Cm[:, lo:hi, :]), axis=(1, 2)) <= ZERO
        feasible_count += int(ok.sum())
        if not ok.any():
            continue
        f = np.full(len(masks), np.inf)
        Mi = np.linalg.inv(M[ok])
        g2 = np.trace(Mi, axis1=1, axis2=2)
        kap = np.sqrt(ev[ok, -1] / ev[ok, 0])
        if problem.objective == "gdop":
            f[ok] = g2
        elif problem.objective == "kappa":
            f[ok] = kap
        else:
            f[ok] = np.sqrt(g2) + problem.weight * kap
        i = int(np.argmin(f))
        if f[i] < best[0] - 1e-12:
            best = (float(f[i]), int(masks[i]), True)
    if best[1] is None:
        # Nothing feasible: return the best-GDOP design of any coupling.
        relaxed = dataclasses.replace(problem, decouple="none")
        res = exact_search(relaxed, chunk=chunk)
        return dataclasses.replace(res, feasible=False, designs=scored, feasible_designs=0)
    chosen = [k for k in range(c) if (best[1] >> k) & 1]
    pos = r[chosen]
    dirs = np.broadcast_to(np.eye(3), (len(chosen), 3, 3)).copy() if th is None else th[chosen]
    return ExactResult(pos, dirs, best[0], True, scored, feasible_count)
