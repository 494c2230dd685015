"""`gfopt` commands for the firmware area: ``firmware`` (build an image) and ``fil``."""

from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from gfopt.cli._app import app
from gfopt.errors import GfoptError


class Target(str, Enum):
    lpc1768 = "lpc1768"
    qemu = "qemu"
    host = "host"


class BoardKind(str, Enum):
    host = "host"
    qemu = "qemu"


@app.command()
def firmware(
    layout: Annotated[
        str, typer.Argument(metavar="LAYOUT", help="A catalogue name or a .json/.csv layout file.")
    ],
    output: Annotated[Path, typer.Option("--output", "-o", help="Directory for the image files.")],
    target: Annotated[
        Target, typer.Option("--target", help="Board to build for.")
    ] = Target.lpc1768,
    edge: Annotated[
        float | None,
        typer.Option("--edge", help="Cube edge in metres (needed for a normalised layout)."),
    ] = None,
    rate: Annotated[float, typer.Option("--rate", help="Sample rate in Hz.")] = 100.0,
    baud: Annotated[int, typer.Option("--baud", help="UART baud rate (8N1).")] = 115200,
    calibration: Annotated[
        Path | None,
        typer.Option(
            "--calibration", help="Build for one calibrated unit (a gfopt calibrate file)."
        ),
    ] = None,
) -> None:
    """Build the firmware image (.elf, .bin, map and size report) for a layout."""
    from gfopt.catalogue import resolve
    from gfopt.cli.core import read_unit_calibration
    from gfopt.firmware import build_firmware

    nominal = resolve(layout)
    unit = None if calibration is None else read_unit_calibration(calibration, nominal, edge)
    built = build_firmware(
        nominal,
        target.value,
        edge_m=edge,
        sample_rate_hz=rate,
        baud=baud,
        out_dir=output,
        calibration=unit,
    )
    for path in (built.program, built.binary, built.map_file, built.size_report):
        if path is not None:
            typer.echo(f"wrote {path}")
    if built.size_report is not None:
        typer.echo(built.size_report.read_text().rstrip())


@app.command()
def fil(
    layout: Annotated[str, typer.Option("--layout", help="A catalogue name or a layout file.")],
    board: Annotated[
        BoardKind | None,
        typer.Option("--board", help="Emulated board (default host unless --port is given)."),
    ] = None,
    port: Annotated[
        str | None,
        typer.Option("--port", help="Serial device of a real board (e.g. /dev/ttyACM0)."),
    ] = None,
    baud: Annotated[int, typer.Option("--baud", help="Baud rate of --port.")] = 115200,
    scenario: Annotated[
        str, typer.Option("--scenario", help="Simulator scenario.")
    ] = "rotating-table",
    frames: Annotated[int, typer.Option("--frames", help="Samples to stream.")] = 1000,
    inject: Annotated[
        str | None,
        typer.Option(
            "--inject", help="Link faults, e.g. drop=0.01,flip=0.01,burst=0.01,stall=0.001."
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of simulation and faults.")] = 0,
    edge: Annotated[
        float | None,
        typer.Option("--edge", help="Cube edge in metres (default 0.05 for a normalised layout)."),
    ] = None,
    rate: Annotated[float, typer.Option("--rate", help="Sample rate in Hz.")] = 100.0,
    window: Annotated[
        int,
        typer.Option("--window", help="Samples in flight (1-64; at most what the board keeps)."),
    ] = 32,
    timeout: Annotated[
        float,
        typer.Option("--timeout", help="Seconds of silence after which the board counts as dead."),
    ] = 3.0,
    calibration: Annotated[
        Path | None,
        typer.Option(
            "--calibration",
            help="Run one calibrated unit (a gfopt calibrate file): the board is "
            "built with it and Python's reference uses it.",
        ),
    ] = None,
) -> None:
    """Stream simulated frames through a board and compare its estimates with Python.

    Exits 0 when every error is within tolerance, 1 when not, 2 on an error.
    """
    from gfopt.catalogue import resolve
    from gfopt.cli.core import read_unit_calibration
    from gfopt.fil import parse_faults, run_fil
    from gfopt.fil.harness import fil_edge

    if board is not None and port is not None:
        raise GfoptError("give either --board or --port, not both", where="--port")
    faults = parse_faults(inject)
    nominal = resolve(layout)
    unit = None
    if calibration is not None:  # on the cube run_fil puts the layout on
        unit = read_unit_calibration(calibration, nominal, fil_edge(nominal, edge))
    report = run_fil(
        nominal,
        board=None if port else (board or BoardKind.host).value,
        port=port,
        baud=baud,
        scenario=scenario,
        frames=frames,
        rate_hz=rate,
        edge_m=edge,
        faults=faults,
        seed=seed,
        window=window,
        dead_timeout_s=timeout,
        calibration=unit,
    )
    typer.echo("\n".join(report.lines()))
    if not report.passed:
        raise typer.Exit(1)
