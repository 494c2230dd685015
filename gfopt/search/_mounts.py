"""Mount sets: where on (or in) the normalised cube elements may sit.

Every mount set is described by *slots*.  A slot is a base point ``b`` and
``t`` tangent directions ``e_1..e_t``; an element in the slot sits at

    r = b + sum_k sin(u_k) e_k,        u in R^t,

so the smooth, unconstrained parameters ``u`` reach exactly the closed set
(``sin`` maps onto ``[-1, 1]``).  All slots of one mount set have the same
``t``, which keeps the parameter vector's shape fixed for ``jit``/``vmap``:

* ``surface``: 6 slots (the faces), ``t = 2`` (the face's two in-plane axes);
* ``faces``: 6 slots (the face centres), ``t = 0``;
* ``edges``: 12 slots (the edges), ``t = 1``;
* ``corners``: 8 slots (the vertices), ``t = 0``;
* ``interior``: 1 slot (the centre), ``t = 3`` (the solid cube).

Discrete mount sets (``t = 0``) are *points*; a point holds at most one chip,
or at most three single-axis elements (one per body axis when ``--aligned``).
The search works at half-edge 1; output is rescaled afterwards.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

__all__ = ["AXES", "CORNERS", "MOUNTS", "POINT_CAPACITY", "Mount", "mount", "proper_axis_rotations"]

#: Single-axis elements one discrete point may hold (a triaxial chip's worth).
POINT_CAPACITY = 3

#: The body axes, the directions ``--aligned`` allows (up to sign, which
#: changes neither J^T J nor J^T K).
AXES = np.eye(3)
#: The corners of the normalised cube.
CORNERS = np.asarray(list(itertools.product((1.0, -1.0), repeat=3)))


@dataclasses.dataclass(frozen=True)
class Mount:
    """A mount set as slot tables (see the module docstring)."""

    name: str
    base: np.ndarray  # (slots, 3)
    tangents: np.ndarray  # (slots, t, 3)
    description: str

    @property
    def n_slots(self) -> int:
        return int(self.base.shape[0])

    @property
    def n_free(self) -> int:
        """Continuous position parameters per element (``t``)."""
        return int(self.tangents.shape[1])

    @property
    def discrete(self) -> bool:
        """True when elements sit at a finite set of points."""
        return self.n_free == 0

    def points(self) -> np.ndarray:
        """Every position on a grid of the mount set (``(P, 3)``, unique)."""
        return self.grid(2)

    def grid(self, per_edge: int) -> np.ndarray:
        """A grid of ``per_edge`` values per free coordinate, in ``[-1, 1]``, deduplicated."""
        if self.discrete:
            return self.base.copy()
        ticks = np.linspace(-1.0, 1.0, per_edge)
        coefs = np.stack(np.meshgrid(*[ticks] * self.n_free, indexing="ij"), -1).reshape(
            -1, self.n_free
        )
        # (slots, grid points, 3): every slot's base plus every combination of its tangents.
        pts = self.base[:, None, :] + np.einsum("gk,skd->sgd", coefs, self.tangents)
        pts = np.round(pts.reshape(-1, 3), 12) + 0.0
        return np.unique(pts, axis=0)

    def hull_vertices(self) -> np.ndarray:
        """Points whose convex hull contains the mount set and which belong to it.

        A convex function of the position is largest over the mount set at one
        of these: the points themselves for a discrete set, the cube's corners
        for the others (each contains the corners).
        """
        return self.base.copy() if self.discrete else CORNERS.copy()


def _faces() -> tuple[np.ndarray, np.ndarray]:
    base, tangents = [], []
    for a in range(3):
        others = [k for k in range(3) if k != a]
        for s in (1.0, -1.0):
            base.append(s * AXES[a])
            tangents.append(AXES[others])
    return np.asarray(base), np.asarray(tangents)


def _edges() -> tuple[np.ndarray, np.ndarray]:
    base, tangents = [], []
    for c in range(3):
        a, b = (k for k in range(3) if k != c)
        for sa, sb in itertools.product((1.0, -1.0), repeat=2):
            base.append(sa * AXES[a] + sb * AXES[b])
            tangents.append(AXES[[c]])
    return np.asarray(base), np.asarray(tangents)


def _build() -> dict[str, Mount]:
    fb, ft = _faces()
    eb, et = _edges()
    corners = CORNERS
    return {
        "surface": Mount("surface", fb, ft, "anywhere on the cube's surface"),
        "faces": Mount("faces", fb, np.zeros((6, 0, 3)), "the centres of the six faces"),
        "edges": Mount("edges", eb, et, "anywhere on the twelve edges"),
        "corners": Mount("corners", corners, np.zeros((8, 0, 3)), "the eight corners"),
        "interior": Mount("interior", np.zeros((1, 3)), AXES[None], "anywhere in the solid cube"),
    }


MOUNTS: dict[str, Mount] = _build()


def mount(name: str) -> Mount:
    """The mount set called `name` (one of :data:`MOUNTS`)."""
    return MOUNTS[name]


def proper_axis_rotations() -> np.ndarray:
    """The 24 proper rotations that map body axes to body axes, ``(24, 3, 3)``.

    Signed permutation matrices with determinant +1; the first is the identity.
    """
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            for row, (col, s) in enumerate(zip(perm, signs)):
                m[row, col] = s
            if np.linalg.det(m) > 0:
                mats.append(m)
    mats.sort(key=lambda m: (not np.allclose(m, np.eye(3)), tuple(m.ravel())))
    return np.asarray(mats)
