"""The choices and the checked options of a simulation, as a user gives them.

Names only, pure Python (no NumPy or JAX at import), so that the command line
can list the choices in its help without loading the simulator.  The same
checks serve the Python API and the command line: an error names the keyword
(``tilt_deg``); the command line shows it as its flag (``--tilt-deg``).
"""

from __future__ import annotations

import math
import numbers
from pathlib import Path
from typing import Literal, get_args

from gfopt.errors import GfoptError
from gfopt.simulate import _HOMES

__all__ = [
    *_HOMES[__name__],
    "check_estimator",
    "check_nonnegative",
    "check_positive",
    "check_scenario",
]

#: A motion scenario (see docs/simulate.md, "Scenarios").
Scenario = Literal["static", "rotating-table", "tumble", "csv", "calibration"]
#: The scenario names, in the order the documentation lists them.
SCENARIO_NAMES: tuple[str, ...] = get_args(Scenario)

#: Scenarios that give a recording of a board with gyros and its truth
#: (:func:`gfopt.simulate.simulate_handheld`) rather than a :class:`Run`.
RecordingScenario = Literal["handheld"]
#: Their names.
RECORDING_SCENARIOS: tuple[str, ...] = get_args(RecordingScenario)

#: An estimator; ``auto`` picks ``linear`` for a decoupled layout, else ``recursive``.
Estimator = Literal["auto", "linear", "recursive", "augmented"]
#: Estimator names accepted by :func:`gfopt.simulate.estimate`.
ESTIMATORS: tuple[str, ...] = get_args(Estimator)


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_positive(value, name: str) -> float:
    """`value` as a float, after refusing anything but a finite number > 0."""
    if not (_is_number(value) and math.isfinite(float(value)) and float(value) > 0):
        raise _error(f"must be positive, got {value}", name)
    return float(value)


def check_nonnegative(value, name: str) -> float:
    """`value` as a float, after refusing anything but a finite number >= 0."""
    if not (_is_number(value) and math.isfinite(float(value)) and float(value) >= 0):
        raise _error(f"must be zero or positive, got {value}", name)
    return float(value)


def _error(message: str, where: str) -> GfoptError:
    return GfoptError(message, where=where)


def check_scenario(scenario: str) -> str:
    """`scenario` after checking it is one of :data:`SCENARIO_NAMES`."""
    if scenario in RECORDING_SCENARIOS:
        raise _error(
            f"scenario {scenario!r} gives a recording with truth: use simulate_handheld", "scenario"
        )
    if scenario not in SCENARIO_NAMES:
        raise _error(
            f"unknown scenario {scenario!r} (known: {', '.join(SCENARIO_NAMES)})", "scenario"
        )
    return scenario


def check_estimator(estimator: str) -> str:
    """`estimator` after checking it is one of :data:`ESTIMATORS`."""
    if estimator not in ESTIMATORS:
        raise _error(
            f"unknown estimator {estimator!r} (known: {', '.join(ESTIMATORS)})", "estimator"
        )
    return estimator


def scenario_options(
    scenario: str,
    *,
    trajectory: str | Path | None = None,
    tilt_deg: float | None = None,
    table_rate_dps: float | None = None,
) -> dict:
    """The keyword options of `scenario` for :func:`gfopt.simulate.simulate`, checked.

    Args:
        scenario: one of :data:`SCENARIO_NAMES`.
        trajectory: the trajectory CSV; required by ``csv``, refused by the others.
        tilt_deg: ``rotating-table`` only: the table axis's tilt from the vertical.
        table_rate_dps: ``rotating-table`` only: the commanded table rate.

    Returns:
        ``{"path": ...}`` for ``csv``; ``tilt_deg`` and ``rate_dps`` for the
        rotating table where given; ``{}`` otherwise.

    Raises:
        GfoptError: an unknown scenario, a missing or misplaced trajectory, a
            table option for another scenario, a non-finite table option.
    """
    check_scenario(scenario)
    options: dict = {}
    if scenario == "csv":
        if trajectory is None:
            raise _error("scenario csv needs a trajectory file", "trajectory")
        options["path"] = trajectory
    elif trajectory is not None:
        raise _error("only scenario csv reads a trajectory file", "trajectory")
    for name, key, value in (
        ("tilt_deg", "tilt_deg", tilt_deg),
        ("table_rate_dps", "rate_dps", table_rate_dps),
    ):
        if value is None:
            continue
        if scenario != "rotating-table":
            raise _error("applies to scenario rotating-table only", name)
        if not (_is_number(value) and math.isfinite(float(value))):
            raise _error(f"must be a finite number, got {value}", name)
        options[key] = value
    return options
