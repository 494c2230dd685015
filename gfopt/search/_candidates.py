"""Candidate elements and chips, and their per-candidate terms.

Both the convex relaxation (:mod:`gfopt.search._relax`) and the exact
enumeration (:mod:`gfopt.search._discrete`) choose a subset of candidates:
single-axis elements ``(r_i, theta_i)`` (every point of a set times every
direction of a set), or triaxial chips at points.  A selection's information
``J^T J = sum F_i`` and ``J^T K = sum j_i k_i^T`` are sums of per-candidate
terms, computed here once from :mod:`gfopt.geometry`'s ``J`` and ``K`` rows.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from gfopt.geometry import centripetal_matrix, regression_matrix
from gfopt.search._mounts import AXES

__all__ = ["CandidateSet", "chip_rows", "element_candidates", "chip_candidates"]


def chip_rows(centres: np.ndarray) -> np.ndarray:
    """``(P, 3, 6)``: the rows of J of a chip at each centre with the body axes.

    Row k is ``[(c x e_k)^T, e_k^T]``, so this is ``G(c)^T`` with
    ``G(c) = [[c x]; I]``: ``j = G(c) theta`` for an element at ``c`` with
    direction ``theta``, and a chip with axes ``Theta`` has ``J = Theta G(c)^T``.
    """
    centres = np.asarray(centres, float)
    positions = np.repeat(centres, 3, axis=0)
    directions = np.tile(AXES, (len(centres), 1))
    return regression_matrix(positions, directions).reshape(len(centres), 3, 6)


@dataclasses.dataclass(frozen=True)
class CandidateSet:
    """Candidates: per candidate, its point index, direction, information and coupling terms."""

    points: np.ndarray  # (P, 3)
    point_of: np.ndarray  # (C,) index into points
    directions: np.ndarray  # (C, 3), or (C, 3, 3) for chips (identity rotation)
    info: np.ndarray  # (C, 6, 6) information F_i
    coupling: np.ndarray  # (C, 6, 6) contribution to J^T K
    capacity: float  # the most candidates one point may carry

    @property
    def chips(self) -> bool:
        return self.directions.ndim == 3

    @property
    def positions(self) -> np.ndarray:
        """``(C, 3)``: each candidate's point."""
        return self.points[self.point_of]


def element_candidates(
    points: np.ndarray, directions: np.ndarray, capacity: float = math.inf
) -> CandidateSet:
    """Every point of `points` with every direction of `directions` (point-major order)."""
    points = np.asarray(points, float)
    point_of = np.repeat(np.arange(len(points)), len(directions))
    th = np.tile(np.asarray(directions, float), (len(points), 1))
    r = points[point_of]
    j = regression_matrix(r, th)
    k = centripetal_matrix(r, th)
    return CandidateSet(
        points=points,
        point_of=point_of,
        directions=th,
        info=np.einsum("ci,cj->cij", j, j),
        coupling=np.einsum("ci,cj->cij", j, k),
        capacity=capacity,
    )


def chip_candidates(points: np.ndarray) -> CandidateSet:
    """A triaxial chip (body axes) at each point; one chip per point.

    A chip's rotation changes neither its information nor its coupling
    (docs/search.md), so the body axes stand for every rotation.
    """
    points = np.asarray(points, float)
    Jc = chip_rows(points)
    positions = np.repeat(points, 3, axis=0)
    Kc = centripetal_matrix(positions, np.tile(AXES, (len(points), 1))).reshape(len(points), 3, 6)
    return CandidateSet(
        points=points,
        point_of=np.arange(len(points)),
        directions=np.broadcast_to(np.eye(3), (len(points), 3, 3)).copy(),
        info=np.einsum("pki,pkj->pij", Jc, Jc),
        coupling=np.einsum("pki,pkj->pij", Jc, Kc),
        capacity=1.0,
    )
