"""`gfopt simulate`: simulate a layout through a scenario, estimate, write the run as CSV."""

import contextlib
import inspect
import json
from pathlib import Path
from typing import Annotated

import typer

from gfopt.cli._app import app
from gfopt.errors import GfoptError
from gfopt.simulate._options import ESTIMATORS, RECORDING_SCENARIOS, SCENARIO_NAMES


@app.command()
def simulate(
    layout: Annotated[str, typer.Argument(help="Catalogue name or layout file (.json/.csv).")],
    scenario: Annotated[
        str,
        typer.Option(
            "--scenario", help=f"One of: {', '.join(SCENARIO_NAMES + RECORDING_SCENARIOS)}."
        ),
    ] = "rotating-table",
    duration: Annotated[
        float | None,
        typer.Option(
            "--duration",
            help="Seconds (> 0; default 30, calibration: its schedule, handheld: 600).",
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of every random term.")] = 0,
    unit_seed: Annotated[
        int | None,
        typer.Option(
            "--unit-seed", help="Seed of the unit's constant errors alone (--seed: noise)."
        ),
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
        float | None,
        typer.Option("--rate", help="Sampling rate, Hz (default 100 as the paper; handheld 62.5)."),
    ] = None,
    edge: Annotated[
        float | None,
        typer.Option("--edge", help="Cube edge in metres (default 0.05 for normalised layouts)."),
    ] = None,
    output: Annotated[
        Path | None,
        typer.Option(
            "-o",
            "--output",
            help="Write the run here (CSV, or .mat for MATLAB; handheld: a recording, .csv or .h5).",
        ),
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
    sensor: Annotated[
        str,
        typer.Option(
            "--sensor", help="Accelerometer model: adxl345 or mimu4444 (16-bit, 2048 LSB/g)."
        ),
    ] = "adxl345",
    truth: Annotated[
        Path | None,
        typer.Option("--truth", help="handheld: write the truth behind the recording (JSON)."),
    ] = None,
    drift: Annotated[
        float | None,
        typer.Option("--drift", help="handheld: bias drift level (1 realistic, 0 none)."),
    ] = None,
    gravity: Annotated[
        float | None,
        typer.Option("--gravity", help="handheld: local gravity, m/s^2 (default drawn)."),
    ] = None,
    poses: Annotated[
        int | None, typer.Option("--poses", help="handheld: static poses (default 20).")
    ] = None,
) -> None:
    """Simulate LAYOUT through a scenario with the ADXL345 model and estimate its motion.

    Prints the RMS and maximum error of each estimated quantity.  The handheld
    scenario instead writes a recording of a board with gyros (-o REC.csv or
    .h5) made the way a real board is calibrated by hand, and prints what it holds.
    """
    if scenario in RECORDING_SCENARIOS:
        with _named_as_flags():
            _handheld(
                layout,
                duration=duration,
                seed=seed,
                unit_seed=unit_seed,
                calibration=calibration,
                as_json=as_json,
                rate=rate,
                edge=edge,
                output=output,
                truth=truth,
                drift=drift,
                gravity=gravity,
                poses=poses,
                refused={
                    "--sensor": None if sensor == "adxl345" else sensor,
                    "--plot": plot,
                    "--trajectory": trajectory,
                    "--tilt-deg": tilt_deg,
                    "--table-rate-dps": table_rate_dps,
                },
            )
        return
    handheld_only = {"--truth": truth, "--drift": drift, "--gravity": gravity, "--poses": poses}
    for flag, value in handheld_only.items():
        if value is not None:
            raise GfoptError("applies to --scenario handheld only", where=flag)
    rate = 100.0 if rate is None else rate
    from gfopt.catalogue import resolve
    from gfopt.simulate import (
        SensorModel,
        error_summary,
        estimate,
        layout_in_metres,
        scenario_options,
    )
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
            mount_mrad=mount_mrad, sensor=sensor,
        )  # fmt: skip
        options = scenario_options(
            scenario, trajectory=trajectory, tilt_deg=tilt_deg, table_rate_dps=table_rate_dps
        )
        nominal = layout_in_metres(resolve(layout), edge)
        cal = None
        if calibration not in ("none", "exact"):
            from gfopt.calibrate import read_calibration

            cal = read_calibration(calibration, nominal)
            cal.check_usable()  # a calibration marked failed is never used
        run = run_simulation(
            nominal, scenario, duration, rate, seed, sensor_model=model, unit_seed=unit_seed,
            **options,
        )  # fmt: skip
        if calibration == "exact":
            from gfopt.calibrate import Calibration

            cal = Calibration.exact(run)
        # The augmented filter weights by the ADXL345's noise unless another chip is simulated.
        noise_std = None if sensor == "adxl345" else run.noise_std
        est = estimate(
            nominal, run.readings, rate, estimator=estimator, calibration=cal, noise_std=noise_std
        )
    if plot is not None:
        plot_run(run, est, plot)
    if output is not None and scenario == "calibration":
        from gfopt.calibrate import write_recording

        write_recording(run, output)  # the columns a board and a rate table give
    elif output is not None and output.suffix.lower() == ".mat":
        from gfopt.export.matlab import write_run_mat

        write_run_mat(run, est, output)  # MATLAB: the same columns as the CSV, as variables
    elif output is not None:
        write_run_csv(run, est, output)
    summary = error_summary(run, est)
    if as_json:
        print(json.dumps(summary_record(run, est, summary, calibration), indent=2))
    else:
        print(format_summary(run, est, summary))


def _handheld(
    layout,
    *,
    duration,
    seed,
    unit_seed,
    calibration,
    as_json,
    rate,
    edge,
    output,
    truth,
    drift,
    gravity,
    poses,
    refused,
) -> None:
    """`gfopt simulate --scenario handheld`: write a recording (and its truth), print a summary."""
    from gfopt._atomic import check_writable
    from gfopt.catalogue import resolve
    from gfopt.simulate import HandheldMotion, layout_in_metres, simulate_handheld
    from gfopt.simulate._handheld import handheld_summary, write_truth_json

    for flag, value in refused.items():
        if value is not None:
            raise GfoptError("does not apply to --scenario handheld", where=flag)
    if calibration != "none":
        raise GfoptError(
            "the handheld scenario simulates an uncalibrated board; estimate from its "
            "recording with gfopt estimate --calibration",
            where="--calibration",
        )
    for path in (output, truth):
        if path is not None:
            check_writable(path)
    nominal = layout_in_metres(resolve(layout), edge)
    motion = HandheldMotion() if poses is None else HandheldMotion(poses=poses)
    run = simulate_handheld(
        nominal,
        seed=seed,
        unit_seed=unit_seed,
        duration=600.0 if duration is None else duration,
        rate_hz=62.5 if rate is None else rate,
        drift=1.0 if drift is None else drift,
        gravity=gravity,
        motion=motion,
    )
    if output is not None:
        from gfopt.recording import write_recording

        write_recording(run.recording, output)
    if truth is not None:
        write_truth_json(run.truth, truth)
    summary = handheld_summary(run)
    if as_json:
        print(json.dumps(summary, indent=2))
    else:
        print(
            f"{nominal.name}: handheld, {summary['duration_s']:g} s at {summary['rate_hz']:g} Hz, "
            f"{summary['samples']} samples, {summary['elements']} elements "
            f"({summary['gyros']} gyros), seed {seed}, unit seed {summary['unit_seed']}\n"
            f"{summary['poses']} static poses, "
            f"dynamic phase from {summary['dynamic_start_s']:.1f} s, "
            f"max |w| {summary['max_rate_dps']:.0f} deg/s\n"
            f"clipped samples: {summary['clipped_samples']} (any element), "
            f"{summary['clipped_gyro_samples']} with a gyro clipped\n"
            f"gravity {summary['gravity']:.5f} m/s^2, drift level {summary['drift_level']:g} "
            f"(largest accelerometer drift {summary['max_accel_drift_mg']:.2f} mg, "
            f"gyro {summary['max_gyro_drift_dps']:.3f} deg/s over the recording)"
        )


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
