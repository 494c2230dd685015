"""Simulation and estimation: truth trajectories, the ADXL345 model, estimators, navigation.

Typical use::

    from gfopt import catalogue
    from gfopt.simulate import simulate, estimate, SensorModel

    layout = catalogue.load("hm2017-proposed").scaled_to(0.05, "m")
    run = simulate(layout, scenario="rotating-table", duration=30.0, rate_hz=100.0, seed=0,
                   sensor_model=SensorModel.adxl345())
    est = estimate(layout, run.readings, run.rate_hz, estimator="auto")

See ``docs/simulate.md`` for the models and the estimator definitions.

The names are loaded on first use (PEP 562, as in :mod:`gfopt`): the choices
(:data:`SCENARIO_NAMES`, :data:`ESTIMATORS`) and :func:`scenario_options` come
without NumPy or JAX, so the command line can list them in its help.
"""

from __future__ import annotations

import importlib

#: Public name -> the private module that defines it.
_EXPORTS = {
    **dict.fromkeys(
        (
            "augmented_filter",
            "augmented_observability",
            "coupled_parts",
            "Estimate",
            "estimate",
            "estimator_matrices",
            "layout_matrices",
            "recursion_growth_rate",
            "recursive_rk4",
            "trapezoid_rate",
        ),
        "gfopt.simulate._estimate",
    ),
    **dict.fromkeys(
        ("Navigation", "predict_position_error", "rotation_angle", "strapdown"),
        "gfopt.simulate._navigation",
    ),
    **dict.fromkeys(
        ("ESTIMATORS", "SCENARIO_NAMES", "Estimator", "Scenario", "scenario_options"),
        "gfopt.simulate._options",
    ),
    **dict.fromkeys(
        ("DEFAULT_DURATION_S", "DEFAULT_EDGE_M", "Run", "error_summary", "layout_in_metres", "sample_times", "simulate"),
        "gfopt.simulate._run",
    ),
    **dict.fromkeys(("ADXL345_LSB", "SensorModel", "chip_axis_index"), "gfopt.simulate._sensor"),
    **dict.fromkeys(
        (
            "GRAVITY",
            "SCENARIOS",
            "TRAJECTORY_COLUMNS",
            "Trajectory",
            "make_trajectory",
            "read_trajectory_csv",
        ),
        "gfopt.simulate._truth",
    ),
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'gfopt.simulate' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
