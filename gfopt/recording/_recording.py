"""The :class:`Recording` type: many channels of one rigid board over time, in SI units.

Every consumer (calibration, estimation, the CLI) takes a Recording; only the
format plugins (:mod:`gfopt.recording._mimu`, ``_csv``, ``_hdf5``) parse files.
Samples are never invented: a packet the board did not deliver is counted in
``dropped`` at the next sample that did arrive, and a reading at the sensor's
clip is kept and flagged in ``clipped``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gfopt.errors import FormatError

__all__ = ["ACCELEROMETER", "GYRO", "KINDS", "UNITS", "Recording"]

ACCELEROMETER = "accelerometer"
GYRO = "gyro"
#: The kinds of element a recording may hold, as in :attr:`gfopt.layout.Layout.kinds`.
KINDS = (ACCELEROMETER, GYRO)
#: The SI unit of each kind's reading.
UNITS = {ACCELEROMETER: "m/s^2", GYRO: "rad/s"}


def _frozen(array: Any, dtype: Any) -> np.ndarray:
    out = np.array(array, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class Recording:
    """A recording of a board: one column per element, one row per sample that arrived.

    Attributes:
        t: ``(T,)`` seconds from the first sample, strictly increasing.
        ids: ``(N,)`` element ids, one per column (the layout's ids when a
            layout was given to the reader).
        kinds: ``(N,)`` ``"accelerometer"`` or ``"gyro"`` per column.
        readings: ``(T, N)`` float64, what each element reports along its own
            sensing direction: m/s^2 for accelerometers, rad/s for gyros.
        clipped: ``(T, N)`` bool, the reading is at the element's clip level
            (``full_scale``) and says only "at least this much".
        dropped: ``(T,)`` int, samples the board did not deliver just before
            this one (``0`` almost everywhere).
        full_scale: ``(N,)`` the clip level of each element, SI (``inf`` when
            not known).
        segment: ``(T,)`` int or ``None``: the pose or table spin a sample
            belongs to, ``-1`` outside (rate-table recordings only).
        command: ``(T,)`` rad/s or ``None``: the rate table's commanded rate.
        source: where the recording came from (a file name or ``"simulation"``).
        format: the format it was read from (``"mimu"``, ``"csv"``, ``"hdf5"``,
            ``"simulation"``).
        meta: what the reader counted (packets, bad checksums, resyncs,
            timestamp wraps, ...); JSON-serialisable values.
        annotations: intervals marked beside the data (``"static_intervals"``,
            ``"dynamic_phase"``; see :func:`gfopt.recording.annotate`).

    Raises:
        FormatError: arrays of inconsistent shapes, an unknown kind, duplicate
            ids, non-finite times or readings, or times that do not increase.
    """

    t: np.ndarray
    ids: tuple[str, ...]
    kinds: tuple[str, ...]
    readings: np.ndarray
    clipped: np.ndarray | None = None
    dropped: np.ndarray | None = None
    full_scale: np.ndarray | None = None
    segment: np.ndarray | None = None
    command: np.ndarray | None = None
    source: str = "simulation"
    format: str = "simulation"
    meta: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    annotations: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        where = str(self.source)
        ids = tuple(str(i) for i in self.ids)
        kinds = (
            tuple(str(k) for k in self.kinds) if len(self.kinds) else (ACCELEROMETER,) * len(ids)
        )
        t = np.asarray(self.t, dtype=np.float64)
        readings = np.asarray(self.readings, dtype=np.float64)
        n = len(ids)
        if t.ndim != 1 or len(t) == 0:
            raise FormatError("a recording needs at least one sample (t must be 1-D)", where=where)
        if readings.shape != (len(t), n):
            raise FormatError(
                f"readings have shape {readings.shape}, expected ({len(t)}, {n})", where=where
            )
        if len(kinds) != n:
            raise FormatError(f"{len(kinds)} kinds for {n} columns", where=where)
        bad = sorted(set(kinds) - set(KINDS))
        if bad:
            raise FormatError(
                f"unknown element kind {bad[0]!r} (expected one of {', '.join(KINDS)})", where=where
            )
        if len(set(ids)) != n:
            dup = next(i for i in ids if ids.count(i) > 1)
            raise FormatError(f"duplicate element id {dup!r}", where=where)
        if not np.all(np.isfinite(t)):
            raise FormatError("non-finite time", where=where)
        back = np.flatnonzero(np.diff(t) <= 0)
        if len(back):
            raise FormatError(
                f"times must increase strictly (sample {int(back[0]) + 1})", where=where
            )
        if not np.all(np.isfinite(readings)):
            row, col = np.argwhere(~np.isfinite(readings))[0]
            raise FormatError(
                f"non-finite reading at sample {row}, element {ids[col]}", where=where
            )
        full_scale = (
            np.full(n, np.inf)
            if self.full_scale is None
            else np.asarray(self.full_scale, dtype=np.float64)
        )
        if full_scale.shape != (n,) or np.any(~(full_scale > 0)):
            raise FormatError("full_scale must be one positive value per column", where=where)
        clipped = (
            np.abs(readings) >= full_scale * (1 - 1e-9)
            if self.clipped is None
            else np.asarray(self.clipped, dtype=bool)
        )
        dropped = (
            np.zeros(len(t), np.int64)
            if self.dropped is None
            else np.asarray(self.dropped, dtype=np.int64)
        )
        if clipped.shape != readings.shape:
            raise FormatError(
                f"clipped has shape {clipped.shape}, expected {readings.shape}", where=where
            )
        if dropped.shape != t.shape or np.any(dropped < 0):
            raise FormatError("dropped must be one count >= 0 per sample", where=where)
        for name in ("segment", "command"):
            value = getattr(self, name)
            if value is not None:
                arr = np.asarray(value, dtype=np.int64 if name == "segment" else np.float64)
                if arr.shape != t.shape:
                    raise FormatError(
                        f"{name} has shape {arr.shape}, expected {t.shape}", where=where
                    )
                object.__setattr__(self, name, _frozen(arr, arr.dtype))
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "kinds", kinds)
        object.__setattr__(self, "t", _frozen(t, np.float64))
        object.__setattr__(self, "readings", _frozen(readings, np.float64))
        object.__setattr__(self, "clipped", _frozen(clipped, bool))
        object.__setattr__(self, "dropped", _frozen(dropped, np.int64))
        object.__setattr__(self, "full_scale", _frozen(full_scale, np.float64))
        object.__setattr__(self, "source", where)
        object.__setattr__(self, "format", str(self.format))
        object.__setattr__(self, "meta", dict(self.meta))
        object.__setattr__(self, "annotations", dict(self.annotations))

    # -- facts ----------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        """Number of samples that arrived, T."""
        return len(self.t)

    @property
    def n_channels(self) -> int:
        """Number of columns (elements), N."""
        return len(self.ids)

    @property
    def rate_hz(self) -> float:
        """The sampling rate, from the median interval between consecutive samples."""
        if self.n_samples < 2:
            raise FormatError("one sample has no sampling rate", where=self.source)
        return float(1.0 / np.median(np.diff(self.t)))

    @property
    def duration_s(self) -> float:
        """Time from the first sample to the last, s."""
        return float(self.t[-1] - self.t[0])

    @property
    def units(self) -> tuple[str, ...]:
        """The SI unit of each column."""
        return tuple(UNITS[k] for k in self.kinds)

    @property
    def accelerometer_indices(self) -> tuple[int, ...]:
        """Columns that are accelerometers, in order."""
        return tuple(i for i, k in enumerate(self.kinds) if k == ACCELEROMETER)

    @property
    def gyro_indices(self) -> tuple[int, ...]:
        """Columns that are gyros, in order."""
        return tuple(i for i, k in enumerate(self.kinds) if k == GYRO)

    @property
    def has_gyros(self) -> bool:
        """True when any column is a gyro."""
        return GYRO in self.kinds

    @property
    def n_dropped(self) -> int:
        """Samples the board did not deliver, in all."""
        return int(self.dropped.sum())

    def index(self, element_id: str) -> int:
        """The column of `element_id`."""
        try:
            return self.ids.index(element_id)
        except ValueError:
            raise FormatError(
                f"no element {element_id!r} in the recording", where=self.source
            ) from None

    # -- views ------------------------------------------------------------------
    def replace(self, **changes: Any) -> Recording:
        """A copy with some fields changed, checked again."""
        return dataclasses.replace(self, **changes)

    def with_annotations(self, **annotations: Any) -> Recording:
        """A copy with `annotations` added to (or replacing) the existing ones."""
        return self.replace(annotations={**self.annotations, **annotations})

    def columns(self, indices: Sequence[int]) -> Recording:
        """A recording of the columns `indices` only, in that order."""
        idx = np.asarray(list(indices), dtype=np.int64)
        assert self.clipped is not None and self.full_scale is not None  # set by __post_init__
        return self.replace(
            ids=tuple(self.ids[i] for i in idx),
            kinds=tuple(self.kinds[i] for i in idx),
            readings=self.readings[:, idx],
            clipped=self.clipped[:, idx],
            full_scale=self.full_scale[idx],
        )

    def accelerometers(self) -> Recording:
        """The accelerometer columns only."""
        return self.columns(self.accelerometer_indices)

    def gyros(self) -> Recording:
        """The gyro columns only."""
        return self.columns(self.gyro_indices)

    def slice(self, start: int | None = None, stop: int | None = None) -> Recording:
        """Samples ``start:stop`` (times keep their origin; annotations are not carried)."""
        sl = slice(start, stop)
        assert self.clipped is not None and self.dropped is not None  # set by __post_init__
        return self.replace(
            t=self.t[sl],
            readings=self.readings[sl],
            clipped=self.clipped[sl],
            dropped=self.dropped[sl],
            segment=None if self.segment is None else self.segment[sl],
            command=None if self.command is None else self.command[sl],
            annotations={},
        )

    def select(self, layout) -> Recording:
        """The columns of `layout`'s elements, in the layout's order.

        Raises:
            FormatError: one line naming the element ids the recording lacks, or
                an element whose kind in the layout differs from the recording's.
        """
        missing = [i for i in layout.ids if i not in self.ids]
        if missing:
            shown = ", ".join(missing[:6]) + (
                f" (and {len(missing) - 6} more)" if len(missing) > 6 else ""
            )
            raise FormatError(
                f"the recording has no column for element{'s' if len(missing) > 1 else ''} {shown} "
                f"of layout {layout.name}",
                where=self.source,
            )
        idx = [self.ids.index(i) for i in layout.ids]
        layout_kinds = tuple(getattr(layout, "kinds", ()) or (ACCELEROMETER,) * layout.n_sensors)
        for element, col, kind in zip(layout.ids, idx, layout_kinds):
            if self.kinds[col] != kind:
                raise FormatError(
                    f"element {element} is a {kind} in layout {layout.name} but a "
                    f"{self.kinds[col]} in the recording",
                    where=self.source,
                )
        return self.columns(idx)

    def summary(self) -> dict[str, Any]:
        """Duration, rate, counts and clipped samples per channel (JSON-serialisable)."""
        clipped = self.clipped.sum(axis=0)
        return {
            "source": self.source,
            "format": self.format,
            "samples": self.n_samples,
            "channels": self.n_channels,
            "accelerometers": len(self.accelerometer_indices),
            "gyros": len(self.gyro_indices),
            "duration_s": self.duration_s,
            "rate_hz": self.rate_hz if self.n_samples > 1 else None,
            "dropped": self.n_dropped,
            "clipped_samples": {i: int(c) for i, c in zip(self.ids, clipped)},
            "samples_with_clipping": int(self.clipped.any(axis=1).sum()),
            "meta": dict(self.meta),
        }

    def __repr__(self) -> str:
        return (
            f"Recording(source={self.source!r}, format={self.format!r}, samples={self.n_samples}, "
            f"accelerometers={len(self.accelerometer_indices)}, gyros={len(self.gyro_indices)})"
        )
