"""The ``gfopt`` command line: a thin layer that parses options and calls the library.

Each command lives in a module named for its area (``core``, ``search``,
``simulate``, ``firmware``, ...) and registers on the app of
:mod:`gfopt.cli._app`, which also turns errors into exit statuses (a
:class:`gfopt.errors.GfoptError` raised anywhere becomes one line on standard
error and exit status 2).  No command module imports NumPy, JAX or sympy at
module level, so ``gfopt --help`` starts at once.
"""

from gfopt.cli._app import app, main, run

# Importing a command module registers its commands; the order is the order of `--help`.
# isort: off
from gfopt.cli import core as _core  # noqa: F401
from gfopt.cli import placement as _placement  # noqa: F401
from gfopt.cli import search as _search  # noqa: F401
from gfopt.cli import simulate as _simulate  # noqa: F401
from gfopt.cli import firmware as _firmware  # noqa: F401
from gfopt.cli import calibrate as _calibrate  # noqa: F401
from gfopt.cli import crb as _crb  # noqa: F401
from gfopt.cli import study as _study  # noqa: F401
from gfopt.cli import table as _table  # noqa: F401
from gfopt.cli import sweep as _sweep  # noqa: F401
from gfopt.cli import recording as _recording  # noqa: F401
from gfopt.cli import estimate as _estimate  # noqa: F401

# isort: on

__all__ = ["app", "main", "run"]
