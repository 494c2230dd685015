"""Recordings of a board: one type every consumer reads, and readers for each format.

Typical use::

    from gfopt import catalogue
    from gfopt.recording import read_recording, find_static_intervals

    layout = catalogue.load("mimu4444-corners")
    rec = read_recording("data/mimu4444/exp_1.bin.xz", layout=layout)
    poses = find_static_intervals(rec)

A :class:`Recording` holds times, one column per element id (m/s^2 for
accelerometers, rad/s for gyros), clipped and dropped samples, and what the
reader counted.  :func:`read_recording` recognises the format by content
(:data:`FORMATS`: HDF5, the MIMU/OpenShoe packet log, gfopt's CSV; xz
compression is undone on the fly); :func:`write_recording` writes CSV or HDF5.
See ``docs/recording.md``.
"""

from gfopt.recording._io import (
    FORMATS,
    FormatPlugin,
    detect_format,
    read_recording,
    write_recording,
)
from gfopt.recording._recording import ACCELEROMETER, GYRO, KINDS, UNITS, Recording
from gfopt.recording._static import (
    DEFAULT_STATIC,
    DynamicPhase,
    StaticInterval,
    annotate,
    find_dynamic_phase,
    find_static_intervals,
    stillness,
)

__all__ = [
    "ACCELEROMETER",
    "DEFAULT_STATIC",
    "FORMATS",
    "GYRO",
    "KINDS",
    "UNITS",
    "DynamicPhase",
    "FormatPlugin",
    "Recording",
    "StaticInterval",
    "annotate",
    "detect_format",
    "find_dynamic_phase",
    "find_static_intervals",
    "read_recording",
    "stillness",
    "write_recording",
]
