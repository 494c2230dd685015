"""The search problem: what is searched for, validated once."""

from __future__ import annotations

import dataclasses
import math
from typing import Literal, get_args

from gfopt.errors import GfoptError

__all__ = [
    "DECOUPLE_MODES",
    "MIN_CHIPS",
    "MOUNT_NAMES",
    "OBJECTIVES",
    "Decouple",
    "Objective",
    "SearchProblem",
]

#: The mount sets of :data:`gfopt.search.MOUNTS`, named without building them (NumPy),
#: so that the command line lists them at start-up.
MountName = Literal["surface", "faces", "edges", "corners", "interior"]
MOUNT_NAMES: tuple[str, ...] = get_args(MountName)

#: What is minimised: GDOP, kappa, or ``GDOP + weight * kappa``.
Objective = Literal["gdop", "kappa", "weighted"]
OBJECTIVES: tuple[str, ...] = get_args(Objective)
#: Which parts must be free of w terms.
Decouple = Literal["full", "angular", "linear", "none"]
#: Which rows of the coupling matrix C = S K must vanish, per mode.
DECOUPLE_MODES: dict[str, tuple[int, int]] = dict(
    zip(get_args(Decouple), ((0, 6), (0, 3), (3, 6), (0, 0)), strict=True)
)
#: Two chips leave the rotation about the line through them unobservable
#: (the Schur complement of J^T J has rank 2), so three is the least.
MIN_CHIPS = 3


@dataclasses.dataclass(frozen=True)
class SearchProblem:
    """A layout-search problem at half-edge 1.

    Args:
        n_units: single-axis elements, or chips when `triaxial`.
        triaxial: search triaxial chips (three orthogonal axes at one point).
        mount: one of :data:`gfopt.search.MOUNTS`.
        aligned: directions restricted to the body axes; chip rotations to
            the 24 axis-aligned ones.
        objective: ``gdop``, ``kappa`` or ``weighted`` (``GDOP + weight * kappa``).
        weight: the weight of kappa in the ``weighted`` objective.
        decouple: ``full``, ``angular``, ``linear`` or ``none``.

    Raises:
        GfoptError: a problem that cannot be posed (too few elements, a mount
            set that cannot hold them, an unknown name).
    """

    n_units: int
    triaxial: bool = False
    mount: str = "surface"
    aligned: bool = False
    objective: Objective = "gdop"
    weight: float = 0.25
    decouple: Decouple = "full"

    def __post_init__(self) -> None:
        from gfopt.layout import MIN_SENSORS
        from gfopt.search._mounts import MOUNTS, POINT_CAPACITY

        if self.mount not in MOUNTS:
            raise GfoptError(
                f"unknown mount set {self.mount!r} (expected one of {', '.join(MOUNTS)})",
                where="--mount",
            )
        if self.objective not in OBJECTIVES:
            raise GfoptError(
                f"unknown objective {self.objective!r} (expected one of {', '.join(OBJECTIVES)})",
                where="--objective",
            )
        if self.decouple not in DECOUPLE_MODES:
            raise GfoptError(
                f"unknown mode {self.decouple!r} (expected one of {', '.join(DECOUPLE_MODES)})",
                where="--decouple",
            )
        if not (math.isfinite(self.weight) and self.weight >= 0):
            raise GfoptError(f"must be a non-negative number, got {self.weight}", where="--weight")
        m = MOUNTS[self.mount]
        if self.triaxial:
            if self.n_units < MIN_CHIPS:
                raise GfoptError(
                    f"{self.n_units} chips given; at least {MIN_CHIPS} triaxial chips are needed "
                    "(two chips cannot observe the rotation about the line through them)",
                    where="--chips",
                )
            if m.discrete and self.n_units > m.n_slots:
                raise GfoptError(
                    f"{self.n_units} chips do not fit on the {m.n_slots} {self.mount} of the cube "
                    "(each point holds one chip)",
                    where="--mount",
                )
        else:
            if self.n_units < MIN_SENSORS:
                raise GfoptError(
                    f"{self.n_units} sensors given; at least {MIN_SENSORS} are needed for the six "
                    "unknowns",
                    where="--sensors",
                )
            if self.n_units == MIN_SENSORS and self.decouple == "full":
                # J is square, so C = J^-1 K vanishes only if K = 0, i.e. every
                # K_i = 0, which forces r_i = 0 (docs/search.md): rank J <= 3.
                raise GfoptError(
                    "6 elements cannot be fully decoupled (J is square, so C = J^-1 K, and K = 0 "
                    "only with every element at the centre); use --decouple angular, linear or none",
                    where="--decouple",
                )
            if m.discrete and self.n_units > POINT_CAPACITY * m.n_slots:
                raise GfoptError(
                    f"{self.n_units} sensors do not fit on the {m.n_slots} {self.mount} of the cube "
                    f"(each point holds at most {POINT_CAPACITY} elements, one per axis)",
                    where="--mount",
                )

    @property
    def n_sensors(self) -> int:
        """Single-axis elements N (3 per chip)."""
        return 3 * self.n_units if self.triaxial else self.n_units

    @property
    def coupling_rows(self) -> tuple[int, int]:
        """``(start, stop)`` of the rows of C that must vanish."""
        return DECOUPLE_MODES[self.decouple]

    @property
    def discrete(self) -> bool:
        """True when the design space is finite (points and, for elements, axes)."""
        from gfopt.search._mounts import MOUNTS

        m = MOUNTS[self.mount]
        # Chip rotations change neither J^T J nor C, so chips on points are a
        # finite choice with or without --aligned.
        return m.discrete and (self.aligned or self.triaxial)

    def options(self) -> dict:
        """The problem as plain data (for a layout's ``source``)."""
        return dataclasses.asdict(self)
