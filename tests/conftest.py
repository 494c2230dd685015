"""Shared test set-up: float64 JAX, a hypothesis profile, the CLI runner."""

from __future__ import annotations

import os

import jax
import pytest
from hypothesis import HealthCheck, settings

from helpers import require_tools

jax.config.update("jax_enable_x64", True)

settings.register_profile(
    "gfopt",
    deadline=None,
    max_examples=int(os.environ.get("GFOPT_HYPOTHESIS_EXAMPLES", "40")),
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
settings.load_profile("gfopt")


def pytest_runtest_setup(item):
    """``@pytest.mark.requires(TOOL, ...)``: skip without the tools, but fail under CI=true."""
    for mark in item.iter_markers("requires"):
        require_tools(*mark.args)


@pytest.fixture
def rng():
    """A seeded NumPy generator (each test gets the same stream)."""
    import numpy as np

    return np.random.default_rng(20171227)
