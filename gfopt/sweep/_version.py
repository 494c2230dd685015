"""The code version a task's key carries, and the package versions a sweep's provenance records.

The commit, the dirty flag and file hashing are :mod:`gfopt.study.provenance`'s.
"""

from __future__ import annotations

import functools
import hashlib
from importlib import metadata
from pathlib import Path

from gfopt.study.provenance import PACKAGES, code_hash

__all__ = ["ENGINE_PACKAGES", "NUMERIC_PACKAGES", "code_version", "package_versions"]

#: Packages whose version can change a task's numbers; part of the code version.
NUMERIC_PACKAGES = (
    "numpy",
    "scipy",
    "jax",
    "jaxlib",
    "optimistix",
    "equinox",
    "cvxpy",
    "clarabel",
    "sympy",
)
#: The engine's packages, recorded in provenance.json besides :data:`PACKAGES`.
ENGINE_PACKAGES = ("dask", "distributed", "pyarrow", "cloudpickle")
#: Parts of the package that no task runs (the command line, firmware, the serial
#: harness, the study runner): editing them does not invalidate results.
_NOT_COMPUTING = ("cli", "firmware", "fil", "study")


def _package_dir() -> Path:
    return Path(__file__).resolve().parents[1]


def package_versions(names=("gfopt", *PACKAGES, *ENGINE_PACKAGES)) -> dict[str, str]:
    """Installed version of each package in `names` (``"missing"`` when it is not installed)."""
    out = {}
    for name in dict.fromkeys(names):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


@functools.cache
def code_version() -> str:
    """SHA-256 (hex, 16 digits) of the code a task runs.

    It covers every gfopt module a task can import (all but ``gfopt/cli``,
    ``gfopt/firmware``, ``gfopt/fil``, ``gfopt/study``; Python files without
    their comments and blank lines, :func:`gfopt.study.provenance.code_hash`),
    the catalogue's data and the versions of :data:`NUMERIC_PACKAGES`.  Any
    other edit there changes the key of every task, so a rerun recomputes
    rather than reuse rows of other code.
    """
    root = _package_dir()
    h = hashlib.sha256()
    files = sorted(
        p
        for p in root.rglob("*")
        if p.suffix in (".py", ".json")
        and p.is_file()
        and p.relative_to(root).parts[0] not in _NOT_COMPUTING
        and "__pycache__" not in p.parts
    )
    for path in files:
        h.update(f"{path.relative_to(root).as_posix()} {code_hash(path)}\n".encode())
    for name, version in package_versions(NUMERIC_PACKAGES).items():
        h.update(f"{name}=={version}\n".encode())
    return h.hexdigest()[:16]
