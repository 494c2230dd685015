"""What a result depends on besides its parameters: the code version, the commit, the packages."""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import subprocess
from pathlib import Path

__all__ = ["NUMERIC_PACKAGES", "code_version", "git_state", "package_versions"]

#: Packages whose version can change a task's numbers; part of the code version.
NUMERIC_PACKAGES = ("numpy", "scipy", "jax", "jaxlib", "optimistix", "equinox", "cvxpy",
                    "clarabel", "sympy")
#: Packages recorded in provenance.json besides those.
ENGINE_PACKAGES = ("gfopt", "dask", "distributed", "pyarrow", "pandas", "cloudpickle")
#: Parts of the package that no task runs (the command line, firmware, the serial harness):
#: editing them does not invalidate results.
_NOT_COMPUTING = ("cli", "firmware", "fil")
_SOURCE_SUFFIXES = (".py", ".json")


def _package_dir() -> Path:
    return Path(__file__).resolve().parents[1]


def package_versions(names=NUMERIC_PACKAGES + ENGINE_PACKAGES) -> dict[str, str]:
    """Installed version of each package in `names` (``"missing"`` when it is not installed)."""
    out = {}
    for name in names:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


@functools.cache
def code_version() -> str:
    """SHA-256 (hex, 16 digits) of the code a task runs.

    It covers the source of every gfopt module a task can import (everything
    but ``gfopt/cli``, ``gfopt/firmware``, ``gfopt/fil``), the catalogue's data
    and the versions of :data:`NUMERIC_PACKAGES`.  Any edit there changes the
    key of every task, so a rerun recomputes rather than reuse stale rows.
    """
    root = _package_dir()
    h = hashlib.sha256()
    files = sorted(
        p for p in root.rglob("*")
        if p.suffix in _SOURCE_SUFFIXES and p.is_file()
        and p.relative_to(root).parts[0] not in _NOT_COMPUTING
        and "__pycache__" not in p.parts
    )
    for path in files:
        h.update(path.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    for name, version in package_versions(NUMERIC_PACKAGES).items():
        h.update(f"{name}=={version}\n".encode())
    return h.hexdigest()[:16]


def git_state() -> dict[str, object]:
    """The commit of the checkout gfopt runs from and whether it has uncommitted changes.

    ``{"commit": None, "dirty": None}`` when gfopt is not run from a git checkout.
    """
    root = _package_dir().parent

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", "-C", str(root), *args], capture_output=True,
                                  text=True, timeout=10, check=False)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return done.stdout if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    if commit is None:
        return {"commit": None, "dirty": None}
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": commit.strip(), "dirty": None if status is None else bool(status.strip())}
