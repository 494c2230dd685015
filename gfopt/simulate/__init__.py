"""Simulation and estimation: truth trajectories, the ADXL345 model, estimators, navigation.

Typical use::

    from gfopt import catalogue
    from gfopt.simulate import simulate, estimate, SensorModel

    layout = catalogue.load("hm2017-proposed").scaled_to(0.05, "m")
    run = simulate(layout, scenario="rotating-table", duration=30.0, rate_hz=100.0, seed=0,
                   sensor_model=SensorModel.adxl345())
    est = estimate(layout, run.readings, run.rate_hz, estimator="auto")

See ``docs/simulate.md`` for the models and the estimator definitions.
"""

from gfopt.simulate._estimate import (
    ESTIMATORS,
    Estimate,
    augmented_filter,
    augmented_observability,
    coupled_parts,
    estimate,
    estimator_matrices,
    layout_matrices,
    recursion_growth_rate,
    recursive_rk4,
    trapezoid_rate,
)
from gfopt.simulate._navigation import Navigation, predict_position_error, rotation_angle, strapdown
from gfopt.simulate._run import (
    DEFAULT_EDGE_M,
    Run,
    error_summary,
    layout_in_metres,
    sample_times,
    simulate,
)
from gfopt.simulate._sensor import ADXL345_LSB, SensorModel, chip_axis_index
from gfopt.simulate._truth import (
    GRAVITY,
    SCENARIOS,
    TRAJECTORY_COLUMNS,
    Trajectory,
    make_trajectory,
    read_trajectory_csv,
)

__all__ = [
    "ADXL345_LSB",
    "DEFAULT_EDGE_M",
    "ESTIMATORS",
    "GRAVITY",
    "SCENARIOS",
    "TRAJECTORY_COLUMNS",
    "Estimate",
    "Navigation",
    "Run",
    "SensorModel",
    "Trajectory",
    "augmented_filter",
    "augmented_observability",
    "chip_axis_index",
    "coupled_parts",
    "error_summary",
    "estimate",
    "estimator_matrices",
    "layout_in_metres",
    "layout_matrices",
    "make_trajectory",
    "predict_position_error",
    "read_trajectory_csv",
    "recursion_growth_rate",
    "recursive_rk4",
    "rotation_angle",
    "sample_times",
    "simulate",
    "strapdown",
    "trapezoid_rate",
]
