"""``gfopt estimate``: run an estimator over a recording and write EST.csv."""

import json
from pathlib import Path
from typing import Annotated

import typer

from gfopt.cli._app import app

_ESTIMATORS = ("auto", "fusion", "filter")


@app.command()
def estimate(
    layout: Annotated[
        str, typer.Argument(help="Catalogue name or layout file (.json/.csv), in metres.")
    ],
    recording: Annotated[
        str, typer.Argument(help="Recording (MIMU log, gfopt CSV or HDF5; .xz fine).")
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Write the estimates here (CSV).")],
    calibration: Annotated[
        Path | None,
        typer.Option("--calibration", help="CAL.json of this unit (one marked failed is refused)."),
    ] = None,
    no_gyro: Annotated[
        bool, typer.Option("--no-gyro", help="Use no gyro reading at all (the gyro-free filter).")
    ] = False,
    estimator: Annotated[
        str,
        typer.Option(
            "--estimator",
            help=f"One of: {', '.join(_ESTIMATORS)} (auto: fusion with gyros, else filter).",
        ),
    ] = "auto",
    fmt: Annotated[
        str | None, typer.Option("--format", help="Force the recording format (mimu, csv, hdf5).")
    ] = None,
    q_jerk: Annotated[
        float | None,
        typer.Option("--q-jerk", help="Filter: angular-jerk PSD, rad^2/s^5 (docs/estimate.md)."),
    ] = None,
    relative_noise: Annotated[
        float | None,
        typer.Option("--relative-noise", help="Model-error floor, fraction of |f| (and |w|)."),
    ] = None,
    remove_drift: Annotated[
        bool,
        typer.Option(
            "--remove-drift", help="Remove the calibration's bias drift (same recording only)."
        ),
    ] = False,
    model_error: Annotated[
        bool,
        typer.Option(
            "--model-error",
            help="Weight by the model error the accelerometers show (docs/estimate.md).",
        ),
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Estimate angular rate, angular acceleration and specific force at every sample.

    With gyros: maximum-likelihood fusion of gyros and accelerometers per sample,
    clipped gyro readings dropped.  With --no-gyro (or a board without gyros): an
    extended Kalman filter and smoother on the accelerometers alone.  With gyros in
    the recording the summary compares the estimate with the gyro reference.
    """
    from gfopt._atomic import check_writable
    from gfopt.catalogue import resolve
    from gfopt.errors import GfoptError
    from gfopt.estimate import (
        DEFAULT_Q_JERK,
        DEFAULT_RELATIVE_NOISE,
        compare_to_reference,
        estimate_recording,
        estimate_summary,
        gyro_reference,
        write_estimates,
    )
    from gfopt.recording import read_recording

    check_writable(output, where=f"-o {output}")
    nominal = resolve(layout)
    rec = read_recording(recording, layout=nominal, format=fmt)
    cal = None
    if calibration is not None:
        from gfopt.calibrate import read_calibration

        cal = read_calibration(calibration, nominal)
    est = estimate_recording(
        nominal, rec, calibration=cal, use_gyros=not no_gyro, estimator=estimator,
        q_jerk=DEFAULT_Q_JERK if q_jerk is None else q_jerk,
        relative_noise=DEFAULT_RELATIVE_NOISE if relative_noise is None else relative_noise,
        remove_drift=remove_drift,
        model_error=model_error,
    )  # fmt: skip
    write_estimates(est, output)
    comparison = quality = None
    if nominal.has_gyros:
        try:
            ref = gyro_reference(nominal, rec)
        except GfoptError as exc:  # no static interval: no bias, no reference; the estimate stands
            comparison = {"unavailable": exc.message}
        else:
            comparison, quality = compare_to_reference(est, ref), ref.quality()
    summary = estimate_summary(est, comparison, quality)
    summary["output"] = str(output)
    if as_json:
        typer.echo(json.dumps(summary, indent=2))
        return
    used = "gyros and accelerometers" if est.use_gyros else "accelerometers only"
    calibrated = (
        f"calibration {calibration}"
        if cal is not None
        else "uncalibrated: raw readings, nominal layout"
    )
    lines = [
        (
            f"{nominal.name}: {summary['estimator']} on {rec.source} ({used}; {calibrated}): "
            f"{summary['kept']} of {summary['samples']} samples -> {output}"
        )
    ]
    if comparison and "rms_error_percent" in comparison:
        c = comparison
        agree = c["clip_agreement_all"]
        lines.append(
            f"against the gyro reference (|w| > {c['min_rate_dps']:.0f} deg/s, no gyro clipped, "
            f"{c['samples_compared']} samples): rms error {c['rms_error_dps']:.1f} deg/s = "
            f"{c['rms_error_percent']:.2f} % of {c['rms_reference_dps']:.0f} deg/s"
            + (
                f"; while a gyro axis clips, beyond 0.9 x full scale with its sign in {100 * agree:.1f} %"
                if agree is not None
                else ""
            )
        )
    typer.echo("\n".join(lines))
