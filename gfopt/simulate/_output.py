"""Writing a run: the CSV table, the summary text and a figure."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from gfopt._atomic import write_text_atomic
from gfopt.errors import GfoptError
from gfopt.export.plot import save_figure
from gfopt.simulate._estimate import Estimate
from gfopt.simulate._run import Run

__all__ = [
    "check_plot_path",
    "format_summary",
    "plot_run",
    "run_columns",
    "summary_record",
    "write_run_csv",
]

PLOT_FORMATS = ("png", "pdf", "svg")


def check_plot_path(path: str | Path) -> str:
    """The figure format of `path` (its suffix); raises GfoptError for any other suffix."""
    fmt = Path(path).suffix.lower().lstrip(".")
    if fmt not in PLOT_FORMATS:
        raise GfoptError("plot file must end in .png, .pdf or .svg", where=str(path))
    return fmt


def run_columns(run: Run, est: Estimate) -> dict[str, np.ndarray]:
    """The run as named columns, one row per sample.

    ``t``; ``{w,wdot,p}_{x,y,z}_{true,est}``; the scenario's reference signals
    (``tachometer``, ``command``); each element's reading ``a_<id>`` (m/s^2)
    and, when quantised, its count ``n_<id>``.
    """
    cols: dict[str, np.ndarray] = {"t": run.t}
    for name, truth, value in (
        ("w", run.w_true, est.w),
        ("wdot", run.wdot_true, est.wdot),
        ("p", run.p_true, est.p),
    ):
        for kind, arr in (("true", truth), ("est", value)):
            for j, axis in enumerate("xyz"):
                cols[f"{name}_{axis}_{kind}"] = np.asarray(arr)[:, j]
    for key, value in run.reference.items():
        cols[key] = value
    for i, sensor in enumerate(run.layout.ids):
        cols[f"a_{sensor}"] = run.readings[:, i]
    if run.counts is not None:
        for i, sensor in enumerate(run.layout.ids):
            cols[f"n_{sensor}"] = run.counts[:, i]
    return cols


def write_run_csv(run: Run, est: Estimate, path: str | Path) -> None:
    """Write :func:`run_columns` to `path` as CSV (atomically)."""
    cols = run_columns(run, est)
    names = list(cols)
    table = np.column_stack([np.asarray(cols[n], dtype=np.float64) for n in names])
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    integer = [n.startswith("n_") for n in names]
    fmt = ["%d" if i else "%.10g" for i in integer]
    np.savetxt(buf, table, fmt=fmt, delimiter=",")
    write_text_atomic(path, buf.getvalue())  # an unwritable path is a GfoptError naming it


def _model_label(model) -> str:
    from gfopt.simulate._sensor import ADXL345_LSB

    if model.is_ideal:
        return "ideal sensors"
    return "ADXL345 model" if model.lsb == ADXL345_LSB else "MIMU4444 accelerometer model"


def format_summary(run: Run, est: Estimate, summary: dict[str, dict[str, float]]) -> str:
    """A plain-text table of RMS and maximum error per component."""
    units = {"wdot": "rad/s^2", "w": "rad/s", "p": "m/s^2"}
    lines = [
        (
            f"{run.layout.name}: {run.scenario}, {run.t[-1]:g} s at {run.rate_hz:g} Hz, "
            f"{run.layout.n_sensors} signals, seed {run.seed}, "
            f"{_model_label(run.sensor_model)}, "
            f"estimator {est.estimator}"
        ),
        f"{'quantity':<10}{'unit':<10}{'rms error':>14}{'max error':>14}",
    ]
    for key, v in summary.items():
        unit = units[key.rsplit("_", 1)[0]]
        lines.append(f"{key:<10}{unit:<10}{v['rms']:>14.4e}{v['max']:>14.4e}")
    bad = ~np.all(np.isfinite(est.w), axis=1) | (np.max(np.abs(est.w), axis=1) > 1e6)
    if bad.any():
        lines.append(
            f"warning: the rate estimate diverged at t = {run.t[np.argmax(bad)]:g} s "
            "(the recursion's error dynamics are unstable for this layout and motion)"
        )
    return "\n".join(lines)


def summary_record(
    run: Run, est: Estimate, summary: dict[str, dict[str, float]], calibration: str = "none"
) -> dict:
    """The error summary as one JSON-ready object, SI units.

    ``{"rms": {"wdot": [x, y, z], "w": [...], "p": [...]}, "max": {...}, "units": {...},
    "layout", "scenario", "estimator", "seed", "unit_seed", "calibration", "duration_s",
    "rate_hz", "diverged"}``.
    """
    record: dict = {"rms": {}, "max": {}}
    for stat in ("rms", "max"):
        for name in ("wdot", "w", "p"):
            record[stat][name] = [summary[f"{name}_{axis}"][stat] for axis in "xyz"]
    bad = ~np.all(np.isfinite(est.w), axis=1) | (np.max(np.abs(est.w), axis=1) > 1e6)
    record.update(
        units={"wdot": "rad/s^2", "w": "rad/s", "p": "m/s^2"},
        layout=run.layout.name,
        scenario=run.scenario,
        estimator=est.estimator,
        seed=run.seed,
        unit_seed=run.unit_seed,
        calibration=calibration,
        duration_s=float(run.t[-1]),
        rate_hz=run.rate_hz,
        diverged=bool(bad.any()),
    )
    return record


def plot_run(run: Run, est: Estimate, path: str | Path) -> None:
    """A 3 x 3 figure: w, wdot and p (rows) per axis (columns), truth and estimate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    check_plot_path(path)
    fig, axes = plt.subplots(3, 3, figsize=(11, 7), sharex=True)
    rows = (
        ("w", "rad/s", run.w_true, est.w),
        ("wdot", "rad/s$^2$", run.wdot_true, est.wdot),
        ("p", "m/s$^2$", run.p_true, est.p),
    )
    for r, (name, unit, truth, value) in enumerate(rows):
        for j, axis in enumerate("xyz"):
            ax = axes[r, j]
            ax.plot(run.t, value[:, j], lw=0.8, label="estimate")
            ax.plot(run.t, truth[:, j], lw=1.0, ls="--", color="k", label="truth")
            ax.set_title(f"{name}_{axis} ({unit})", fontsize=9)
            if r == 2:
                ax.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{run.layout.name}: {run.scenario}, estimator {est.estimator}", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
