"""The layout: N single-axis sensing elements fixed to a rigid block.

A layout is the one data type that flows through gfopt.  Element ``i`` has an
id, a body-frame position ``r_i``, a unit sensing direction ``theta_i`` and an
optional chip.  A *chip* groups two or three elements that sit at one point
with mutually orthogonal axes (a triaxial chip such as the ADXL345 gives three
right-handed axes).  An element is an accelerometer (the default) or a gyro
(``kinds``): an IMU chip holds an accelerometer triad and a gyro triad at one
point.  κ, GDOP and the decoupling test are those of the accelerometers (the
gyro-free estimator, :meth:`Layout.accelerometers`); gyros enter the
Cramér–Rao bound and the estimators of recordings.  Ids follow the paper: ``a11``..``a43`` for chip ``i`` axis
``j`` and ``a1``..``aN`` for single-axis sensors, but any identifier that is a
valid Python name (and not one of the reserved symbols ``L``, ``w_x``,
``w_y``, ``w_z``) is accepted.

Layouts are immutable and validated when built.  They are JAX pytrees whose
leaves are the position and direction arrays, so a jitted function can take a
layout and differentiate with respect to its geometry.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gfopt import _display
from gfopt.errors import LayoutError
from gfopt.units import METRES_PER_UNIT

__all__ = ["ELEMENT_KINDS", "LENGTH_UNITS", "MIN_SENSORS", "RESERVED_NAMES", "Layout"]

#: What an element measures: specific force along its direction (m/s^2), or
#: angular rate about it (rad/s).  The first is the default.
ELEMENT_KINDS = ("accelerometer", "gyro")

#: Length units a layout may be written in.  ``"normalised"`` means the
#: paper's convention: the cube has half-edge 1 (``L/2 = 1``).
LENGTH_UNITS: dict[str, float | None] = {"normalised": None, **METRES_PER_UNIT}

#: Symbols used in equations, which sensor ids may not shadow.
RESERVED_NAMES = frozenset({"L", "w_x", "w_y", "w_z", "t", "I", "E", "S", "N", "O", "Q"})

#: Six unknowns (angular and linear acceleration) need at least six accelerometers.
MIN_SENSORS = 6

_ID_PATTERN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

#: Tolerances for validation: positions are compared relative to the layout's
#: size, directions absolutely (they are unit vectors).
POSITION_RTOL = 1e-9
ORTHOGONALITY_TOL = 1e-6


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=np.float64, copy=True)
    array.setflags(write=False)
    return array


@dataclasses.dataclass(frozen=True, eq=False)
class Layout:
    """An immutable, validated set of sensing elements on a rigid block.

    Args:
        ids: one id per element, distinct.
        positions: ``(N, 3)`` body-frame positions ``r_i``, in `length_unit`.
        directions: ``(N, 3)`` sensing directions; normalised on construction.
        chips: one chip id (or ``None``) per element; ``None`` for all by default.
        kinds: one of :data:`ELEMENT_KINDS` per element; all ``"accelerometer"``
            by default.
        name: a short name (catalogue key or file stem).
        length_unit: one of :data:`LENGTH_UNITS`.
        cube_edge: the edge length of the cube the layout lives on, in
            `length_unit`, or ``None`` for a layout not tied to a cube.
        source: where the layout comes from (paper, figure, equations).
        reported: values the source reports (e.g. ``{"kappa": 1.414}``).
        notes: free text, e.g. discrepancies found in the source.

    Raises:
        LayoutError: a non-finite number, a zero direction, duplicate or
            invalid ids, an unknown kind, a chip whose axes are not
            co-located, or whose axes of one kind are not orthogonal and
            right-handed, fewer than six accelerometers, or an element
            outside the cube.
    """

    ids: tuple[str, ...]
    positions: np.ndarray
    directions: np.ndarray
    chips: tuple[str | None, ...] = ()
    name: str = "layout"
    length_unit: str = "normalised"
    cube_edge: float | None = None
    source: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    reported: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    notes: str = ""
    kinds: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        ids = tuple(str(i) for i in self.ids)
        n = len(ids)
        positions = np.asarray(self.positions, dtype=np.float64)
        directions = np.asarray(self.directions, dtype=np.float64)
        chips = tuple(self.chips) if len(self.chips) else (None,) * n
        kinds = tuple(str(k) for k in self.kinds) if len(self.kinds) else ("accelerometer",) * n
        _validate_ids(ids)
        if positions.shape != (n, 3):
            raise LayoutError(f"positions have shape {positions.shape}, expected ({n}, 3)")
        if directions.shape != (n, 3):
            raise LayoutError(f"directions have shape {directions.shape}, expected ({n}, 3)")
        if len(chips) != n:
            raise LayoutError(f"{len(chips)} chip entries for {n} sensors")
        if len(kinds) != n:
            raise LayoutError(f"{len(kinds)} kind entries for {n} sensors")
        for sensor, kind in zip(ids, kinds):
            if kind not in ELEMENT_KINDS:
                raise LayoutError(
                    f"unknown kind {kind!r} (expected one of {', '.join(ELEMENT_KINDS)})",
                    where=f"sensor {sensor}",
                )
        chips = tuple(None if c in (None, "") else str(c) for c in chips)
        for i, sensor in enumerate(ids):
            if not np.all(np.isfinite(positions[i])):
                raise LayoutError("position is not finite", where=f"sensor {sensor}")
            if not np.all(np.isfinite(directions[i])):
                raise LayoutError("direction is not finite", where=f"sensor {sensor}")
        norms = np.linalg.norm(directions, axis=1)
        scale = max(1.0, float(np.max(np.abs(positions))) if n else 1.0)
        for i, sensor in enumerate(ids):
            if norms[i] <= 1e-12:
                raise LayoutError("direction is zero", where=f"sensor {sensor}")
        # Normalise, but leave vectors already of unit length untouched so that
        # reading back a written layout reproduces its directions bit for bit.
        needs = np.abs(norms - 1.0) > 4 * np.finfo(np.float64).eps
        directions = np.where(needs[:, None], directions / norms[:, None], directions)
        if self.length_unit not in LENGTH_UNITS:
            raise LayoutError(
                f"unknown length unit {self.length_unit!r} (expected one of "
                f"{', '.join(LENGTH_UNITS)})"
            )
        cube_edge = None if self.cube_edge is None else float(self.cube_edge)
        if cube_edge is not None:
            if not np.isfinite(cube_edge) or cube_edge <= 0:
                raise LayoutError(f"cube edge must be a positive number, got {self.cube_edge}")
            half = cube_edge / 2
            for i, sensor in enumerate(ids):
                if np.max(np.abs(positions[i])) > half * (1 + 1e-9) + 1e-12:
                    raise LayoutError(
                        f"position {positions[i].tolist()} lies outside the cube of edge "
                        f"{cube_edge:g}",
                        where=f"sensor {sensor}",
                    )
        _validate_chips(ids, chips, kinds, positions, directions, scale)
        n_acc = kinds.count("accelerometer")
        if n_acc < MIN_SENSORS:
            what = "sensors" if n_acc == n else f"accelerometers (and {n - n_acc} gyros)"
            raise LayoutError(
                f"{n_acc} {what} given; at least {MIN_SENSORS} are needed for the six unknowns"
            )
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "positions", _readonly(positions))
        object.__setattr__(self, "directions", _readonly(directions))
        object.__setattr__(self, "chips", chips)
        object.__setattr__(self, "kinds", kinds)
        object.__setattr__(self, "cube_edge", cube_edge)
        object.__setattr__(self, "source", dict(self.source))
        object.__setattr__(self, "reported", dict(self.reported))
        object.__setattr__(self, "name", str(self.name))
        object.__setattr__(self, "notes", str(self.notes))

    # -- basic facts ------------------------------------------------------
    @property
    def n_sensors(self) -> int:
        """Number of single-axis elements N (accelerometers and gyros)."""
        return len(self.ids)

    @property
    def has_gyros(self) -> bool:
        """True when some element is a gyro."""
        return "gyro" in self.kinds

    @property
    def accelerometer_indices(self) -> tuple[int, ...]:
        """Indices of the accelerometer elements, in layout order."""
        return tuple(i for i, k in enumerate(self.kinds) if k == "accelerometer")

    @property
    def gyro_indices(self) -> tuple[int, ...]:
        """Indices of the gyro elements, in layout order."""
        return tuple(i for i, k in enumerate(self.kinds) if k == "gyro")

    def accelerometers(self) -> Layout:
        """The layout of the accelerometers alone (`self` when there are no gyros).

        Everything about the gyro-free estimator (J, S, C, κ, GDOP, decoupling,
        the exact equations, the C header's coefficients) is a function of it.
        """
        if not self.has_gyros:
            return self
        keep = list(self.accelerometer_indices)
        return self.replace(
            ids=tuple(self.ids[i] for i in keep),
            chips=tuple(self.chips[i] for i in keep),
            kinds=(),
            positions=self.positions[keep],
            directions=self.directions[keep],
        )

    @property
    def half_edge(self) -> float | None:
        """Half the cube edge (the paper's ``L/2``), or ``None`` off a cube."""
        return None if self.cube_edge is None else self.cube_edge / 2

    @property
    def chip_ids(self) -> tuple[str, ...]:
        """Distinct chip ids in order of first appearance."""
        return tuple(dict.fromkeys(c for c in self.chips if c is not None))

    @property
    def is_triaxial(self) -> bool:
        """True when every accelerometer belongs to a chip of three accelerometer axes."""
        chips = [c for c, k in zip(self.chips, self.kinds) if k == "accelerometer"]
        if any(c is None for c in chips):
            return False
        return all(chips.count(c) == 3 for c in dict.fromkeys(chips))

    def chip_members(self, chip: str) -> tuple[int, ...]:
        """Indices of the elements of `chip`, in layout order."""
        return tuple(i for i, c in enumerate(self.chips) if c == chip)

    def index(self, sensor_id: str) -> int:
        """Index of the element with id `sensor_id`."""
        try:
            return self.ids.index(sensor_id)
        except ValueError:
            raise LayoutError(f"no sensor with id {sensor_id!r}", where=self.name) from None

    # -- derived layouts ----------------------------------------------------
    def replace(self, **changes: Any) -> Layout:
        """A copy with some fields changed, validated again."""
        return dataclasses.replace(self, **changes)

    def scaled_to(self, cube_edge: float, length_unit: str = "m") -> Layout:
        """The same layout on a cube of edge `cube_edge` (in `length_unit`).

        Positions are scaled by ``cube_edge / self.cube_edge``; directions are
        unchanged.
        """
        if self.cube_edge is None:
            raise LayoutError("layout does not live on a cube; cannot rescale", where=self.name)
        if not np.isfinite(cube_edge) or cube_edge <= 0:
            raise LayoutError(f"cube edge must be positive, got {cube_edge}", where=self.name)
        factor = cube_edge / self.cube_edge
        # What a source reports is about the layout at its own scale (the paper's
        # kappa and GDOP are at L/2 = 1), so it does not travel to the new size.
        note = f"rescaled from cube edge {self.cube_edge:g} {self.length_unit} to {cube_edge:g} {length_unit}"
        return self.replace(
            positions=self.positions * factor,
            cube_edge=cube_edge,
            length_unit=length_unit,
            reported={},
            notes=f"{self.notes}\n{note}".strip(),
        )

    def in_metres(self) -> np.ndarray:
        """Positions in metres (requires a physical length unit)."""
        factor = LENGTH_UNITS[self.length_unit]
        if factor is None:
            raise LayoutError(
                "layout is normalised (L/2 = 1); give the cube edge in metres", where=self.name
            )
        return self.positions * factor

    # -- identity -----------------------------------------------------------
    def geometry_equal(self, other: Layout) -> bool:
        """True when ids, chips, kinds, positions and directions match exactly."""
        return (
            self.ids == other.ids
            and self.chips == other.chips
            and self.kinds == other.kinds
            and np.array_equal(self.positions, other.positions)
            and np.array_equal(self.directions, other.directions)
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Layout):
            return NotImplemented
        return (
            self.geometry_equal(other)
            and self.name == other.name
            and self.length_unit == other.length_unit
            and self.cube_edge == other.cube_edge
            and dict(self.source) == dict(other.source)
            and dict(self.reported) == dict(other.reported)
            and self.notes == other.notes
        )

    __hash__ = None  # type: ignore[assignment]

    def content_hash(self) -> str:
        """SHA-256 (hex) of the geometry: ids, chips, kinds, positions, directions, unit, edge.

        Floats are hashed by their exact ``repr``, so two layouts share a hash
        exactly when their geometry is identical.  Kinds enter only when there
        is a gyro, so a layout of accelerometers keeps the hash it had before
        elements had kinds (calibration files name their layout by it).
        """
        payload = {
            "ids": list(self.ids),
            "chips": list(self.chips),
            "positions": [[repr(float(v)) for v in row] for row in self.positions],
            "directions": [[repr(float(v)) for v in row] for row in self.directions],
            "length_unit": self.length_unit,
            "cube_edge": None if self.cube_edge is None else repr(self.cube_edge),
        }
        if self.has_gyros:
            payload["kinds"] = list(self.kinds)
        blob = json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()
        return hashlib.sha256(blob).hexdigest()

    # Display (gfopt/_display.py): an HTML table and picture, and plain text saying the same.
    __repr__ = _display.text_repr
    _repr_html_ = _display.html_repr

    @classmethod
    def from_chips(
        cls,
        chip_positions: Sequence[Sequence[float]],
        chip_axes: Sequence[Sequence[Sequence[float]]],
        **kwargs: Any,
    ) -> Layout:
        """Build a layout of triaxial chips.

        Args:
            chip_positions: ``(M, 3)`` chip centres.
            chip_axes: ``(M, 3, 3)``; ``chip_axes[i][j]`` is axis ``j`` of chip
                ``i`` (a right-handed orthonormal triad per chip).
            kwargs: other :class:`Layout` fields.

        Element ids are ``a{i}{j}`` (1-based) and chip ids ``c{i}``.
        """
        centres = np.asarray(chip_positions, dtype=np.float64)
        axes = np.asarray(chip_axes, dtype=np.float64)
        if centres.ndim != 2 or centres.shape[1] != 3 or axes.shape != (len(centres), 3, 3):
            raise LayoutError(
                f"chip positions {centres.shape} and axes {axes.shape} do not match (M,3), (M,3,3)"
            )
        ids, chips, positions, directions = [], [], [], []
        for i, (centre, triad) in enumerate(zip(centres, axes), start=1):
            for j, axis in enumerate(triad, start=1):
                ids.append(f"a{i}{j}")
                chips.append(f"c{i}")
                positions.append(centre)
                directions.append(axis)
        return cls(
            ids=tuple(ids),
            chips=tuple(chips),
            positions=np.array(positions),
            directions=np.array(directions),
            **kwargs,
        )


def _validate_ids(ids: tuple[str, ...]) -> None:
    seen: set[str] = set()
    for sensor in ids:
        if not _ID_PATTERN.match(sensor):
            raise LayoutError(
                "id must be a letter or underscore followed by letters, digits or underscores",
                where=f"sensor {sensor!r}",
            )
        if sensor in RESERVED_NAMES:
            raise LayoutError("id is reserved for an equation symbol", where=f"sensor {sensor}")
        if sensor in seen:
            raise LayoutError("duplicate id", where=f"sensor {sensor}")
        seen.add(sensor)


def _validate_chips(
    ids: tuple[str, ...],
    chips: tuple[str | None, ...],
    kinds: tuple[str, ...],
    positions: np.ndarray,
    directions: np.ndarray,
    scale: float,
) -> None:
    """Each chip's elements co-located; its axes of each kind orthogonal, right-handed when three."""
    members: dict[str, list[int]] = {}
    for i, chip in enumerate(chips):
        if chip is not None:
            members.setdefault(chip, []).append(i)
    for chip, all_idx in members.items():
        first = all_idx[0]
        for i in all_idx[1:]:
            if np.max(np.abs(positions[i] - positions[first])) > POSITION_RTOL * scale:
                raise LayoutError(
                    f"axes are not co-located ({ids[i]} is at {positions[i].tolist()}, "
                    f"{ids[first]} at {positions[first].tolist()})",
                    where=f"chip {chip}",
                )
        for kind in ELEMENT_KINDS:
            idx = [i for i in all_idx if kinds[i] == kind]
            if idx:
                _validate_triad(ids, idx, directions, chip, kind)


def _validate_triad(
    ids: tuple[str, ...], idx: list[int], directions: np.ndarray, chip: str, kind: str
) -> None:
    """The axes of one kind on one chip: at most three, orthogonal, right-handed when three."""
    noun = "axes" if kind == "accelerometer" else "gyro axes"
    if len(idx) > 3:
        raise LayoutError(f"has {len(idx)} {noun}; a chip has at most three", where=f"chip {chip}")
    for a in range(len(idx)):
        for b in range(a + 1, len(idx)):
            dot = float(directions[idx[a]] @ directions[idx[b]])
            if abs(dot) > ORTHOGONALITY_TOL:
                raise LayoutError(
                    f"axes {ids[idx[a]]} and {ids[idx[b]]} are not orthogonal (cosine {dot:.3g})",
                    where=f"chip {chip}",
                )
    if len(idx) == 3:
        det = float(np.linalg.det(directions[idx]))
        if det < 0:
            raise LayoutError(
                f"axes {', '.join(ids[i] for i in idx)} are left-handed", where=f"chip {chip}"
            )


# -- JAX pytree registration ----------------------------------------------------
# The arrays are leaves; everything else is static.  Unflattening skips
# validation because the leaves may be tracers inside jit/grad/vmap.
def _flatten(layout: Layout):
    aux = (
        layout.ids,
        layout.chips,
        layout.name,
        layout.length_unit,
        layout.cube_edge,
        json.dumps(dict(layout.source), sort_keys=True),
        json.dumps(dict(layout.reported), sort_keys=True),
        layout.notes,
        layout.kinds,
    )
    return (layout.positions, layout.directions), aux


def _unflatten(aux, leaves) -> Layout:
    layout = object.__new__(Layout)
    ids, chips, name, unit, edge, source, reported, notes, kinds = aux
    for field, value in (
        ("ids", ids),
        ("positions", leaves[0]),
        ("directions", leaves[1]),
        ("chips", chips),
        ("name", name),
        ("length_unit", unit),
        ("cube_edge", edge),
        ("source", json.loads(source)),
        ("reported", json.loads(reported)),
        ("notes", notes),
        ("kinds", kinds),
    ):
        object.__setattr__(layout, field, value)
    return layout


def _register_pytree(tree_util) -> None:
    """Register Layout with ``jax.tree_util``; :mod:`gfopt._jax` calls this when JAX is imported."""
    tree_util.register_pytree_node(Layout, _flatten, _unflatten)
