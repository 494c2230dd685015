"""Rate-table calibration recordings: the CSV a board and a rate table produce.

A thin layer over :mod:`gfopt.recording` (the one :class:`Recording` type and
its readers) that keeps the rate-table calibration's rules.  Columns, in any
order, and no others:

``t``
    seconds, strictly increasing.
``segment``
    the number of the static pose or table spin the sample belongs to
    (``0, 1, ...``), or ``-1`` while the block is being moved or the table
    ramps.  The person turning the jig (or the table controller) marks it.
``command``
    the rate table's commanded rate, rad/s; ``0`` in static poses.
``a_<id>`` (``g_<id>`` for a gyro element)
    one column per element of the layout, the reading in m/s^2 (rad/s).

Saturated accelerometer readings (the ADXL345's 16 g clip) are refused here:
the table fit has no model for them.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from gfopt.errors import FormatError
from gfopt.layout import Layout
from gfopt.recording import ACCELEROMETER, Recording
from gfopt.recording import write_recording as _write_any
from gfopt.recording._csv import csv_columns, read_table
from gfopt.recording._csv import write as _write_csv
from gfopt.recording._io import Source

__all__ = [
    "RECORDING_COLUMNS",
    "SATURATION_MPS2",
    "Recording",
    "is_rate_table_csv",
    "read_recording",
    "recording_columns",
    "recording_from_run",
    "write_recording",
]


def is_rate_table_csv(path) -> bool:
    """True for a rate-table recording CSV: its header has ``segment`` and ``command`` columns.

    A file that cannot be opened is not one (the reader that follows names the problem).
    """
    try:
        with Path(path).open("rb") as fh:
            head = fh.readline(65536).decode("utf-8-sig", "replace")
    except OSError:
        return False
    cols = [c.strip() for c in head.split(",")]
    return "segment" in cols and "command" in cols


#: The columns every recording has besides one reading per element.
RECORDING_COLUMNS = ("t", "segment", "command")


def _saturation_mps2() -> float:
    from gfopt.simulate import ADXL345_LSB

    return 4095 * ADXL345_LSB


#: A reading at or beyond this magnitude is saturated: the ADXL345's clip at
#: +/-16 g (4095 LSB of 3.9 mg at full resolution).
SATURATION_MPS2 = _saturation_mps2()


def _kinds(layout: Layout) -> tuple[str, ...]:
    return tuple(getattr(layout, "kinds", ()) or (ACCELEROMETER,) * layout.n_sensors)


def recording_columns(layout: Layout) -> tuple[str, ...]:
    """The header of a recording of `layout`: ``t, segment, command, a_<id>...`` (``g_<id>`` for gyros)."""
    return RECORDING_COLUMNS + tuple(csv_columns(layout.ids, _kinds(layout)))


def recording_from_run(run) -> Recording:
    """The recording a board would give of a simulated run (no truth in it).

    Accelerometers clip at :data:`SATURATION_MPS2`; the run's ``full_scale``
    (when it has one) gives every element's clip level instead.
    """
    layout = run.layout
    kinds = _kinds(layout)
    full_scale = getattr(run, "full_scale", None)
    if full_scale is None:
        full_scale = [SATURATION_MPS2 if k == ACCELEROMETER else np.inf for k in kinds]
    reference = getattr(run, "reference", {}) or {}
    segment = reference.get("segment")
    command = reference.get("command")
    return Recording(
        t=np.asarray(run.t, dtype=np.float64),
        ids=layout.ids,
        kinds=kinds,
        readings=np.asarray(run.readings, dtype=np.float64),
        full_scale=full_scale,
        segment=None if segment is None else np.asarray(segment).astype(np.int64),
        command=None if command is None else np.asarray(command, dtype=np.float64),
        source="simulation",
        format="simulation",
    )


def write_recording(run, path: str | os.PathLike[str]) -> None:
    """Write a simulated run (or a :class:`Recording`) as a recording file, atomically.

    A run is written in the rate-table CSV above, header first.  A
    :class:`Recording` goes through :func:`gfopt.recording.write_recording`
    (CSV with its clip levels, or HDF5 for ``.h5``).
    """
    if isinstance(run, Recording):
        _write_any(run, path)
        return
    _write_csv(recording_from_run(run), Path(path), comments=False)


def _rows(lines: np.ndarray) -> str:
    shown = ", ".join(str(int(v)) for v in lines[:5])
    more = f" (and {len(lines) - 5} more)" if len(lines) > 5 else ""
    return f"line{'s' if len(lines) > 1 else ''} {shown}{more}"


def read_recording(path: str | os.PathLike[str], layout: Layout) -> Recording:
    """Read and check a rate-table recording of `layout` (columns: module docstring).

    Raises:
        FormatError: a missing or unreadable file; missing, extra or duplicate
            columns; a value that is not a number; non-finite values or
            saturated readings (the message names the lines); times that do not
            increase; segment numbers that are not integers.
    """
    source = Source(path)
    expected = recording_columns(layout)
    rec, line_no = read_table(
        source,
        layout=layout,
        expected=expected,
        default_full_scale={ACCELEROMETER: SATURATION_MPS2},
        layout_words=f"a recording of {layout.name} has {', '.join(expected)}",
    )
    acc = list(rec.accelerometer_indices)
    saturated = rec.clipped[:, acc]
    if saturated.any():
        rows = np.flatnonzero(saturated.any(axis=1))
        col = rec.ids[acc[int(np.flatnonzero(saturated[rows[0]])[0])]]
        raise FormatError(
            f"saturated readings (|a| >= {SATURATION_MPS2:.4g} m/s^2, the ADXL345's 16 g clip) "
            f"at {_rows(line_no[rows])}, first in column a_{col}; repeat those poses or spins "
            "more gently",
            where=source.where,
        )
    return rec
