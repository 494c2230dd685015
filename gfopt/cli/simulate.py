"""`gfopt simulate`: simulate a layout through a scenario, estimate, write the run as CSV."""

import contextlib
import inspect
import json
from pathlib import Path
from typing import Annotated

import typer

from gfopt.cli._app import app
from gfopt.errors import GfoptError
from gfopt.simulate._options import ESTIMATORS, SCENARIO_NAMES


@app.command()
def simulate(
    layout: Annotated[str, typer.Argument(help="Catalogue name or layout file (.json/.csv).")],
    scenario: Annotated[
        str, typer.Option("--scenario", help=f"One of: {', '.join(SCENARIO_NAMES)}.")
    ] = "rotating-table",
    duration: Annotated[
        float | None,
        typer.Option("--duration", help="Seconds (> 0; default 30, calibration: its schedule)."),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of every random term.")] = 0,
    unit_seed: Annotated[
        int | None,
        typer.Option("--unit-seed", help="Seed of the unit's constant errors alone (--seed: noise)."),
    ] = None,
    calibration: Annotated[
        str,
        typer.Option("--calibration", help="CAL.json, exact (the true unit) or none (nominal)."),
    ] = "none",
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the error summary as JSON (SI units).")
    ] = False,
    ideal: Annotated[bool, typer.Option("--ideal", help="Switch every sensor error off.")] = False,
    estimator: Annotated[
        str, typer.Option("--estimator", help=f"One of: {', '.join(ESTIMATORS)}.")
    ] = "auto",
    rate: Annotated[
        float, typer.Option("--rate", help="Sampling rate, Hz (the paper: 100).")
    ] = 100.0,
    edge: Annotated[
        float | None,
        typer.Option("--edge", help="Cube edge in metres (default 0.05 for normalised layouts)."),
    ] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Write the run here (CSV).")
    ] = None,
    plot: Annotated[
        Path | None, typer.Option("--plot", help="Write a figure of the run (.png/.pdf/.svg).")
    ] = None,
    trajectory: Annotated[
        Path | None,
        typer.Option("--trajectory", help="Trajectory CSV for --scenario csv (docs/simulate.md)."),
    ] = None,
    tilt_deg: Annotated[
        float | None, typer.Option("--tilt-deg", help="rotating-table: axis tilt, degrees.")
    ] = None,
    table_rate_dps: Annotated[
        float | None,
        typer.Option("--table-rate-dps", help="rotating-table: commanded rate, deg/s."),
    ] = None,
    noise: Annotated[bool, typer.Option("--noise/--no-noise", help="ADXL345 white noise.")] = True,
    quantise: Annotated[
        bool,
        typer.Option("--quantise/--no-quantise", help="3.9 mg/LSB counts and +/-16 g saturation."),
    ] = True,
    odr: Annotated[
        float, typer.Option("--odr", help="ADXL345 output data rate, Hz (noise bandwidth ODR/2).")
    ] = 100.0,
    bias_mg: Annotated[float, typer.Option("--bias-mg", help="Random bias std, mg.")] = 0.0,
    scale_ppm: Annotated[
        float, typer.Option("--scale-ppm", help="Random scale-factor std, ppm.")
    ] = 0.0,
    misalign_mrad: Annotated[
        float, typer.Option("--misalign-mrad", help="Axis misalignment std, mrad.")
    ] = 0.0,
    mount_mm: Annotated[
        float, typer.Option("--mount-mm", help="Chip position error std, mm.")
    ] = 0.0,
    mount_mrad: Annotated[
        float, typer.Option("--mount-mrad", help="Chip orientation error std, mrad.")
    ] = 0.0,
) -> None:
    """Simulate LAYOUT through a scenario with the ADXL345 model and estimate its motion.

    Prints the RMS and maximum error of each estimated quantity.
    """
    from gfopt.catalogue import resolve
    from gfopt.simulate import SensorModel, error_summary, estimate, layout_in_metres
    from gfopt.simulate import scenario_options
    from gfopt.simulate import simulate as run_simulation
    from gfopt.simulate._output import (
        check_plot_path,
        format_summary,
        plot_run,
        summary_record,
        write_run_csv,
    )

    with _named_as_flags():
        if plot is not None:
            check_plot_path(plot)  # before any work, so a bad name leaves no output behind
        model = SensorModel.from_options(
            ideal=ideal, noise=noise, quantise=quantise, odr=odr, bias_mg=bias_mg,
            scale_ppm=scale_ppm, misalign_mrad=misalign_mrad, mount_mm=mount_mm,
            mount_mrad=mount_mrad,
        )  # fmt: skip
        options = scenario_options(
            scenario, trajectory=trajectory, tilt_deg=tilt_deg, table_rate_dps=table_rate_dps
        )
        nominal = layout_in_metres(resolve(layout), edge)
        cal = None
        if calibration not in ("none", "exact"):
            from gfopt.calibrate import read_calibration

            cal = read_calibration(calibration, nominal)
        run = run_simulation(
            nominal, scenario, duration, rate, seed, sensor_model=model, unit_seed=unit_seed,
            **options,
        )  # fmt: skip
        if calibration == "exact":
            from gfopt.calibrate import Calibration

            cal = Calibration.exact(run)
        est = estimate(nominal, run.readings, rate, estimator=estimator, calibration=cal)
    if plot is not None:
        plot_run(run, est, plot)
    if output is not None and scenario == "calibration":
        from gfopt.calibrate import write_recording

        write_recording(run, output)  # the columns a board and a rate table give
    elif output is not None:
        write_run_csv(run, est, output)
    summary = error_summary(run, est)
    if as_json:
        print(json.dumps(summary_record(run, est, summary, calibration), indent=2))
    else:
        print(format_summary(run, est, summary))


@contextlib.contextmanager
def _named_as_flags():
    """Show an error about a library keyword (``tilt_deg``) as about its flag (``--tilt-deg``).

    Every option of the command has the name of the library keyword it feeds.
    """
    try:
        yield
    except GfoptError as exc:
        if exc.where in inspect.signature(simulate).parameters:
            raise GfoptError(exc.message, where="--" + exc.where.replace("_", "-")) from None
        raise
