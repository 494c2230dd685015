"""What gfopt imports: the command line starts without the heavy libraries, JAX is set up
whenever it is imported, and pyproject.toml declares exactly what gfopt imports."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = (
    "jax",
    "jaxlib",
    "sympy",
    "cvxpy",
    "optimistix",
    "equinox",
    "matplotlib",
    "scipy",
    "dask",
    "distributed",
    "pyarrow",
    "pandas",
    "jsonschema",
    "serial",
)


def _run(code: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def _loaded_after(code: str) -> set[str]:
    """Top-level modules loaded after running `code` (printed on the last line)."""
    out = _run(
        f"{code}\nimport sys\nprint(' '.join(sorted(m for m in sys.modules if '.' not in m)))"
    )
    return set(out.splitlines()[-1].split())


@pytest.mark.parametrize(
    "code",
    ["import gfopt.cli", "import gfopt", "from gfopt import GfoptError, __version__"],
)
def test_startup_imports_no_heavy_library(code):
    loaded = _loaded_after(code)
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))
    assert "numpy" not in loaded or code != "import gfopt.cli"


def test_help_runs_without_numpy_or_jax():
    code = (
        "import sys\nfrom gfopt.cli import main\nsys.argv = ['gfopt', '--help']\n"
        "try:\n    main()\nexcept SystemExit:\n    pass"
    )
    loaded = _loaded_after(code)
    assert not loaded & {*HEAVY, "numpy"}


def test_show_of_a_catalogue_layout_needs_no_jax():
    code = (
        "import sys\nfrom gfopt.cli import main\nsys.argv = ['gfopt', 'show', 'hm2017-a1']\n"
        "try:\n    main()\nexcept SystemExit as exc:\n    assert not exc.code, exc.code"
    )
    loaded = _loaded_after(code)
    assert "sympy" in loaded  # the exact layer runs
    assert not loaded & {"jax", "cvxpy", "optimistix", "matplotlib", "dask", "pyarrow"}


_JIT_A_LAYOUT = """
import numpy as np
from gfopt import catalogue
from gfopt.geometry import gdop, regression_matrix
import jax
lay = catalogue.load("hm2017-proposed")
value = jax.jit(lambda l: gdop(regression_matrix(l.positions, l.directions)))(lay)
assert jax.tree_util.tree_structure(lay).num_leaves == 2
assert jax.numpy.asarray(1.0).dtype == np.float64
print(repr(float(value)))
"""


@pytest.mark.parametrize("first", ["", "import jax", "import jax.numpy", "import gfopt"])
def test_jax_is_set_up_whatever_is_imported_first(first):
    # float64 and the Layout pytree hold whether JAX comes before or after gfopt.
    value = float(_run(first + "\n" + _JIT_A_LAYOUT).splitlines()[-1])
    assert value == pytest.approx((9 / 8) ** 0.5, abs=1e-14)


def test_the_clis_list_of_mounts_is_the_librarys():
    from gfopt.search import MOUNTS
    from gfopt.search._problem import MOUNT_NAMES

    assert tuple(MOUNTS) == MOUNT_NAMES


def test_public_names_resolve():
    import gfopt

    for name in gfopt.__all__:
        assert getattr(gfopt, name) is not None, name
    assert gfopt.symbolic.__name__ == "gfopt.symbolic"
    assert gfopt.geometry.analyse is gfopt.analyse
    assert gfopt.search.__name__ == "gfopt.search"
    with pytest.raises(AttributeError):
        gfopt.no_such_name  # noqa: B018


# -- dependencies as declared ------------------------------------------------------

#: Import name -> distribution name, where they differ.
_DISTRIBUTION = {"serial": "pyserial", "yaml": "pyyaml", "sklearn": "scikit-learn"}
#: Declared and needed at run time though gfopt never imports them: jaxlib is JAX's
#: compiled half; clarabel is the cvxpy solver the relaxations name (solver="CLARABEL");
#: flatbuffers is what jax.export serialises with (the search's exported solvers).
_NOT_IMPORTED = {"jaxlib": "jax", "clarabel": "cvxpy", "flatbuffers": "jax"}


def _imported_distributions() -> set[str]:
    stdlib = set(sys.stdlib_module_names)
    found = set()
    for path in (ROOT / "gfopt").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in stdlib and top != "gfopt":
                    found.add(_DISTRIBUTION.get(top, top))
    return found


def _declared_distributions() -> set[str]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return {re.split(r"[<>=!~\[ ;]", d, maxsplit=1)[0].lower() for d in project["dependencies"]}


def test_every_import_is_declared_and_every_declaration_imported():
    imported, declared = _imported_distributions(), _declared_distributions()
    assert imported - declared == set(), "imported by gfopt/ but not declared in pyproject.toml"
    unused = declared - imported - set(_NOT_IMPORTED)
    assert unused == set(), "declared in pyproject.toml but imported nowhere in gfopt/"
    for dist, needed_by in _NOT_IMPORTED.items():
        assert dist in declared and needed_by in imported
