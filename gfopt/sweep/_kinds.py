"""The task kinds of a sweep: their parameters, their result columns, and how one task runs.

A kind is a small typed record: the parameters a spec's grid may vary (with the
type and default of each, the same as the matching ``gfopt`` command's
option), the result columns a finished task fills in, and the function that
computes them.  The functions run on the workers, one task at a time; they call
the library exactly as ``gfopt search``, ``gfopt simulate`` and ``gfopt show``
do, so a row equals the serial command with the same arguments.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

__all__ = ["KINDS", "Column", "Parameter", "TaskKind"]

#: Marks a parameter that every task must be given.
REQUIRED = object()


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One parameter of a task kind.

    Attributes:
        name: the name in the spec's ``[grid]`` (the command's option, with ``_`` for ``-``).
        type: ``int``, ``float``, ``str`` or ``bool``.
        default: the value a task gets when the grid does not name it
            (``None``: unset, as when the command's option is left out);
            :data:`REQUIRED` for none.
        choices: the allowed values, when there is a fixed set; a callable
            returning them is evaluated when a spec is checked.
        layout: the value names a layout (a catalogue name or a layout file),
            which is read where the spec is read and shipped with the task.
        path: the value names a file that the task reads (relative to the spec).
    """

    name: str
    type: type
    default: Any = None
    choices: tuple | Callable[[], tuple] | None = None
    layout: bool = False
    path: bool = False

    def allowed(self) -> tuple | None:
        return self.choices() if callable(self.choices) else self.choices


@dataclasses.dataclass(frozen=True)
class Column:
    """One result column: its name and type (``int``, ``float``, ``str``, ``bool``)."""

    name: str
    type: type


@dataclasses.dataclass(frozen=True)
class TaskKind:
    """A kind of task: what a spec may vary and what one task returns.

    Attributes:
        name: ``search``, ``simulate`` or ``table``.
        parameters: every parameter, in row order.
        results: the result columns, in row order.
        run: ``run(inputs) -> {column: value}``; `inputs` maps every parameter
            to its value, with layouts already read (:class:`gfopt.Layout`).
        check: ``check(grid)`` raises :class:`gfopt.errors.GfoptError` for a
            grid no task of it could run (e.g. ``sensors`` and ``chips`` both missing).
    """

    name: str
    parameters: tuple[Parameter, ...]
    results: tuple[Column, ...]
    run: Callable[[dict[str, Any]], dict[str, Any]]
    check: Callable[[dict[str, list]], None] = lambda grid: None

    def parameter(self, name: str) -> Parameter | None:
        return next((p for p in self.parameters if p.name == name), None)


def _columns(**types: type) -> tuple[Column, ...]:
    return tuple(Column(name, t) for name, t in types.items())


# -- search -------------------------------------------------------------------------
def _mounts() -> tuple:
    from gfopt.search import MOUNTS

    return tuple(MOUNTS)


def _objectives() -> tuple:
    from gfopt.search import OBJECTIVES

    return tuple(OBJECTIVES)


def _decouple_modes() -> tuple:
    from gfopt.search import DECOUPLE_MODES

    return tuple(DECOUPLE_MODES)


def _check_search(grid: dict[str, list]) -> None:
    from gfopt.errors import GfoptError

    if "sensors" not in grid and "chips" not in grid:
        raise GfoptError("a search grid needs 'sensors' or 'chips' (with triaxial = [true])",
                         where="grid")
    if "sensors" in grid and "chips" in grid:
        raise GfoptError("'sensors' and 'chips' exclude each other", where="grid")
    if "chips" in grid and grid.get("triaxial") != [True]:
        raise GfoptError("'chips' needs triaxial = [true] (only triaxial chips are supported)",
                         where="grid.chips")
    if "sensors" in grid and True in grid.get("triaxial", []):
        raise GfoptError("triaxial = true needs 'chips', not 'sensors'", where="grid.triaxial")


def _run_search(p: dict[str, Any]) -> dict[str, Any]:
    """``gfopt search`` with the same options (no file output), as one row."""
    from gfopt.errors import GfoptError
    from gfopt.interchange import layout_to_json
    from gfopt.search import SearchProblem, search

    if p["starts"] < 1:
        raise GfoptError(f"must be at least 1, got {p['starts']}", where="starts")
    if not (math.isfinite(p["time_limit"]) and p["time_limit"] > 0):
        raise GfoptError(f"must be a positive number of seconds, got {p['time_limit']}",
                         where="time_limit")
    if p["seed"] < 0:
        raise GfoptError(f"must be a non-negative integer, got {p['seed']}", where="seed")
    chips = p["chips"]
    problem = SearchProblem(
        n_units=chips if chips is not None else p["sensors"],
        triaxial=p["triaxial"],
        mount=p["mount"],
        aligned=p["aligned"],
        objective=p["objective"],
        weight=p["weight"],
        decouple=p["decouple"],
    )
    result = search(problem, starts=p["starts"], seed=p["seed"], time_limit=p["time_limit"])
    m, exact = result.metrics, result.check.describe()
    return {
        "kappa": m.kappa,
        "gdop": m.gdop,
        "gdop_angular": m.gdop_angular,
        "gdop_linear": m.gdop_linear,
        "bound": result.bounds.best,
        "gap": result.gap,
        "feasible": result.feasible,
        "violation": result.violation,
        "coupling": m.coupling_label,
        "exact_check": exact,
        "starts_run": result.starts,
        "method": result.method,
        "time_limited": result.time_limited,
        "layout_json": layout_to_json(result.layout),
    }


SEARCH = TaskKind(
    name="search",
    parameters=(
        Parameter("sensors", int),
        Parameter("chips", int),
        Parameter("triaxial", bool, False),
        Parameter("mount", str, "surface", _mounts),
        Parameter("aligned", bool, False),
        Parameter("objective", str, "gdop", _objectives),
        Parameter("weight", float, 0.25),
        Parameter("decouple", str, "full", _decouple_modes),
        Parameter("starts", int, 256),
        Parameter("seed", int, 0),
        Parameter("time_limit", float, 30.0),
    ),
    results=_columns(
        kappa=float, gdop=float, gdop_angular=float, gdop_linear=float, bound=float, gap=float,
        feasible=bool, violation=float, coupling=str, exact_check=str, starts_run=int,
        method=str, time_limited=bool, layout_json=str,
    ),
    run=_run_search,
    check=_check_search,
)


# -- simulate -----------------------------------------------------------------------
def _scenarios() -> tuple:
    from gfopt.simulate import SCENARIOS

    return tuple(SCENARIOS)


def _estimators() -> tuple:
    from gfopt.simulate import ESTIMATORS

    return tuple(ESTIMATORS)


_ERROR_KEYS = tuple(f"{q}_{a}" for q in ("wdot", "w", "p") for a in "xyz")


def _run_simulate(p: dict[str, Any]) -> dict[str, Any]:
    """``gfopt simulate`` with the same options (no file output), as one row."""
    import numpy as np

    from gfopt.errors import GfoptError
    from gfopt.simulate import SensorModel, error_summary, estimate, layout_in_metres, simulate

    for name in ("odr",):
        if not p[name] > 0:
            raise GfoptError(f"must be positive, got {p[name]}", where=name)
    for name in ("bias_mg", "scale_ppm", "misalign_mrad", "mount_mm", "mount_mrad"):
        if not p[name] >= 0:
            raise GfoptError(f"must be zero or positive, got {p[name]}", where=name)
    if p["ideal"]:
        model = SensorModel.ideal()
    else:
        model = SensorModel.adxl345(
            noise=p["noise"],
            quantise=p["quantise"],
            saturate=p["quantise"],
            odr_hz=p["odr"],
            bias_std=p["bias_mg"] * 1e-3 * 9.80665,
            scale_factor_std=p["scale_ppm"] * 1e-6,
            misalignment_std_rad=p["misalign_mrad"] * 1e-3,
            mount_position_std_m=p["mount_mm"] * 1e-3,
            mount_angle_std_rad=p["mount_mrad"] * 1e-3,
        )
    options: dict[str, Any] = {}
    if p["scenario"] == "csv":
        if p["trajectory"] is None:
            raise GfoptError("scenario csv needs a trajectory file", where="trajectory")
        options["path"] = p["trajectory"]
    elif p["trajectory"] is not None:
        raise GfoptError("only scenario csv reads a trajectory file", where="trajectory")
    for name, key in (("tilt_deg", "tilt_deg"), ("table_rate_dps", "rate_dps")):
        if p[name] is not None:
            if p["scenario"] != "rotating-table":
                raise GfoptError("applies to scenario rotating-table only", where=name)
            options[key] = p[name]
    nominal = layout_in_metres(p["layout"], p["edge"])
    run = simulate(nominal, scenario=p["scenario"], duration=p["duration"], rate_hz=p["rate"],
                   seed=p["seed"], sensor_model=model, **options)
    est = estimate(nominal, run.readings, p["rate"], estimator=p["estimator"])
    summary = error_summary(run, est)
    row: dict[str, Any] = {"estimator_used": est.estimator, "samples": int(len(run.t))}
    for key in _ERROR_KEYS:
        row[f"{key}_rms"] = summary[key]["rms"]
        row[f"{key}_max"] = summary[key]["max"]
    w = np.asarray(est.w)
    row["diverged"] = bool(np.any(~np.all(np.isfinite(w), axis=1) | (np.max(np.abs(w), axis=1) > 1e6)))
    return row


SIMULATE = TaskKind(
    name="simulate",
    parameters=(
        Parameter("layout", str, REQUIRED, layout=True),
        Parameter("scenario", str, "rotating-table", _scenarios),
        Parameter("duration", float, 30.0),
        Parameter("seed", int, 0),
        Parameter("ideal", bool, False),
        Parameter("estimator", str, "auto", _estimators),
        Parameter("rate", float, 100.0),
        Parameter("edge", float),
        Parameter("trajectory", str, path=True),
        Parameter("tilt_deg", float),
        Parameter("table_rate_dps", float),
        Parameter("noise", bool, True),
        Parameter("quantise", bool, True),
        Parameter("odr", float, 100.0),
        Parameter("bias_mg", float, 0.0),
        Parameter("scale_ppm", float, 0.0),
        Parameter("misalign_mrad", float, 0.0),
        Parameter("mount_mm", float, 0.0),
        Parameter("mount_mrad", float, 0.0),
    ),
    results=(
        Column("estimator_used", str),
        Column("samples", int),
        *(Column(f"{key}_{stat}", float) for key in _ERROR_KEYS for stat in ("rms", "max")),
        Column("diverged", bool),
    ),
    run=_run_simulate,
)


# -- table --------------------------------------------------------------------------
def _run_table(p: dict[str, Any]) -> dict[str, Any]:
    """The numbers of ``gfopt show LAYOUT --json`` (:func:`gfopt.export.tables.layout_record`)."""
    from gfopt.export.tables import layout_record

    r = layout_record(p["layout"])
    return {
        "name": r["name"],
        "n_sensors": r["n_sensors"],
        "n_chips": r["n_chips"],
        "kappa": r["kappa"],
        "gdop": r["gdop"],
        "gdop_angular": r["gdop_angular"],
        "gdop_linear": r["gdop_linear"],
        "gdop_bound": r["gdop_bound"],
        "gdop_gap": r["gdop_gap"],
        "decoupled_angular": r["decoupled"]["angular"],
        "decoupled_linear": r["decoupled"]["linear"],
        "decoupling_check": r["decoupling_check"],
        "coupling": r["coupling"],
        "coupling_residual_angular": r["coupling_residual"]["angular"],
        "coupling_residual_linear": r["coupling_residual"]["linear"],
        "hash": r["hash"],
    }


TABLE = TaskKind(
    name="table",
    parameters=(Parameter("layout", str, REQUIRED, layout=True),),
    results=_columns(
        name=str, n_sensors=int, n_chips=int, kappa=float, gdop=float, gdop_angular=float,
        gdop_linear=float, gdop_bound=float, gdop_gap=float, decoupled_angular=bool,
        decoupled_linear=bool, decoupling_check=str, coupling=str,
        coupling_residual_angular=float, coupling_residual_linear=float, hash=str,
    ),
    run=_run_table,
)

#: Every task kind, by name.
KINDS: dict[str, TaskKind] = {k.name: k for k in (SEARCH, SIMULATE, TABLE)}
