"""The ``gfopt`` command line: a thin layer that parses options and calls the library.

Each command lives in a module named for its area (``core``, ``search``,
``simulate``, ``firmware``).  A :class:`gfopt.errors.GfoptError` raised anywhere
becomes one line on standard error and exit status 2.
"""

from __future__ import annotations

import sys

import click

from gfopt.cli._app import app
from gfopt.cli import core as _core  # noqa: F401  (registers commands)
from gfopt.cli import search as _search  # noqa: F401
from gfopt.cli import simulate as _simulate  # noqa: F401
from gfopt.cli import firmware as _firmware  # noqa: F401
from gfopt.errors import GfoptError

__all__ = ["app", "main"]


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``gfopt`` console script."""
    try:
        app(args=argv, standalone_mode=False, prog_name="gfopt")
    except GfoptError as exc:
        print(f"gfopt: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except click.exceptions.Abort:
        print("gfopt: aborted", file=sys.stderr)
        sys.exit(130)
    except click.exceptions.ClickException as exc:
        # Usage errors (unknown option, bad value): click's own one-line message.
        exc.show()
        sys.exit(2)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except (BrokenPipeError, KeyboardInterrupt):
        sys.exit(130)
