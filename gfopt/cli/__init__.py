"""The ``gfopt`` command line: a thin layer that parses options and calls the library.

Each command lives in a module named for its area (``core``, ``search``,
``simulate``, ``firmware``).  A :class:`gfopt.errors.GfoptError` raised anywhere
becomes one line on standard error and exit status 2.
"""

from __future__ import annotations

import sys

import typer

from gfopt.cli._app import app

# Importing a command module registers its commands; the order is the order of `--help`.
# isort: off
from gfopt.cli import core as _core  # noqa: F401
from gfopt.cli import search as _search  # noqa: F401
from gfopt.cli import simulate as _simulate  # noqa: F401
from gfopt.cli import firmware as _firmware  # noqa: F401
from gfopt.cli import calibrate as _calibrate  # noqa: F401
from gfopt.cli import study as _study  # noqa: F401

# isort: on
from gfopt.errors import GfoptError

__all__ = ["app", "main"]


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``gfopt`` console script."""
    try:
        app(args=argv, standalone_mode=False, prog_name="gfopt")
    except GfoptError as exc:
        print(f"gfopt: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except typer.Abort:
        print("gfopt: aborted", file=sys.stderr)
        sys.exit(130)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.TyperException as exc:
        # Usage errors (unknown option, bad value): the parser's own message.
        fmt = getattr(exc, "format_message", None)
        message = fmt() if fmt is not None else str(exc)
        ctx = getattr(exc, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        print(f"gfopt: error: {' '.join(message.split())}{hint}", file=sys.stderr)
        sys.exit(2)
    except (BrokenPipeError, KeyboardInterrupt):
        sys.exit(130)
