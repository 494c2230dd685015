"""Calibration of hand-assembled units: does `gfopt calibrate` make them as good as the truth would?

Run:  .venv/bin/python studies/calibration/run.py  [--seeds 20] [--out results/calibration]
(or ``gfopt study calibration``).

For each layout (hm2017-proposed and the search's best 12-element layout) and
each unit seed, a typical hand-assembled unit (50 mg bias, 1 % scale factor,
5 mrad misalignment, 0.3 mm / 3 mrad chip mounting, 5 cm cube) records the
default calibration schedule; `calibrate` fits it from the recording alone;
then the section-5 rotating-table run (30 s, 100 Hz, 60 deg/s, 1 deg tilt) is
estimated three ways: nominal layout (uncalibrated), the fitted calibration,
and the true unit (the oracle).  Also: each parameter's error against its
standard deviation (2-sigma coverage), and the calibrated error against the
recording's length and its number of static poses.  Everything is seeded.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from gfopt import catalogue
from gfopt._atomic import write_text_atomic
from gfopt.calibrate import Calibration, calibrate, gauge_fixed_truth, recording_from_run
from gfopt.crb import cramer_rao_bound
from gfopt.export.plot import save_figure
from gfopt.interchange import read_layout
from gfopt.simulate import SensorModel, estimate, layout_in_metres, simulate
from gfopt.study import provenance
from gfopt.units import mg_to_mps2

LAYOUTS = {
    "hm2017-proposed": lambda: catalogue.load("hm2017-proposed"),
    "best-n12": lambda: read_layout("results/search/best-n12.json"),
}
EDGE = 0.05
#: The issue's typical hand-assembled unit.
UNIT = {
    "bias_std": mg_to_mps2(50.0),
    "scale_factor_std": 10000e-6,
    "misalignment_std_rad": 5e-3,
    "mount_position_std_m": 0.3e-3,
    "mount_angle_std_rad": 3e-3,
}
#: The section-5 rotating-table test (studies/section5).
TABLE = {"rate_dps": 60.0, "tilt_deg": 1.0, "ramp_s": 1.0}
DURATION, RATE = 30.0, 100.0
ESTIMATOR = "recursive"  # the shared definition; equal to `linear` for a decoupled geometry
#: Recording-length sweep: factors on the default hold (8 s) and spin (10 s) times.
LENGTH_FACTORS = (0.25, 0.5, 1.0, 2.0)
POSE_COUNTS = (6, 12, 24)
SWEEP_SEEDS = 5
#: Table rates of the efficiency comparison (augmented estimator against the bound).
EFFICIENCY_RATES_DPS = (15.0, 30.0, 60.0, 120.0, 240.0, 480.0)


def efficiency(layout) -> list[dict]:
    """The augmented estimator's rate error at constant table rate against the one-sample CRB.

    A calibrated (here: error-free) unit with datasheet noise on the 30-s table
    at each rate; the error is taken over the +rate hold (10 % + 1 s to 45 % of
    the run).  The bound is that of one sample at the same rate with the same
    per-element noise; the filter, which also integrates S_w a, can beat it.
    """
    model = SensorModel.adxl345()
    rows = []
    for rate_dps in EFFICIENCY_RATES_DPS:
        run = simulate(
            layout, "rotating-table", DURATION, RATE, 0, model, **{**TABLE, "rate_dps": rate_dps}
        )
        est = estimate(layout, run.readings, RATE, estimator="augmented", noise_std=run.noise_std)
        hold = (run.t >= 0.10 * DURATION + TABLE["ramp_s"]) & (run.t <= 0.45 * DURATION)
        err = est.w[hold] - run.w_true[hold]
        bound = cramer_rao_bound(layout, run.w_true[hold][0], run.noise_std)
        rms = np.sqrt(np.mean(err**2, axis=0))
        rows.append(
            {
                "rate_dps": rate_dps,
                "rms_error_w": [float(v) for v in rms],
                "crb_std_w": [float(v) for v in bound.std_w],
                "ratio": [float(v) for v in rms / bound.std_w],
            }
        )
    return rows


def rate_rms(est, run) -> float:
    """RMS over the run of the norm of the rate error, rad/s."""
    return float(np.sqrt(np.mean(np.sum((est.w - run.w_true) ** 2, axis=1))))


def truth_of(layout, run) -> dict[str, float]:
    truth = gauge_fixed_truth(layout, run.true_positions, run.true_directions)
    for i, sensor in enumerate(layout.ids):
        truth[f"bias[{sensor}]"] = float(run.bias[i])
        truth[f"scale_factor[{sensor}]"] = float(run.scale_factor[i])
    return truth


def one_unit(layout, unit_seed: int, model, **recording) -> dict:
    """Calibrate one unit, then run the table test three ways."""
    rec_run = simulate(
        layout, "calibration", None, RATE, 1000 + unit_seed, model, unit_seed=unit_seed, **recording
    )
    t0 = time.perf_counter()
    fit = calibrate(layout, recording_from_run(rec_run))
    fit_s = time.perf_counter() - t0
    truth = truth_of(layout, rec_run)
    z = {n: (fit.estimate[k] - truth[n]) / fit.std[k] for k, n in enumerate(fit.names)}
    table = simulate(
        layout,
        "rotating-table",
        DURATION,
        RATE,
        2000 + unit_seed,
        model,
        unit_seed=unit_seed,
        **TABLE,
    )
    rms = {}
    for name, cal in (
        ("uncalibrated", None),
        ("calibrated", fit.calibration),
        ("oracle", Calibration.exact(table)),
    ):
        est = estimate(layout, table.readings, RATE, estimator=ESTIMATOR, calibration=cal)
        rms[name] = rate_rms(est, table)
    return {
        "unit_seed": unit_seed,
        "recording_s": float(rec_run.t[-1]),
        "static_poses": fit.static_poses,
        "spins": fit.spins,
        "converged": fit.converged,
        "steps": fit.steps,
        "reduced_chi2": fit.reduced_chi2,
        "fit_s": fit_s,
        "rate_rms": rms,
        "z": z,
        "undetermined": list(fit.undetermined),
    }


def kind(name: str) -> str:
    return name.split("[")[0]


def coverage(units: list[dict]) -> dict[str, dict[str, float]]:
    by_kind: dict[str, list[float]] = {}
    for u in units:
        for name, z in u["z"].items():
            by_kind.setdefault(kind(name), []).append(z)
    out = {}
    for k, zs in by_kind.items():
        zs = np.array(zs)
        out[k] = {
            "n": int(len(zs)),
            "within_2sigma": float(np.mean(np.abs(zs) < 2)),
            "rms_z": float(np.sqrt(np.mean(zs**2))),
        }
    return out


def aggregate(units: list[dict]) -> dict[str, float]:
    """RMS over seeds of each run's RMS rate error, and the calibrated/oracle ratios."""
    out = {}
    for name in ("uncalibrated", "calibrated", "oracle"):
        v = np.array([u["rate_rms"][name] for u in units])
        out[f"{name}_rms"] = float(np.sqrt(np.mean(v**2)))
        out[f"{name}_median"] = float(np.median(v))
    ratios = np.array([u["rate_rms"]["calibrated"] / u["rate_rms"]["oracle"] for u in units])
    out["ratio_of_rms"] = out["calibrated_rms"] / out["oracle_rms"]
    out["ratio_median"] = float(np.median(ratios))
    out["ratio_max"] = float(np.max(ratios))
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="unit seeds per layout (>= 10)")
    parser.add_argument("--out", type=Path, default=Path("results/calibration"))
    args = parser.parse_args(argv)
    record = provenance.start(argv)
    out: Path = args.out
    model = SensorModel.adxl345(**UNIT)
    summary: dict = {
        "unit": UNIT,
        "table": TABLE,
        "duration_s": DURATION,
        "rate_hz": RATE,
        "estimator": ESTIMATOR,
        "edge_m": EDGE,
        "layouts": {},
    }
    all_units = []
    for name, load in LAYOUTS.items():
        layout = layout_in_metres(load(), EDGE)
        units = [one_unit(layout, u, model) for u in range(args.seeds)]
        all_units += units
        summary["layouts"][name] = {
            "rate_rms": aggregate(units),
            "coverage": coverage(units),
            "all_converged": all(u["converged"] for u in units),
            "fit_s_median": float(np.median([u["fit_s"] for u in units[1:]])),
            "units": [{k: v for k, v in u.items() if k != "z"} for u in units],
        }
    summary["coverage_all"] = coverage(all_units)

    # Error against recording length and number of poses (hm2017-proposed).
    layout = layout_in_metres(LAYOUTS["hm2017-proposed"](), EDGE)
    sweep_len, sweep_poses = [], []
    for f in LENGTH_FACTORS:
        units = [
            one_unit(layout, u, model, hold_s=8.0 * f, spin_s=10.0 * f) for u in range(SWEEP_SEEDS)
        ]
        sweep_len.append(
            {
                "factor": f,
                "recording_s": units[0]["recording_s"],
                **aggregate(units),
                "coverage": coverage(units),
            }
        )
    for k in POSE_COUNTS:
        units = [one_unit(layout, u, model, poses=k) for u in range(SWEEP_SEEDS)]
        sweep_poses.append(
            {
                "poses": k,
                "recording_s": units[0]["recording_s"],
                **aggregate(units),
                "coverage": coverage(units),
            }
        )
    summary["length_sweep"] = sweep_len
    summary["pose_sweep"] = sweep_poses
    summary["crb_efficiency"] = efficiency(layout)

    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    write_text_atomic(out / "summary.md", markdown(summary, args.seeds))
    figures(summary, out)
    record.write(out, seeds=range(args.seeds))


def markdown(s: dict, seeds: int) -> str:
    lines = [
        "# Calibration of hand-assembled units (generated by studies/calibration/run.py)",
        "",
        f"Unit: 50 mg bias, 10000 ppm scale factor, 5 mrad misalignment, 0.3 mm and 3 mrad chip "
        f"mounting (std), {EDGE * 100:g} cm cube; {seeds} unit seeds per layout. Table test: "
        f"{DURATION:g} s at {RATE:g} Hz, 60 deg/s, 1 deg tilt, estimator {ESTIMATOR}. "
        "RMS rate error: RMS over the run of |w_est - w_true|, then RMS over the seeds (rad/s).",
        "",
        "| layout | uncalibrated | calibrated | oracle | calibrated / oracle (RMS; median, max per seed) | fits converged | fit time (s, median) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, d in s["layouts"].items():
        r = d["rate_rms"]
        lines.append(
            f"| {name} | {r['uncalibrated_rms']:.4g} | {r['calibrated_rms']:.4g} | {r['oracle_rms']:.4g} | "
            f"{r['ratio_of_rms']:.3f} ({r['ratio_median']:.3f}, {r['ratio_max']:.3f}) | "
            f"{'all' if d['all_converged'] else 'NOT all'} | {d['fit_s_median']:.2f} |"
        )
    lines += [
        "",
        "2-sigma coverage (fraction of parameters whose truth lies within 2 std of the estimate):",
        "",
        "| parameter | " + " | ".join(s["layouts"]) + " | both |",
        "|---|" + "---|" * (len(s["layouts"]) + 1),
    ]
    for k in s["coverage_all"]:
        cells = [
            f"{d['coverage'][k]['within_2sigma']:.3f} (n={d['coverage'][k]['n']})"
            if k in d["coverage"]
            else "-"
            for d in s["layouts"].values()
        ]
        c = s["coverage_all"][k]
        lines.append(
            f"| {k} | "
            + " | ".join(cells)
            + f" | {c['within_2sigma']:.3f} (rms z {c['rms_z']:.2f}) |"
        )
    lines += [
        "",
        f"Against recording length (hm2017-proposed, {SWEEP_SEEDS} seeds; factor on the 8-s holds and 10-s spins):",
        "",
        "| factor | recording (s) | calibrated | oracle | ratio |",
        "|---|---|---|---|---|",
    ]
    for row in s["length_sweep"]:
        lines.append(
            f"| {row['factor']:g} | {row['recording_s']:g} | {row['calibrated_rms']:.4g} | "
            f"{row['oracle_rms']:.4g} | {row['ratio_of_rms']:.3f} |"
        )
    lines += [
        "",
        f"Against the number of static poses (default holds and spins, {SWEEP_SEEDS} seeds):",
        "",
        "| poses | recording (s) | calibrated | oracle | ratio |",
        "|---|---|---|---|---|",
    ]
    for row in s["pose_sweep"]:
        lines.append(
            f"| {row['poses']} | {row['recording_s']:g} | {row['calibrated_rms']:.4g} | "
            f"{row['oracle_rms']:.4g} | {row['ratio_of_rms']:.3f} |"
        )
    lines += [
        "",
        "Augmented estimator on an error-free unit (datasheet noise) against the one-sample "
        "Cramér–Rao bound, hm2017-proposed, +rate hold of the table run (rad/s, axes x, y, z):",
        "",
        "| rate (deg/s) | RMS error | CRB std, one sample | error / bound |",
        "|---|---|---|---|",
    ]
    for row in s["crb_efficiency"]:
        fmt = lambda v: ", ".join(f"{x:.3g}" for x in v)
        lines.append(
            f"| {row['rate_dps']:g} | {fmt(row['rms_error_w'])} | {fmt(row['crb_std_w'])} | "
            f"{fmt(row['ratio'])} |"
        )
    return "\n".join(lines) + "\n"


def figures(s: dict, out: Path) -> None:
    fig, axes = plt.subplots(1, len(s["layouts"]), figsize=(11, 4), sharey=True)
    for ax, (name, d) in zip(np.atleast_1d(axes), s["layouts"].items()):
        seeds = [u["unit_seed"] for u in d["units"]]
        for label, marker in (("uncalibrated", "x"), ("calibrated", "o"), ("oracle", ".")):
            ax.semilogy(seeds, [u["rate_rms"][label] for u in d["units"]], marker, label=label)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("unit seed")
    np.atleast_1d(axes)[0].set_ylabel("RMS rate error, rad/s")
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.suptitle("Section-5 table test of hand-assembled units: nominal, calibrated, true geometry")
    fig.tight_layout()
    save_figure(fig, out / "rate_error_per_unit.png")

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    rows = s["length_sweep"]
    axes[0].plot(
        [r["recording_s"] for r in rows],
        [r["calibrated_rms"] for r in rows],
        "o-",
        label="calibrated",
    )
    axes[0].plot(
        [r["recording_s"] for r in rows], [r["oracle_rms"] for r in rows], "k--", label="oracle"
    )
    axes[0].set_xlabel("recording length, s")
    axes[0].set_ylabel("RMS rate error, rad/s")
    axes[0].legend(fontsize=8)
    rows = s["pose_sweep"]
    axes[1].plot(
        [r["poses"] for r in rows], [r["calibrated_rms"] for r in rows], "o-", label="calibrated"
    )
    axes[1].plot([r["poses"] for r in rows], [r["oracle_rms"] for r in rows], "k--", label="oracle")
    axes[1].set_xlabel("static poses")
    fig.suptitle("hm2017-proposed: error after calibration against the recording")
    fig.tight_layout()
    save_figure(fig, out / "error_vs_recording.png")


if __name__ == "__main__":
    main()
