"""The shared Typer application, its root options, and the one place where errors end a run.

Every command module registers on :data:`app`.  :func:`run` turns what a run
raises into one line on standard error and an exit status, so no command
catches or prints errors of its own:

* :class:`gfopt.errors.GfoptError` (bad input, from anywhere in gfopt): status 2;
* a usage error (unknown option, bad value): the parser's message, status 2;
* ``typer.Exit(n)`` (a command's own verdict, e.g. ``fil`` out of tolerance): status n;
* an abort, Ctrl-C or a closed pipe: status 130.
"""

import sys
from typing import Annotated

import typer

from gfopt.errors import GfoptError

__all__ = ["app", "main", "run"]

app = typer.Typer(
    name="gfopt",
    help="Design, analyse and export gyro-free IMU layouts built from MEMS accelerometers.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


@app.callback(invoke_without_command=True)
def _root(
    version: Annotated[bool, typer.Option("--version", help="Print the version and exit.")] = False,
) -> None:
    """Design, analyse and export gyro-free IMU layouts built from MEMS accelerometers."""
    if version:
        from gfopt import __version__

        typer.echo(f"gfopt {__version__}")
        raise typer.Exit(0)


def _error(message: str) -> None:
    print(f"gfopt: error: {message}", file=sys.stderr)


def _usage_message(exc: typer.TyperException) -> str:
    fmt = getattr(exc, "format_message", None)
    message = fmt() if fmt is not None else str(exc)
    ctx = getattr(exc, "ctx", None)
    hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
    return " ".join(message.split()) + hint


def run(argv: list[str] | None = None) -> int:
    """Run the command line `argv` (default: ``sys.argv[1:]``); return its exit status."""
    try:
        # Without standalone mode, click hands back the status of a typer.Exit(n) raised
        # in a command (and 130 after Ctrl-C) as the return value; commands return None.
        status = app(args=argv, standalone_mode=False, prog_name="gfopt")
    except GfoptError as exc:
        _error(str(exc))
        return 2
    except typer.Abort:
        print("gfopt: aborted", file=sys.stderr)
        return 130
    except typer.Exit as exc:
        return exc.exit_code
    except typer.TyperException as exc:
        _error(_usage_message(exc))
        return 2
    except (BrokenPipeError, KeyboardInterrupt):
        return 130
    return status if isinstance(status, int) and not isinstance(status, bool) else 0


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``gfopt`` console script: exits with :func:`run`'s status on failure."""
    status = run(argv)
    if status:
        sys.exit(status)
