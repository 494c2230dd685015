"""Calibration recordings: the CSV a board and a rate table produce, read and checked.

Columns, in any order, and no others:

``t``
    seconds, strictly increasing.
``segment``
    the number of the static pose or table spin the sample belongs to
    (``0, 1, ...``), or ``-1`` while the block is being moved or the table
    ramps.  The person turning the jig (or the table controller) marks it.
``command``
    the rate table's commanded rate, rad/s; ``0`` in static poses.
``a_<id>``
    one column per element of the layout, the reading in m/s^2.
"""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path

import numpy as np

from gfopt._atomic import write_text_atomic
from gfopt._csv import parse_row, read_text
from gfopt.errors import FormatError
from gfopt.layout import Layout

__all__ = [
    "RECORDING_COLUMNS",
    "SATURATION_MPS2",
    "Recording",
    "read_recording",
    "recording_columns",
    "recording_from_run",
    "write_recording",
]

#: The columns every recording has besides one reading per element.
RECORDING_COLUMNS = ("t", "segment", "command")


def _saturation_mps2() -> float:
    from gfopt.simulate import ADXL345_LSB

    return 4095 * ADXL345_LSB


#: A reading at or beyond this magnitude is saturated: the ADXL345's clip at
#: +/-16 g (4095 LSB of 3.9 mg at full resolution).
SATURATION_MPS2 = _saturation_mps2()


@dataclasses.dataclass(frozen=True)
class Recording:
    """A checked calibration recording (NumPy arrays, SI units).

    Attributes:
        t: ``(T,)`` s.  segment: ``(T,)`` int, ``-1`` outside segments.
        command: ``(T,)`` table rate, rad/s.  readings: ``(T, N)`` m/s^2, layout order.
        source: where it came from (a file name, or ``"simulation"``).
    """

    t: np.ndarray
    segment: np.ndarray
    command: np.ndarray
    readings: np.ndarray
    source: str = "simulation"

    @property
    def rate_hz(self) -> float:
        """The median sampling rate."""
        return float(1.0 / np.median(np.diff(self.t)))


def recording_columns(layout: Layout) -> tuple[str, ...]:
    """The header of a recording of `layout`: ``t, segment, command, a_<id>...``."""
    return RECORDING_COLUMNS + tuple(f"a_{i}" for i in layout.ids)


def recording_from_run(run) -> Recording:
    """The recording a board would give of a simulated calibration run (no truth in it)."""
    return Recording(
        t=np.asarray(run.t, dtype=np.float64),
        segment=np.asarray(run.reference["segment"]).astype(np.int64),
        command=np.asarray(run.reference["command"], dtype=np.float64),
        readings=np.asarray(run.readings, dtype=np.float64),
    )


def write_recording(run, path: str | Path) -> None:
    """Write a simulated calibration run as a recording CSV (atomically)."""
    rec = recording_from_run(run)
    names = recording_columns(run.layout)
    table = np.column_stack([rec.t, rec.segment, rec.command, rec.readings])
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    np.savetxt(buf, table, fmt=["%.10g", "%d", "%.10g"] + ["%.10g"] * rec.readings.shape[1], delimiter=",")
    write_text_atomic(path, buf.getvalue())


def _rows(lines: np.ndarray) -> str:
    shown = ", ".join(str(int(v)) for v in lines[:5])
    more = f" (and {len(lines) - 5} more)" if len(lines) > 5 else ""
    return f"line{'s' if len(lines) > 1 else ''} {shown}{more}"


def read_recording(path: str | Path, layout: Layout) -> Recording:
    """Read and check a recording of `layout` (columns: module docstring).

    Raises:
        FormatError: a missing or unreadable file; missing, extra or duplicate
            columns; a value that is not a number; non-finite values or
            saturated readings (the message names the lines); times that do not
            increase; segment numbers that are not integers.
    """
    path = Path(path)
    where = str(path)
    text = read_text(path, missing="no such recording file", unreadable="cannot read recording")
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise FormatError("empty recording (no header)", where=where)
    names = [c.strip() for c in lines[0].split(",")]
    expected = recording_columns(layout)
    _check_header(names, expected, layout, where)
    body = [(n + 1, line) for n, line in enumerate(lines) if n > 0 and line.strip()]
    if not body:
        raise FormatError("the recording has no samples", where=where)
    data = _parse_body(body, names, where)
    line_no = np.array([n for n, _ in body])
    columns = {name: data[:, i] for i, name in enumerate(names)}
    for name in names:
        bad = ~np.isfinite(columns[name])
        if bad.any():
            raise FormatError(f"column {name}: non-finite values at {_rows(line_no[bad])}", where=where)
    readings = np.column_stack([columns[c] for c in expected[len(RECORDING_COLUMNS):]])
    _check_saturation(readings, expected, line_no, where)
    t = columns["t"]
    back = np.flatnonzero(np.diff(t) <= 0)
    if len(back):
        raise FormatError(f"column t: times must increase strictly ({_rows(line_no[back + 1])})", where=where)
    segment = columns["segment"]
    if np.any(segment != np.round(segment)) or np.any(segment < -1):
        bad = (segment != np.round(segment)) | (segment < -1)
        raise FormatError(
            f"column segment: must be -1 or a whole number >= 0 ({_rows(line_no[bad])})", where=where
        )
    return Recording(
        t=t, segment=segment.astype(np.int64), command=columns["command"], readings=readings,
        source=where,
    )


def _check_header(names: list[str], expected: tuple[str, ...], layout: Layout, where: str) -> None:
    """Refuse missing, unexpected or duplicate columns (the message names them)."""
    missing = [c for c in expected if c not in names]
    extra = [c for c in names if c not in expected]
    if missing:
        raise FormatError(
            f"missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
            f"(a recording of {layout.name} has {', '.join(expected)})",
            where=f"{where}:1",
        )
    if extra:
        raise FormatError(
            f"unexpected column{'s' if len(extra) > 1 else ''} {', '.join(extra)} "
            f"(layout {layout.name} has no such element)",
            where=f"{where}:1",
        )
    if len(set(names)) != len(names):
        raise FormatError("duplicate column name", where=f"{where}:1")


def _parse_body(body: list[tuple[int, str]], names: list[str], where: str) -> np.ndarray:
    """The ``(T, columns)`` numbers of the ``(line number, line)`` rows of `body`.

    NumPy parses the whole body at once; only when it fails are the lines read
    one by one, to name the first bad one.
    """
    try:
        data = np.loadtxt(io.StringIO("\n".join(line for _, line in body)), delimiter=",", ndmin=2)
    except ValueError:
        data = None
    if data is None or data.shape[1] != len(names):
        for n, line in body:
            parse_row(line.split(","), names, f"{where}:{n}")
        raise FormatError("cannot parse the recording", where=where)
    return data


def _check_saturation(readings: np.ndarray, expected: tuple[str, ...], line_no: np.ndarray,
                      where: str) -> None:
    """Refuse readings at the ADXL345's clip, naming the lines and the first column."""
    saturated = np.abs(readings) >= SATURATION_MPS2 * (1 - 1e-9)
    if saturated.any():
        rows = np.flatnonzero(saturated.any(axis=1))
        col = expected[len(RECORDING_COLUMNS) + int(np.flatnonzero(saturated[rows[0]])[0])]
        raise FormatError(
            f"saturated readings (|a| >= {SATURATION_MPS2:.4g} m/s^2, the ADXL345's 16 g clip) "
            f"at {_rows(line_no[rows])}, first in column {col}; repeat those poses or spins "
            "more gently",
            where=where,
        )
