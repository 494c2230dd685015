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
        name: ``search``, ``simulate``, ``table`` or ``calibrate``.
        parameters: every parameter, in row order.
        results: the result columns, in row order.
        run: ``run(inputs) -> {column: value}``; `inputs` maps every parameter
            to its value, with layouts already read (:class:`gfopt.Layout`).
        check: ``check(grid)`` raises :class:`gfopt.errors.GfoptError` for a
            grid no task of it could run (e.g. ``sensors`` and ``chips`` both missing).
        validate: ``validate(inputs)`` raises :class:`gfopt.errors.GfoptError`
            for one task whose options the serial command would refuse (the
            same checks, none of the work), before any cluster starts.
        shape: ``shape(params)``: tasks of equal shape share compiled code (a
            search's problem size and options); the engine keeps each shape on
            as few workers as it can, so that each worker compiles (or loads)
            few.  ``None``: no such sharing.
    """

    name: str
    parameters: tuple[Parameter, ...]
    results: tuple[Column, ...]
    run: Callable[[dict[str, Any]], dict[str, Any]]
    check: Callable[[dict[str, list]], None] = lambda grid: None
    validate: Callable[[dict[str, Any]], None] = lambda inputs: None
    shape: Callable[[dict[str, Any]], tuple] | None = None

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
        raise GfoptError(
            "a search grid needs 'sensors' or 'chips' (with triaxial = [true])", where="grid"
        )
    if "sensors" in grid and "chips" in grid:
        raise GfoptError("'sensors' and 'chips' exclude each other", where="grid")
    if "chips" in grid and grid.get("triaxial") != [True]:
        raise GfoptError(
            "'chips' needs triaxial = [true] (only triaxial chips are supported)",
            where="grid.chips",
        )
    if "sensors" in grid and True in grid.get("triaxial", []):
        raise GfoptError("triaxial = true needs 'chips', not 'sensors'", where="grid.triaxial")


def _search_problem(p: dict[str, Any]):
    """The checked problem of one search task (``gfopt search``'s checks)."""
    from gfopt.search import SearchProblem, check_budget

    check_budget(p["starts"], p["seed"], p["time_limit"])
    chips = p["chips"]
    return SearchProblem(
        n_units=chips if chips is not None else p["sensors"],
        triaxial=p["triaxial"],
        mount=p["mount"],
        aligned=p["aligned"],
        objective=p["objective"],
        weight=p["weight"],
        decouple=p["decouple"],
    )


def _run_search(p: dict[str, Any]) -> dict[str, Any]:
    """``gfopt search`` with the same options (no file output), as one row."""
    from gfopt.interchange import layout_to_json
    from gfopt.search import search

    problem = _search_problem(p)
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
        kappa=float,
        gdop=float,
        gdop_angular=float,
        gdop_linear=float,
        bound=float,
        gap=float,
        feasible=bool,
        violation=float,
        coupling=str,
        exact_check=str,
        starts_run=int,
        method=str,
        time_limited=bool,
        layout_json=str,
    ),
    run=_run_search,
    check=_check_search,
    validate=_search_problem,
    shape=lambda p: (
        p["sensors"],
        p["chips"],
        p["triaxial"],
        p["mount"],
        p["aligned"],
        p["objective"],
        p["decouple"],
    ),
)


# -- simulate -----------------------------------------------------------------------
def _scenarios() -> tuple:
    from gfopt.simulate import SCENARIO_NAMES

    return tuple(SCENARIO_NAMES)


def _estimators() -> tuple:
    from gfopt.simulate import ESTIMATORS

    return tuple(ESTIMATORS)


def _simulate_setup(p: dict[str, Any]):
    """``(model, options, nominal)`` of one simulate task, checked as ``gfopt simulate`` does."""
    from gfopt.simulate import SensorModel, layout_in_metres, scenario_options
    from gfopt.simulate._options import check_estimator, check_positive
    from gfopt.simulate._run import sample_times

    check_positive(p["rate"], "rate")
    if p["duration"] is not None:
        sample_times(p["duration"], p["rate"])  # > 0 and at least two samples
    if p["edge"] is not None:
        check_positive(p["edge"], "edge")
    check_estimator(p["estimator"])
    model = SensorModel.from_options(
        ideal=p["ideal"], noise=p["noise"], quantise=p["quantise"], odr=p["odr"],
        bias_mg=p["bias_mg"], scale_ppm=p["scale_ppm"], misalign_mrad=p["misalign_mrad"],
        mount_mm=p["mount_mm"], mount_mrad=p["mount_mrad"],
    )  # fmt: skip
    options = scenario_options(
        p["scenario"],
        trajectory=p["trajectory"],
        tilt_deg=p["tilt_deg"],
        table_rate_dps=p["table_rate_dps"],
    )
    return model, options, layout_in_metres(p["layout"], p["edge"])


def _run_simulate(p: dict[str, Any]) -> dict[str, Any]:
    """``gfopt simulate`` with the same options (no file output), as one row."""
    from gfopt.simulate import error_summary, estimate, simulate
    from gfopt.simulate._output import summary_record

    model, options, nominal = _simulate_setup(p)
    run = simulate(
        nominal,
        p["scenario"],
        p["duration"],
        p["rate"],
        p["seed"],
        sensor_model=model,
        unit_seed=p["unit_seed"],
        **options,
    )
    est = estimate(nominal, run.readings, p["rate"], estimator=p["estimator"])
    record = summary_record(run, est, error_summary(run, est))
    row: dict[str, Any] = {
        "estimator_used": record["estimator"],
        "samples": int(len(run.t)),
        "duration_s": record["duration_s"],
        "diverged": record["diverged"],
    }
    for stat in ("rms", "max"):
        for q in ("wdot", "w", "p"):
            for j, axis in enumerate("xyz"):
                row[f"{q}_{axis}_{stat}"] = record[stat][q][j]
    return row


SIMULATE = TaskKind(
    name="simulate",
    parameters=(
        Parameter("layout", str, REQUIRED, layout=True),
        Parameter("scenario", str, "rotating-table", _scenarios),
        Parameter("duration", float),
        Parameter("seed", int, 0),
        Parameter("unit_seed", int),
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
        *_columns(estimator_used=str, samples=int, duration_s=float),
        *(
            Column(f"{q}_{axis}_{stat}", float)
            for stat in ("rms", "max")
            for q in ("wdot", "w", "p")
            for axis in "xyz"
        ),
        *_columns(diverged=bool),
    ),
    run=_run_simulate,
    validate=_simulate_setup,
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
        name=str,
        n_sensors=int,
        n_chips=int,
        kappa=float,
        gdop=float,
        gdop_angular=float,
        gdop_linear=float,
        gdop_bound=float,
        gdop_gap=float,
        decoupled_angular=bool,
        decoupled_linear=bool,
        decoupling_check=str,
        coupling=str,
        coupling_residual_angular=float,
        coupling_residual_linear=float,
        hash=str,
    ),
    run=_run_table,
)


# -- calibrate ----------------------------------------------------------------------
def _check_calibrate(p: dict[str, Any]) -> None:
    from gfopt.simulate import layout_in_metres
    from gfopt.simulate._options import check_positive

    if p["edge"] is not None:
        check_positive(p["edge"], "edge")
    layout_in_metres(p["layout"], p["edge"])


def _run_calibrate(p: dict[str, Any]) -> dict[str, Any]:
    """``gfopt calibrate LAYOUT RECORDING``: the fit's figures, and the calibration file's content."""
    import json

    from gfopt.calibrate import calibrate, read_recording
    from gfopt.simulate import layout_in_metres

    nominal = layout_in_metres(p["layout"], p["edge"])
    fit = calibrate(nominal, read_recording(p["recording"], nominal))
    record = fit.to_dict()
    f = record["fit"]
    return {
        "converged": f["converged"],
        "steps": f["steps"],
        "chi2": f["chi2"],
        "dof": f["dof"],
        "reduced_chi2": f["reduced_chi2"],
        "residual_rms": f["residual_rms"],
        "static_poses": f["static_poses"],
        "spins": f["spins"],
        "undetermined": len(record["undetermined"]),
        "calibration_json": json.dumps(record),
    }


CALIBRATE = TaskKind(
    name="calibrate",
    parameters=(
        Parameter("layout", str, REQUIRED, layout=True),
        Parameter("recording", str, REQUIRED, path=True),
        Parameter("edge", float),
    ),
    results=_columns(
        converged=bool,
        steps=int,
        chi2=float,
        dof=int,
        reduced_chi2=float,
        residual_rms=float,
        static_poses=int,
        spins=int,
        undetermined=int,
        calibration_json=str,
    ),
    run=_run_calibrate,
    validate=_check_calibrate,
)

#: Every task kind, by name.
KINDS: dict[str, TaskKind] = {k.name: k for k in (SEARCH, SIMULATE, TABLE, CALIBRATE)}
