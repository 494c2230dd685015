"""``gfopt recording info``: what a recording holds (counts, clipping, static intervals)."""

from typing import Annotated

import typer

from gfopt.cli._app import app

recording_app = typer.Typer(
    name="recording",
    help="Inspect recordings of a board (MIMU packet logs, gfopt CSV, HDF5).",
    no_args_is_help=True,
)
app.add_typer(recording_app, name="recording")


@recording_app.command("info")
def info(
    recording: Annotated[
        str, typer.Argument(help="Recording file: MIMU log (.bin, .bin.xz), CSV or HDF5.")
    ],
    layout: Annotated[
        str | None,
        typer.Option(
            "--layout", help="Catalogue name or layout file: name the columns by its ids."
        ),
    ] = None,
    fmt: Annotated[
        str | None,
        typer.Option("--format", help="Force a format (mimu, csv, hdf5) instead of detecting it."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of text.")] = False,
    window: Annotated[float, typer.Option("--static-window", help="Static test window, s.")] = 1.0,
    acc_threshold: Annotated[
        float,
        typer.Option(
            "--static-acc-threshold", help="Largest accelerometer spread (std) at rest, m/s^2."
        ),
    ] = 0.25,
    gyro_threshold: Annotated[
        float,
        typer.Option(
            "--static-gyro-threshold", help="Largest bias-free gyro rate (RMS) at rest, rad/s."
        ),
    ] = 0.05,
    min_duration: Annotated[
        float, typer.Option("--static-min-duration", help="Shortest static interval reported, s.")
    ] = 2.0,
) -> None:
    """Duration, rate, packets, drops, bad checksums, timestamp wraps, clipped samples and static intervals.

    The format is recognised by content (xz compression is undone on the fly).
    See docs/recording.md for the thresholds of the static test.
    """
    import json

    from gfopt.recording import read_recording
    from gfopt.recording._info import format_info, recording_info

    nominal = None
    if layout is not None:
        from gfopt.catalogue import resolve

        nominal = resolve(layout)
    rec = read_recording(recording, layout=nominal, format=fmt)
    report = recording_info(
        rec,
        layout=nominal,
        window_s=window,
        acc_threshold=acc_threshold,
        gyro_threshold=gyro_threshold,
        min_duration_s=min_duration,
    )
    if as_json:
        print(json.dumps(report, indent=1, allow_nan=False, default=str))
    else:
        print(format_info(report))
