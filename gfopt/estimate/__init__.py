"""Estimation from recordings: angular rate, angular acceleration and specific force.

Typical use::

    from gfopt import catalogue
    from gfopt.recording import read_recording
    from gfopt.calibrate import read_calibration
    from gfopt.estimate import estimate_recording, gyro_reference, compare_to_reference

    layout = catalogue.load("mimu4444-corners")
    rec = read_recording("data/mimu4444/exp_1.bin.xz", layout=layout)
    cal = read_calibration("cal.json", layout)
    est = estimate_recording(layout, rec, calibration=cal, use_gyros=False)
    print(compare_to_reference(est, gyro_reference(layout, rec)))

See ``docs/estimate.md`` for the models, the tuning and what one sample cannot determine.
"""

from gfopt.estimate._compare import GyroReference, compare_to_reference, gyro_reference
from gfopt.estimate._estimate import (
    DEFAULT_Q_JERK,
    DEFAULT_RELATIVE_NOISE,
    ESTIMATORS,
    Estimates,
    estimate_recording,
    robust_noise,
)
from gfopt.estimate._output import ESTIMATE_COLUMNS, estimate_summary, write_estimates

__all__ = [
    "DEFAULT_Q_JERK",
    "DEFAULT_RELATIVE_NOISE",
    "ESTIMATE_COLUMNS",
    "ESTIMATORS",
    "Estimates",
    "GyroReference",
    "compare_to_reference",
    "estimate_recording",
    "estimate_summary",
    "gyro_reference",
    "robust_noise",
    "write_estimates",
]
