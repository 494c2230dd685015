"""The gyro reference of a board with gyros, and an estimate's error against it.

Reference: the least-squares rate of all gyro elements with their nominal
directions (for a board of orthonormal gyro triads, the mean of the triads'
rates in board axes), each gyro's bias its mean over the static intervals of
the same recording.  Its own quality is reported beside it: the spread of the
chips' rates about the mean and each chip's scale relative to the mean.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gfopt.errors import GfoptError
from gfopt.layout import Layout

__all__ = ["GyroReference", "compare_to_reference", "gyro_reference"]

DEG = np.pi / 180.0


@dataclasses.dataclass(frozen=True)
class GyroReference:
    """Board rate from the gyros, per sample.

    Attributes:
        w: ``(T, 3)`` rad/s, board axes.
        clipped: ``(T,)`` some gyro reading of the sample is clipped.
        axis_clipped: ``(T, 3)`` a gyro along that board axis is clipped.
        axis_sign: ``(T, 3)`` sign of the clipped readings along that axis (0 where none).
        bias: ``(Ng,)`` rad/s, from the static intervals.
        chip_w: ``(C, T, 3)`` the rate of each gyro chip (triad), board axes.
        full_scale: the gyros' clip level, rad/s.
    """

    w: np.ndarray
    clipped: np.ndarray
    axis_clipped: np.ndarray
    axis_sign: np.ndarray
    bias: np.ndarray
    chip_w: np.ndarray
    full_scale: float

    def quality(self, min_rate: float = 300 * DEG) -> dict:
        """Spread of the chips about the mean (deg/s rms) and each chip's scale vs the mean (%)."""
        sel = (~self.clipped) & (np.linalg.norm(self.w, axis=1) > min_rate)
        if not sel.any() or len(self.chip_w) < 2:
            return {"samples": int(sel.sum())}
        d = self.chip_w[:, sel] - self.w[sel][None]
        spread = float(np.sqrt(np.mean(np.sum(d**2, axis=2))) / DEG)
        ref = self.w[sel]
        scale = [float(100 * (np.sum(c[sel] * ref) / np.sum(ref * ref) - 1)) for c in self.chip_w]
        return {
            "samples": int(sel.sum()),
            "chip_spread_dps_rms": spread,
            "chip_spread_percent": float(
                100 * spread * DEG / np.sqrt(np.mean(np.sum(ref**2, axis=1)))
            ),
            "chip_scale_vs_mean_percent": scale,
        }


def gyro_reference(layout: Layout, recording, *, intervals=None) -> GyroReference:
    """The gyro reference of `recording` (module docstring).

    Args:
        intervals: static intervals (``start``/``stop`` sample indices); default
            :func:`gfopt.recording.find_static_intervals` of the recording.

    Raises:
        GfoptError: the layout has no gyros, or the recording no static interval.
    """
    from gfopt.estimate._estimate import _columns

    if not layout.has_gyros:
        raise GfoptError(f"layout {layout.name} has no gyros: no gyro reference", where="reference")
    cols = _columns(layout, recording)
    gi = np.asarray(layout.gyro_indices)
    y = np.asarray(recording.readings)[:, cols[gi]]
    clip = np.asarray(recording.clipped)[:, cols[gi]]
    if intervals is None:
        from gfopt.recording import find_static_intervals

        intervals = find_static_intervals(recording)
    spans = [
        (
            int(getattr(iv, "start", iv[0] if isinstance(iv, tuple) else 0)),
            int(getattr(iv, "stop", iv[1] if isinstance(iv, tuple) else 0)),
        )
        for iv in intervals
    ]
    idx = np.concatenate([np.arange(a, b) for a, b in spans]) if spans else np.zeros(0, int)
    if not len(idx):
        raise GfoptError(
            "no static interval: the gyro biases cannot be found",
            where=f"recording {recording.source}",
        )
    bias = y[idx].mean(axis=0)
    th = np.asarray(layout.directions)[gi]
    yc = y - bias
    w = np.linalg.solve(th.T @ th, th.T @ yc.T).T
    chips = [layout.chips[i] for i in gi]
    names = sorted({c for c in chips if c is not None})
    chip_w = []
    for c in names:
        m = np.array([k == c for k in chips])
        if m.sum() == 3:
            chip_w.append(np.linalg.solve(th[m], yc[:, m].T).T)
    axis = np.abs(th) > 0.9  # (Ng, 3) gyro g lies along board axis j
    axis_clipped = (clip.astype(float) @ axis.astype(float)) > 0
    signed = np.where(clip, np.sign(y), 0.0) @ np.where(axis, np.sign(th), 0.0)
    fs = np.asarray(recording.full_scale)[cols[gi]]
    return GyroReference(
        w=w, clipped=np.asarray(clip.any(axis=1)), axis_clipped=axis_clipped, axis_sign=np.sign(signed),
        bias=bias, chip_w=np.array(chip_w) if chip_w else np.zeros((0, len(w), 3)),
        full_scale=float(np.min(fs)) if np.all(np.isfinite(fs)) else float("inf"),
    )  # fmt: skip


def compare_to_reference(
    estimates, reference: GyroReference, *, min_rate: float = 300 * DEG, clip_fraction: float = 0.9
) -> dict:
    """An estimate's error against the gyro reference (the issue's measures).

    Returns a dict: ``rms_error_percent`` = RMS |w_est - w_ref| / RMS |w_ref| x 100
    over kept samples with no clipped gyro and |w_ref| > `min_rate`; ``per_axis_percent``;
    ``clip_agreement``: per board axis, the fraction of the samples where that
    axis clips in which the estimate is beyond ``clip_fraction x full_scale``
    with the clipped readings' sign.
    """
    s = np.asarray(estimates.sample)
    wr = reference.w[s]
    sel = (~reference.clipped[s]) & (np.linalg.norm(wr, axis=1) > min_rate)
    out: dict = {"samples_compared": int(sel.sum()), "min_rate_dps": float(min_rate / DEG)}
    if sel.any():
        den = np.sqrt(np.mean(np.sum(wr[sel] ** 2, axis=1)))
        err = estimates.w[sel] - wr[sel]
        out["rms_reference_dps"] = float(den / DEG)
        out["rms_error_dps"] = float(np.sqrt(np.mean(np.sum(err**2, axis=1))) / DEG)
        out["rms_error_percent"] = float(100 * out["rms_error_dps"] * DEG / den)
        out["per_axis_percent"] = [
            float(100 * np.sqrt(np.mean(err[:, j] ** 2)) / den) for j in range(3)
        ]
        rel = np.linalg.norm(err, axis=1) / np.linalg.norm(wr[sel], axis=1)
        out["median_relative_error_percent"] = float(100 * np.median(rel))
    agree: list[float | None] = []
    counts: list[int] = []
    for j in range(3):
        c = reference.axis_clipped[s, j]
        counts.append(int(c.sum()))
        if c.any():
            wj = estimates.w[c, j]
            ok = (np.abs(wj) > clip_fraction * reference.full_scale) & (
                np.sign(wj) == reference.axis_sign[s][c, j]
            )
            agree.append(float(ok.mean()))
        else:
            agree.append(None)
    out["clipped_samples_per_axis"] = counts
    out["clip_agreement"] = agree
    tot = sum(counts)
    out["clip_agreement_all"] = (
        float(sum(a * n for a, n in zip(agree, counts) if a is not None) / tot) if tot else None
    )
    return out
