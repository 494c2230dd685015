"""The shared Typer application that every command module registers on."""

from __future__ import annotations

import typer

app = typer.Typer(
    name="gfopt",
    help="Design, analyse and export gyro-free IMU layouts built from MEMS accelerometers.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)
