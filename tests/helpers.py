"""Test helpers: the CLI through a subprocess, random layouts, strategies."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import strategies as st

from gfopt import Layout
from gfopt.firmware import TOOL_PACKAGES, find_tool

GFOPT = [sys.executable, "-m", "gfopt"]


def run_cli(*args: str, cwd: str | os.PathLike[str] | None = None, timeout: float = 120):
    """Run ``gfopt ARGS`` in a fresh process; return the CompletedProcess."""
    return subprocess.run(
        [*GFOPT, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=timeout
    )


def start_sweep(spec, out, env) -> subprocess.Popen:
    """``gfopt sweep SPEC --workers 1 -o OUT`` started in its own session (to be signalled)."""
    return subprocess.Popen(
        [*GFOPT, "sweep", str(spec), "--workers", "1", "-o", str(out)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def in_ci() -> bool:
    """True where the CI sets ``CI=true`` (as .ci/run's caller does)."""
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def require_tools(*tools: str) -> None:
    """Skip the calling test when a tool is missing; under CI, fail and name the package.

    In CI a skipped firmware test would hide a missing install step, so there a
    missing tool is a failure whose message names the Debian package to install.
    """
    missing = [tool for tool in tools if find_tool(tool) is None]
    if not missing:
        return
    packages = " ".join(sorted({TOOL_PACKAGES.get(tool, tool) for tool in missing}))
    message = (
        f"{', '.join(missing)} not found: install the Debian package(s) {packages} "
        "(bash .ci/install-firmware-deps.sh)"
    )
    if in_ci():
        pytest.fail(f"CI=true and {message}", pytrace=False)
    pytest.skip(message)


def random_layout(rng: np.random.Generator, n: int = 12, *, name: str = "random") -> Layout:
    """N single-axis elements at random points of the cube of half-edge 1."""
    positions = rng.uniform(-1, 1, size=(n, 3))
    directions = rng.normal(size=(n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return Layout(
        ids=tuple(f"a{i + 1}" for i in range(n)),
        positions=positions,
        directions=directions,
        name=name,
        cube_edge=2.0,
    )


@st.composite
def layouts(draw, min_n: int = 6, max_n: int = 12) -> Layout:
    """Hypothesis strategy: random full-rank single-axis layouts in the cube."""
    seed = draw(st.integers(min_value=0, max_value=2**32 - 1))
    n = draw(st.integers(min_value=min_n, max_value=max_n))
    rng = np.random.default_rng(seed)
    while True:
        layout = random_layout(rng, n)
        s = np.linalg.svd(
            np.hstack([np.cross(layout.positions, layout.directions), layout.directions]),
            compute_uv=False,
        )
        if s[-1] > 1e-3 * s[0]:
            return layout


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path
