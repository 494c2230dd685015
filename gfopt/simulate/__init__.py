"""Simulation and estimation: truth, sensor models, estimators, navigation, handheld recordings.

Typical use::

    from gfopt import catalogue
    from gfopt.simulate import simulate, estimate, SensorModel

    layout = catalogue.load("hm2017-proposed").scaled_to(0.05, "m")
    run = simulate(layout, scenario="rotating-table", duration=30.0, rate_hz=100.0, seed=0,
                   sensor_model=SensorModel.adxl345())
    est = estimate(layout, run.readings, run.rate_hz, estimator="auto")

A board with gyros recorded by hand as a real one is (unknown static poses,
fast turning that clips the gyros, bias drift), with the truth behind it::

    from gfopt.simulate import simulate_handheld

    run = simulate_handheld(catalogue.load("mimu4444-corners"), seed=1, unit_seed=2)
    run.recording          # a gfopt.recording.Recording
    run.truth              # HandheldTruth: w, wdot, p, biases and their drift, gains, positions

See ``docs/simulate.md`` for the models and the estimator definitions.

The names are loaded on first use (PEP 562, as in :mod:`gfopt`): the choices
(:data:`SCENARIO_NAMES`, :data:`ESTIMATORS`) and :func:`scenario_options` come
without NumPy or JAX, so the command line can list them in its help.
"""

from __future__ import annotations

from gfopt import _lazy

#: Private module -> the public names it defines.  The one list of them: each
#: module's ``__all__`` is its entry here (plus names used inside the package).
_HOMES = {
    "gfopt.simulate._drift": (
        "DriftRow",
        "drift_sweep",
        "drift_table",
        "format_drift_table",
        "recording_estimator",
        "turn_on_estimator",
    ),
    "gfopt.simulate._estimate": (
        "Estimate",
        "augmented_filter",
        "augmented_observability",
        "coupled_parts",
        "estimate",
        "estimator_matrices",
        "layout_matrices",
        "recursion_growth_rate",
        "recursive_rk4",
        "trapezoid_rate",
    ),
    "gfopt.simulate._handheld": (
        "DRIFT_LEVEL",
        "AccelerometerModel",
        "DriftSpec",
        "GyroModel",
        "HandheldMotion",
        "HandheldRun",
        "HandheldTruth",
        "UnitSpec",
        "accelerometer_model_mimu4444",
        "draw_unit",
        "simulate_handheld",
        "write_truth_json",
    ),
    "gfopt.simulate._navigation": (
        "Navigation",
        "predict_position_error",
        "rotation_angle",
        "strapdown",
    ),
    "gfopt.simulate._options": (
        "ESTIMATORS",
        "RECORDING_SCENARIOS",
        "SCENARIO_NAMES",
        "Estimator",
        "Scenario",
        "scenario_options",
    ),
    "gfopt.simulate._run": (
        "DEFAULT_DURATION_S",
        "DEFAULT_EDGE_M",
        "Run",
        "error_summary",
        "layout_in_metres",
        "sample_times",
        "simulate",
    ),
    "gfopt.simulate._sensor": ("ADXL345_LSB", "SensorModel", "chip_axis_index"),
    "gfopt.simulate._truth": (
        "GRAVITY",
        "SCENARIOS",
        "TRAJECTORY_COLUMNS",
        "Trajectory",
        "make_trajectory",
        "read_trajectory_csv",
    ),
}
#: Public name -> the private module that defines it.
_EXPORTS = _lazy.exports_by_name(_HOMES)

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = _lazy.lazy_exports(globals(), _EXPORTS)
