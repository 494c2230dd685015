"""Calibration of a built unit: recordings, the maximum-likelihood fit, calibration files.

Typical use::

    from gfopt import catalogue
    from gfopt.calibrate import calibrate, read_recording, write_calibration
    from gfopt.simulate import layout_in_metres, estimate

    layout = layout_in_metres(catalogue.load("hm2017-proposed"), 0.05)
    fit = calibrate(layout, read_recording("recording.csv", layout))
    write_calibration(fit.to_dict(), "cal.json")
    est = estimate(layout, readings, 100.0, calibration=fit.calibration)

See ``docs/calibration.md`` for the model, the gauge and the file format.
"""

from gfopt.calibrate._calibration import (
    CALIBRATION_FORMAT,
    CALIBRATION_VERSION,
    CALIBRATION_VERSION_SELF,
    CALIBRATION_VERSIONS,
    Calibration,
    calibration_schema,
    read_calibration,
    tilt_basis,
    write_calibration,
)
from gfopt.calibrate._fit import (
    GAUGE,
    MIN_POSES,
    CalibrationFit,
    SegmentMeans,
    calibrate,
    gauge_fixed_truth,
    segment_means,
)
from gfopt.calibrate._limits import SENSOR_LIMITS, SensorLimits, sensor_limits
from gfopt.calibrate._selfcal import (
    GAUGE_SELF,
    MIN_STATIC_POSES,
    QualityGate,
    SelfCalibrationFit,
    self_calibrate,
    self_calibration_truth,
)
from gfopt.calibrate._recording import (
    RECORDING_COLUMNS,
    SATURATION_MPS2,
    Recording,
    read_recording,
    recording_columns,
    recording_from_run,
    write_recording,
)

__all__ = [
    "GAUGE_SELF",
    "MIN_STATIC_POSES",
    "SENSOR_LIMITS",
    "QualityGate",
    "SelfCalibrationFit",
    "SensorLimits",
    "self_calibrate",
    "self_calibration_truth",
    "sensor_limits",
    "CALIBRATION_FORMAT",
    "CALIBRATION_VERSION",
    "CALIBRATION_VERSION_SELF",
    "CALIBRATION_VERSIONS",
    "GAUGE",
    "MIN_POSES",
    "RECORDING_COLUMNS",
    "SATURATION_MPS2",
    "Calibration",
    "CalibrationFit",
    "Recording",
    "SegmentMeans",
    "calibrate",
    "calibration_schema",
    "gauge_fixed_truth",
    "read_calibration",
    "read_recording",
    "recording_columns",
    "recording_from_run",
    "segment_means",
    "tilt_basis",
    "write_calibration",
    "write_recording",
]
