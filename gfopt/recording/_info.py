"""What ``gfopt recording info`` reports: counts, clipping and static intervals of a recording."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gfopt.recording._recording import Recording
from gfopt.recording._static import DEFAULT_STATIC, find_dynamic_phase, find_static_intervals

__all__ = ["format_info", "recording_info"]

_COUNTS = (
    "packets",
    "dropped_packets",
    "drop_events",
    "bad_checksums",
    "resyncs",
    "skipped_bytes",
    "timestamp_wraps",
    "duplicate_packets",
    "leading_bytes",
    "trailing_bytes",
    "truncated_last_packet",
)


def recording_info(recording: Recording, *, layout=None, **thresholds: float) -> dict[str, Any]:
    """Duration, rate, reader counts, clipped samples per channel, static intervals, dynamic phase.

    Args:
        thresholds: any of :data:`gfopt.recording.DEFAULT_STATIC`.
    """
    options = {**DEFAULT_STATIC, **thresholds}
    common = {k: options[k] for k in ("window_s", "acc_threshold", "gyro_threshold")}
    intervals = find_static_intervals(
        recording, layout=layout, min_duration_s=options["min_duration_s"], **common
    )
    phase = find_dynamic_phase(recording, min_dynamic_s=options["min_dynamic_s"], **common)
    info = recording.summary()
    info["static_thresholds"] = options
    info["static_intervals"] = [iv.to_dict() for iv in intervals]
    info["dynamic_phase"] = None if phase is None else phase.to_dict()
    return info


def _deg(v: float | None) -> str:
    return "-" if v is None else f"{math.degrees(v):.3g}"


def format_info(info: dict[str, Any]) -> str:
    """The text report of :func:`recording_info`."""
    meta = info["meta"]
    rate = info["rate_hz"]
    lines = [
        f"{info['source']}: {info['format']}, {info['samples']} samples, {info['channels']} channels "
        f"({info['accelerometers']} accelerometers, {info['gyros']} gyros)",
        f"duration {info['duration_s']:.2f} s, rate {rate:.3f} Hz (median interval {1e3 / rate:.3f} ms)"
        if rate
        else f"duration {info['duration_s']:.2f} s",
    ]
    counts = [f"{k.replace('_', ' ')} {meta[k]}" for k in _COUNTS if k in meta]
    if "dropped_packets" not in meta:
        counts.insert(0, f"dropped samples {info['dropped']}")
    lines.append(", ".join(counts))
    clipped = info["clipped_samples"]
    lines.append(
        f"clipped samples per channel ({info['samples_with_clipping']} samples with any clipping):"
    )
    items = [f"{k} {v}" for k, v in clipped.items()]
    for i in range(0, len(items), 6):
        lines.append("  " + ", ".join(items[i : i + 6]))
    th = info["static_thresholds"]
    has_gyros = info["gyros"] > 0
    lines.append(
        f"static intervals: {len(info['static_intervals'])} (window {th['window_s']:g} s, accelerometer "
        f"spread < {th['acc_threshold']:g} m/s^2"
        + (f", gyro rate < {th['gyro_threshold']:g} rad/s" if has_gyros else "")
        + f", at least {th['min_duration_s']:g} s)"
    )
    if info["static_intervals"]:
        lines.append(
            f"  {'#':>3} {'start':>7} {'stop':>7} {'t0 (s)':>8} {'t1 (s)':>8} {'len (s)':>7} "
            f"{'spread (mg)':>11} {'gyro (deg/s)':>12}  direction"
        )
    for n, iv in enumerate(info["static_intervals"], start=1):
        d = "-" if iv["direction"] is None else " ".join(f"{v:+.3f}" for v in iv["direction"])
        lines.append(
            f"  {n:>3} {iv['start']:>7} {iv['stop']:>7} {iv['t_start']:>8.2f} {iv['t_stop']:>8.2f} "
            f"{iv['duration_s']:>7.2f} {iv['acc_std'] / 9.80665e-3:>11.2f} {_deg(iv['gyro_rate']):>12}  {d}"
        )
    ph = info["dynamic_phase"]
    if ph is None:
        lines.append(f"dynamic phase: none (no moving part of at least {th['min_dynamic_s']:g} s)")
    else:
        peak = (
            ""
            if ph["peak_gyro"] is None
            else f", peak gyro {np.degrees(ph['peak_gyro']):.0f} deg/s"
        )
        lines.append(
            f"dynamic phase: samples {ph['start']}-{ph['stop']}, {ph['t_start']:.2f}-{ph['t_stop']:.2f} s "
            f"({ph['duration_s']:.1f} s){peak}, {ph['clipped_samples']} samples with clipping"
        )
    return "\n".join(lines)
