"""EST.csv: one row per kept sample; and the run's summary."""

from __future__ import annotations

import numpy as np

from gfopt._atomic import atomic_open

__all__ = ["ESTIMATE_COLUMNS", "estimate_summary", "write_estimates"]

_AX = ("x", "y", "z")
#: Columns of EST.csv, in order (SI units, board axes).
ESTIMATE_COLUMNS = (
    "sample", "t",
    *(f"w_{a}" for a in _AX), *(f"wdot_{a}" for a in _AX), *(f"p_{a}" for a in _AX),
    *(f"sigma_w_{a}" for a in _AX), *(f"sigma_wdot_{a}" for a in _AX), *(f"sigma_p_{a}" for a in _AX),
)  # fmt: skip


def write_estimates(estimates, path) -> None:
    """Write EST.csv atomically: header ``ESTIMATE_COLUMNS``, floats to 17 significant digits."""
    data = np.column_stack([
        estimates.t, estimates.w, estimates.wdot, estimates.p,
        estimates.w_sigma, estimates.wdot_sigma, estimates.p_sigma,
    ])  # fmt: skip
    with atomic_open(path, "w") as fh:
        fh.write(",".join(ESTIMATE_COLUMNS) + "\n")
        for k, row in zip(estimates.sample, data):
            fh.write(f"{int(k)}," + ",".join(f"{v:.17g}" for v in row) + "\n")


def estimate_summary(
    estimates, comparison: dict | None = None, reference_quality: dict | None = None
) -> dict:
    """What ``gfopt estimate --json`` prints: counts, the estimator, and the comparison if any."""
    info = dict(estimates.info)
    out = {
        "estimator": estimates.estimator,
        "use_gyros": estimates.use_gyros,
        "samples": int(info.pop("samples", estimates.n_kept)),
        "kept": estimates.n_kept,
        "duration_s": float(estimates.t[-1] - estimates.t[0]) if estimates.n_kept else 0.0,
        "rms_w_dps": float(np.degrees(np.sqrt(np.mean(np.sum(estimates.w**2, axis=1))))),
        "median_sigma_w_dps": float(
            np.degrees(np.median(np.linalg.norm(estimates.w_sigma, axis=1)))
        ),
    }
    info.pop("noise_std", None)
    out.update(info)
    if comparison is not None:
        out["against_gyro_reference"] = comparison
    if reference_quality is not None:
        out["gyro_reference_quality"] = reference_quality
    return out
