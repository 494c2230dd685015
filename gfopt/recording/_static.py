"""Static intervals and the dynamic phase of a recording, found from the data alone.

A sample is *still* when, over a window of ``window_s`` centred on it,

* every accelerometer column varies little: its standard deviation is below
  ``acc_threshold`` (m/s^2), and
* where the recording has gyros, the board does not turn: the RMS over the gyro
  columns of the window mean, less each gyro's bias, is below
  ``gyro_threshold`` (rad/s).  The biases are the medians of the gyro readings
  over the samples the accelerometer test alone calls still, so a turn-on bias
  of a few deg/s does not hide or fake a pose.

A *static interval* is a run of still samples at least ``min_duration_s`` long
(a window must fit inside the recording, so the first and last half window are
never still).  The *dynamic phase* is the longest run of samples that are not
still, when it lasts at least ``min_dynamic_s``: in a calibration recording, the
part turned fast by hand.

Defaults (:data:`DEFAULT_STATIC`): 1 s window, 0.25 m/s^2, 0.05 rad/s
(2.9 deg/s), 2 s, 10 s.  On the four MIMU4444 recordings of ``data/mimu4444``
the still accelerometers vary by 0.11-0.14 m/s^2 (the largest of the 24
columns' standard deviations over a pose) and the bias-removed gyro RMS of a
pose is below 0.001 rad/s, while every move between poses (1.3-2.0 s, 40-44
degrees) exceeds 2.3 m/s^2 and 0.41 rad/s.  These defaults find the 20 poses
before the fast part of each recording, plus the rest after it where it lasts
2 s (exp_2: 11 s, exp_3: 2.6 s), and nothing else: 20, 21, 21, 20 intervals.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from gfopt.errors import FormatError
from gfopt.recording._recording import Recording

__all__ = [
    "DEFAULT_STATIC",
    "DynamicPhase",
    "StaticInterval",
    "annotate",
    "find_dynamic_phase",
    "find_static_intervals",
    "stillness",
]

#: The default thresholds of :func:`find_static_intervals` and :func:`find_dynamic_phase`.
DEFAULT_STATIC = {
    "window_s": 1.0,
    "acc_threshold": 0.25,
    "gyro_threshold": 0.05,
    "min_duration_s": 2.0,
    "min_dynamic_s": 10.0,
}


@dataclasses.dataclass(frozen=True)
class StaticInterval:
    """One static pose: samples ``start:stop`` (stop exclusive).

    Attributes:
        t_start, t_stop: times of the first and last sample, s.
        mean: ``(N,)`` mean reading of every column over the interval (SI).
        direction: unit specific-force direction: in board axes when a layout
            was given, else in the axes of the first three accelerometer
            columns (``None`` with fewer than three).
        acc_std: the largest standard deviation of an accelerometer column
            over the interval, m/s^2 (how still).
        gyro_rate: RMS over the gyro columns of the mean reading less the gyro
            bias, rad/s (``None`` without gyros).
    """

    start: int
    stop: int
    t_start: float
    t_stop: float
    mean: tuple[float, ...]
    direction: tuple[float, float, float] | None
    acc_std: float
    gyro_rate: float | None

    @property
    def n_samples(self) -> int:
        return self.stop - self.start

    @property
    def duration_s(self) -> float:
        return self.t_stop - self.t_start

    def to_dict(self) -> dict[str, Any]:
        return {
            "start": self.start,
            "stop": self.stop,
            "t_start": self.t_start,
            "t_stop": self.t_stop,
            "samples": self.n_samples,
            "duration_s": self.duration_s,
            "direction": None if self.direction is None else list(self.direction),
            "acc_std": self.acc_std,
            "gyro_rate": self.gyro_rate,
        }


@dataclasses.dataclass(frozen=True)
class DynamicPhase:
    """The longest moving part: samples ``start:stop``, its peak rate and clipped samples."""

    start: int
    stop: int
    t_start: float
    t_stop: float
    peak_gyro: float | None
    clipped_samples: int

    @property
    def duration_s(self) -> float:
        return self.t_stop - self.t_start

    def to_dict(self) -> dict[str, Any]:
        return {
            "start": self.start,
            "stop": self.stop,
            "t_start": self.t_start,
            "t_stop": self.t_stop,
            "duration_s": self.duration_s,
            "peak_gyro": self.peak_gyro,
            "clipped_samples": self.clipped_samples,
        }


def _window(recording: Recording, window_s: float) -> int:
    if not window_s > 0:
        raise FormatError(f"static window must be > 0 s, got {window_s}", where="--static-window")
    n = max(3, int(round(window_s * recording.rate_hz)))
    return n + 1 - n % 2  # odd, centred


def _moving(x: np.ndarray, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation over centred windows of `w` samples; NaN where none fits."""
    t = len(x)
    out_m = np.full(x.shape, np.nan)
    out_s = np.full(x.shape, np.nan)
    if t < w:
        return out_m, out_s
    centre = x.mean(axis=0)  # sums of centred values keep the variance accurate
    x = x - centre
    c = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    c2 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x * x, axis=0)])
    h = w // 2
    m = (c[w:] - c[:-w]) / w
    v = (c2[w:] - c2[:-w]) / w - m * m
    out_m[h : t - h] = m + centre
    out_s[h : t - h] = np.sqrt(np.maximum(v, 0.0) * w / (w - 1))
    return out_m, out_s


def stillness(
    recording: Recording,
    *,
    window_s: float = DEFAULT_STATIC["window_s"],
    acc_threshold: float = DEFAULT_STATIC["acc_threshold"],
    gyro_threshold: float = DEFAULT_STATIC["gyro_threshold"],
) -> dict[str, np.ndarray]:
    """Per sample: the accelerometer spread, the gyro rate and the still mask (module docstring)."""
    acc = list(recording.accelerometer_indices)
    gyr = list(recording.gyro_indices)
    if not acc:
        raise FormatError(
            "the recording has no accelerometer columns; cannot find static poses",
            where=recording.source,
        )
    for name, value in (("acc_threshold", acc_threshold), ("gyro_threshold", gyro_threshold)):
        if not value > 0:
            raise FormatError(
                f"must be > 0, got {value}", where=f"--static-{name.replace('_', '-')}"
            )
    w = _window(recording, window_s)
    _, sd = _moving(recording.readings[:, acc], w)
    spread = np.max(sd, axis=1)
    still = spread < acc_threshold
    rate = np.full(recording.n_samples, np.nan)
    bias = np.zeros(0)
    if gyr:
        g = recording.readings[:, gyr]
        bias = np.median(g[still], axis=0) if still.any() else np.zeros(len(gyr))
        mean, _ = _moving(g - bias, w)
        rate = np.sqrt(np.mean(mean * mean, axis=1))
        still &= rate < gyro_threshold
    still &= ~recording.clipped.any(axis=1)
    return {"acc_spread": spread, "gyro_rate": rate, "still": still, "gyro_bias": bias, "window": w}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def _direction(recording: Recording, mean: np.ndarray, layout) -> tuple[float, float, float] | None:
    acc = list(recording.accelerometer_indices)
    if layout is not None:
        index = {i: k for k, i in enumerate(layout.ids)}
        cols = [c for c in acc if recording.ids[c] in index]
        if len(cols) < 3:
            return None
        d = np.asarray(layout.directions)[[index[recording.ids[c]] for c in cols]]
        f, *_ = np.linalg.lstsq(d, mean[cols], rcond=None)
    elif len(acc) >= 3:
        f = mean[acc[:3]]
    else:
        return None
    n = np.linalg.norm(f)
    return None if n == 0 else tuple(float(v) for v in f / n)


def find_static_intervals(
    recording: Recording,
    *,
    layout=None,
    window_s: float = DEFAULT_STATIC["window_s"],
    acc_threshold: float = DEFAULT_STATIC["acc_threshold"],
    gyro_threshold: float = DEFAULT_STATIC["gyro_threshold"],
    min_duration_s: float = DEFAULT_STATIC["min_duration_s"],
    min_count: int = 0,
) -> list[StaticInterval]:
    """The static poses of `recording` (module docstring for the test and its defaults).

    Args:
        layout: gives board axes to each interval's specific-force direction.
        min_count: refuse a recording with fewer static intervals than this.

    Raises:
        FormatError: bad thresholds, no accelerometers, or fewer than
            `min_count` intervals (the message gives the thresholds used).
    """
    s = stillness(
        recording, window_s=window_s, acc_threshold=acc_threshold, gyro_threshold=gyro_threshold
    )
    out = []
    acc = list(recording.accelerometer_indices)
    gyr = list(recording.gyro_indices)
    for start, stop in _runs(s["still"]):
        if recording.t[stop - 1] - recording.t[start] < min_duration_s:
            continue
        block = recording.readings[start:stop]
        mean = block.mean(axis=0)
        gyro_rate = None
        if gyr:
            gyro_rate = float(np.sqrt(np.mean((mean[gyr] - s["gyro_bias"]) ** 2)))
        out.append(
            StaticInterval(
                start=start,
                stop=stop,
                t_start=float(recording.t[start]),
                t_stop=float(recording.t[stop - 1]),
                mean=tuple(float(v) for v in mean),
                direction=_direction(recording, mean, layout),
                acc_std=float(np.max(block[:, acc].std(axis=0, ddof=1)))
                if stop - start > 1
                else 0.0,
                gyro_rate=gyro_rate,
            )
        )
    if len(out) < min_count:
        raise FormatError(
            f"found {len(out)} static interval{'s' if len(out) != 1 else ''}, need at least {min_count} "
            f"(window {window_s:g} s, accelerometer spread < {acc_threshold:g} m/s^2"
            + (f", gyro rate < {gyro_threshold:g} rad/s" if gyr else "")
            + f", at least {min_duration_s:g} s; the thresholds can be set)",
            where=recording.source,
        )
    return out


def find_dynamic_phase(
    recording: Recording,
    *,
    window_s: float = DEFAULT_STATIC["window_s"],
    acc_threshold: float = DEFAULT_STATIC["acc_threshold"],
    gyro_threshold: float = DEFAULT_STATIC["gyro_threshold"],
    min_dynamic_s: float = DEFAULT_STATIC["min_dynamic_s"],
    required: bool = False,
) -> DynamicPhase | None:
    """The longest run of moving samples, if it lasts `min_dynamic_s` (else ``None``).

    Raises:
        FormatError: with `required`, a recording without such a run ("no motion").
    """
    s = stillness(
        recording, window_s=window_s, acc_threshold=acc_threshold, gyro_threshold=gyro_threshold
    )
    h = s["window"] // 2
    moving = ~s["still"]
    moving[:h] = False  # the edges are undecided, not moving
    moving[len(moving) - h :] = False
    runs = [
        (a, b) for a, b in _runs(moving) if recording.t[b - 1] - recording.t[a] >= min_dynamic_s
    ]
    if not runs:
        if required:
            raise FormatError(
                f"no motion: no moving part of at least {min_dynamic_s:g} s (window {window_s:g} s, "
                f"accelerometer spread >= {acc_threshold:g} m/s^2)",
                where=recording.source,
            )
        return None
    start, stop = max(runs, key=lambda r: recording.t[r[1] - 1] - recording.t[r[0]])
    gyr = list(recording.gyro_indices)
    peak = None
    if gyr:
        peak = float(np.max(np.abs(recording.readings[start:stop, gyr] - s["gyro_bias"])))
    return DynamicPhase(
        start=start,
        stop=stop,
        t_start=float(recording.t[start]),
        t_stop=float(recording.t[stop - 1]),
        peak_gyro=peak,
        clipped_samples=int(recording.clipped[start:stop].any(axis=1).sum()),
    )


def annotate(recording: Recording, *, layout=None, **thresholds: float) -> Recording:
    """`recording` with ``static_intervals``, ``dynamic_phase`` and ``static_thresholds`` annotations."""
    options = {**DEFAULT_STATIC, **thresholds}
    unknown = set(options) - set(DEFAULT_STATIC)
    if unknown:
        raise TypeError(f"unknown threshold {sorted(unknown)[0]}")
    common = {k: options[k] for k in ("window_s", "acc_threshold", "gyro_threshold")}
    intervals = find_static_intervals(
        recording, layout=layout, min_duration_s=options["min_duration_s"], **common
    )
    phase = find_dynamic_phase(recording, min_dynamic_s=options["min_dynamic_s"], **common)
    return recording.with_annotations(
        static_intervals=[iv.to_dict() for iv in intervals],
        dynamic_phase=None if phase is None else phase.to_dict(),
        static_thresholds=options,
    )
