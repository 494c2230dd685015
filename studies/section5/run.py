"""Section 5 of Hoseini & Moradi (2017): the 30-s rotating-table run, and the 30-deg/h claim.

Run:  .venv/bin/python studies/section5/run.py  [--edge 0.05] [--seeds 100] [--out results/section5]
      [--workers N | --scheduler tcp://HOST:PORT]   (the Monte Carlo on Dask, docs/sweep.md)

Writes the counterparts of Figs 6-11, a Monte Carlo figure, ``summary.json`` and
``summary.md`` under the output folder (each file atomically).  Everything is
seeded; the same command gives the same files.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from gfopt import catalogue
from gfopt._atomic import write_text_atomic
from gfopt.export.plot import save_figure
from gfopt.study import provenance
from gfopt.sweep import Engine, add_engine_arguments
from gfopt.units import RAD_S_TO_DEG_H, mg_to_mps2, mps2_to_mg
from gfopt.simulate import (
    GRAVITY,
    SensorModel,
    estimate,
    layout_in_metres,
    layout_matrices,
    predict_position_error,
    rotation_angle,
    simulate,
    strapdown,
)

#: Table 1 of the paper: equivalent bias of the three linear accelerations (mg).
TABLE1_MG = np.array([4.2, 2.5, 5.4])
DEG_H = RAD_S_TO_DEG_H
DURATION, RATE = 30.0, 100.0
TABLE = {"rate_dps": 60.0, "tilt_deg": 1.0, "ramp_s": 1.0}


def table1_bias_per_element(layout) -> np.ndarray:
    """Element biases whose least-squares image is exactly Table 1's bias on p and nothing else.

    ``b = J_p beta`` (J_p: the linear columns of J) gives ``S b = (0, beta)``
    because ``S J = I``: every element reads as if the block had an extra
    specific force ``beta``.  This is the smallest per-element bias (in the
    2-norm) that produces Table 1.
    """
    J, _, _, _ = layout_matrices(layout)
    return J[:, 3:] @ mg_to_mps2(TABLE1_MG)


def one_run(layout, seed: int, bias: np.ndarray, estimator: str = "linear", noise: bool = True):
    model = (
        SensorModel.adxl345(bias=tuple(bias))
        if noise
        else SensorModel.ideal().replace(bias=tuple(bias))
    )
    run = simulate(layout, "rotating-table", DURATION, RATE, seed, model, **TABLE)
    est = estimate(layout, run.readings, RATE, estimator=estimator)
    nav = strapdown(est.w, est.p, RATE, attitude0=run.attitude_true[0])
    return run, est, nav


def errors_at_end(run, est, nav) -> dict[str, float]:
    h = 1 / RATE
    angle_est = np.concatenate([[0.0], np.cumsum(0.5 * h * (est.w[1:, 2] + est.w[:-1, 2]))])
    tach = run.reference["tachometer"]
    angle_ref = np.concatenate([[0.0], np.cumsum(0.5 * h * (tach[1:] + tach[:-1]))])
    return {
        "rate_error_z": float(est.w[-1, 2] - tach[-1]),
        "rate_error_norm": float(np.linalg.norm(est.w[-1] - run.w_true[-1])),
        "rate_rms_z": float(np.sqrt(np.mean((est.w[:, 2] - tach) ** 2))),
        "angle_error_z": float(angle_est[-1] - angle_ref[-1]),
        "attitude_error": float(rotation_angle(nav.attitude[-1:], run.attitude_true[-1:])[0]),
        "position_error_norm": float(np.linalg.norm(nav.position[-1] - run.position_true[-1])),
        **{
            f"position_error_{a}": float(nav.position[-1, j] - run.position_true[-1, j])
            for j, a in enumerate("xyz")
        },
    }


def end_errors(layout, seed: int, bias: np.ndarray, estimator: str = "linear") -> dict[str, float]:
    """One Monte Carlo run, reduced to its errors at the end (a task of the engine)."""
    return errors_at_end(*one_run(layout, seed, bias, estimator=estimator))


def rate_error_deg_s(layout, seed: int, bias: np.ndarray) -> np.ndarray:
    """One Monte Carlo run's rate error about z against the tachometer, deg/s."""
    r, e, _ = one_run(layout, seed, bias)
    return np.degrees(e.w[:, 2] - r.reference["tachometer"])


def rest_bias(run, est) -> np.ndarray:
    """The paper's Table 1 procedure: mean p over the rest intervals minus gravity there (mg)."""
    rest = np.abs(run.reference["command"]) == 0
    rest &= np.abs(run.w_true[:, 2]) < 1e-12
    return mps2_to_mg((est.p[rest] - run.p_true[rest]).mean(axis=0))


def _trapezoid(x: np.ndarray) -> np.ndarray:
    """Cumulative trapezoidal integral of samples at RATE, from 0."""
    h = 1 / RATE
    return np.concatenate([[0.0], np.cumsum(0.5 * h * (x[1:] + x[:-1]))])


def _save(fig, ax_or_axes, title: str, path: Path, xlabel: str = "t (s)") -> None:
    axes = np.atleast_1d(ax_or_axes)
    axes[-1].set_xlabel(xlabel)
    if len(axes) == 1:
        axes[0].set_title(title)
    else:
        fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def plot_raw_and_linear(layout, run, est, out: Path) -> None:
    """Fig 6 (raw signals, one panel per chip) and Fig 7 (linear accelerations, eq 25)."""
    t = run.t
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    for c, chip in enumerate(layout.chip_ids):
        ax = axes.flat[c]
        for i in layout.chip_members(chip):
            ax.plot(t, run.readings[:, i] / GRAVITY, lw=0.6, label=layout.ids[i])
        ax.set_title(f"chip {chip}", fontsize=9)
        ax.set_ylabel("g")
        ax.legend(fontsize=7, ncol=3)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    fig.suptitle("Fig 6: raw ADXL345 outputs (12 signals)")
    fig.tight_layout()
    save_figure(fig, out / "fig6_raw_signals.png")

    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for j, a in enumerate("xyz"):
        axes[j].plot(t, est.p[:, j] / GRAVITY, lw=0.6, label="estimate (eq 25)")
        axes[j].plot(t, run.p_true[:, j] / GRAVITY, "k--", lw=0.9, label="truth")
        axes[j].set_ylabel(f"p_{a} (g)")
    axes[0].legend(fontsize=8)
    title = "Fig 7: linear specific force at the centre (gravity on z, tilt leaks into x, y)"
    _save(fig, axes, title, out / "fig7_linear_acceleration.png")


def plot_rotation(run, est, est_aug, out: Path) -> None:
    """Fig 8 (angular acceleration about z), Fig 9 (rate) and Fig 10 (angle) against the table."""
    t = run.t
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, est.wdot[:, 2], lw=0.6, label="estimate (eq 26)")
    ax.plot(t, run.wdot_true[:, 2], "k--", lw=0.9, label="truth")
    ax.set_ylabel("rad/s$^2$")
    ax.legend(fontsize=8)
    _save(fig, ax, "Fig 8: angular acceleration about z", out / "fig8_angular_acceleration_z.png")

    fig, ax = plt.subplots(figsize=(8, 3.8))
    ax.plot(t, np.degrees(est.w[:, 2]), lw=0.9, label="GF-IMU, integrated eq 26")
    ax.plot(t, np.degrees(est_aug.w[:, 2]), lw=0.9, label="GF-IMU, augmented [J K]")
    ax.plot(t[::25], np.degrees(run.reference["tachometer"][::25]), "k.", ms=3, label="tachometer")
    ax.plot(t, np.degrees(run.reference["command"]), "k--", lw=0.7, label="table command")
    ax.set_ylabel("deg/s")
    ax.legend(fontsize=8)
    _save(fig, ax, "Fig 9: angular rate about z", out / "fig9_angular_rate.png")

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, np.degrees(_trapezoid(est.w[:, 2])), lw=0.9, label="GF-IMU")
    tach_angle = np.degrees(_trapezoid(run.reference["tachometer"]))
    ax.plot(t, tach_angle, "k--", lw=0.9, label="tachometer")
    ax.set_ylabel("deg")
    ax.legend(fontsize=8)
    _save(fig, ax, "Fig 10: angle about z", out / "fig10_angle.png")


def plot_position_error(run, nav, pred, out: Path) -> None:
    """Fig 11: position error of the strapdown solution (the block does not move), with eq (27)."""
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for j, a in enumerate("xyz"):
        error = nav.position[:, j] - run.position_true[:, j]
        (line,) = ax.plot(run.t, error, lw=1.0, label=f"{a}: simulation")
        ax.plot(run.t, pred[:, j], ls=":", color=line.get_color(), lw=1.0,
                label=f"{a}: eq 27, b only, static")  # fmt: skip
    ax.set_ylabel("m")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.legend(fontsize=7, ncol=2)
    _save(fig, ax, "Fig 11: position error of the strapdown solution",
          out / "fig11_position_error.png")  # fmt: skip


def monte_carlo(layout, bias, S, seeds: int, out: Path, engine: Engine) -> dict:
    """Noise + quantisation + Table 1 bias over `seeds` seeds, the predicted random walk, Fig 12.

    The runs go where `engine` sends them (docs/sweep.md); it returns them in call order.
    """
    ends = engine.map(end_errors, [(layout, s, bias) for s in range(seeds)])
    ends_aug = engine.map(
        end_errors, [(layout, s, bias, "augmented") for s in range(min(seeds, 30))]
    )
    traces = engine.map(rate_error_deg_s, [(layout, s, bias) for s in range(min(seeds, 20))])
    # Prediction of the rate random walk: S_w times the per-element noise (white noise
    # plus quantisation, LSB^2/12), integrated: sd(w(T)) = sd(wdot) sqrt(T h).
    h = 1 / RATE
    model = SensorModel.adxl345()
    var_el = model.noise_std(layout, RATE) ** 2 + model.lsb**2 / 12
    sd_wdot = np.sqrt((S[:3] ** 2) @ var_el)

    t = np.arange(len(traces[0])) / RATE
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for trace in traces:
        ax.plot(t, trace, lw=0.5, color="0.6")
    env = np.degrees(sd_wdot[2] * np.sqrt(t * h))
    ax.plot(t, env, "r", lw=1.2, label="±1 sd predicted from S and the noise")
    ax.plot(t, -env, "r", lw=1.2)
    ax.set_ylabel("rate error (deg/s)")
    ax.legend(fontsize=8)
    title = f"Rate error about z, {min(seeds, 20)} seeds: a random walk, not a drift"
    _save(fig, ax, title, out / "fig12_rate_error_monte_carlo.png")
    return {
        "rate_end": np.array([e["rate_error_z"] for e in ends]),
        "angle_end": np.array([e["angle_error_z"] for e in ends]),
        "pos_end": np.array([e["position_error_norm"] for e in ends]),
        "rate_end_aug": np.array([e["rate_error_z"] for e in ends_aug]),
        "sd_rate_pred": sd_wdot * math.sqrt(DURATION * h),
        "sd_angle_pred": sd_wdot * math.sqrt(h) * DURATION**1.5 / math.sqrt(3),
    }


def claim_30_deg_h(S, bias, bias_only, mc: dict, edge: float) -> dict:
    """The figures that test the paper's 30-deg/h claim."""
    b = mg_to_mps2(TABLE1_MG)
    # Independent element biases with the same equivalent linear bias (rms): what a
    # differential part of the same size does to the angular rate.
    sigma_b = float(np.sqrt(np.mean(b**2)) / np.sqrt(np.mean(np.sum(S[3:] ** 2, 1))))
    beta_sd = sigma_b * np.sqrt(np.sum(S[:3] ** 2, 1))  # rad/s^2 per axis
    rate_end, angle_end, sd_rate_pred = mc["rate_end"], mc["angle_end"], mc["sd_rate_pred"]
    return {
        "d_equal_tilt_b_over_gT_deg_h": (b[:2] / (GRAVITY * DURATION) * DEG_H).tolist(),
        "d_equal_eq27_terms_3b_over_gT_deg_h": (3 * b[:2] / (GRAVITY * DURATION) * DEG_H).tolist(),
        "S_w_times_table1_bias_rad_s2": (S[:3] @ bias).tolist(),
        "rate_error_from_table1_bias_alone_deg_h": bias_only["rate_error_norm"] * DEG_H,
        "rate_error_sd_at_30s_deg_h_mc": float(rate_end.std() * DEG_H),
        "rate_error_sd_at_30s_deg_h_pred": float(sd_rate_pred[2] * DEG_H),
        "angle_error_sd_at_30s_deg_mc": float(np.degrees(angle_end.std())),
        "angle_error_sd_at_30s_deg_pred": float(np.degrees(mc["sd_angle_pred"][2])),
        "mean_drift_angle_over_T_deg_h": float(
            np.degrees(np.abs(angle_end)).mean() / DURATION * 3600
        ),
        "differential_bias_sd_m_s2": sigma_b,
        "wdot_bias_sd_rad_s2": beta_sd.tolist(),
        "rate_error_after_30s_from_differential_bias_deg_h": (beta_sd * DURATION * DEG_H).tolist(),
        "edge_for_30_deg_h_noise_sd_at_30s_m": float(edge * sd_rate_pred[2] * DEG_H / 30.0),
    }


def summary_table(summary: dict) -> list[str]:
    """The Markdown table of the seed-0 runs and the Monte Carlo, and the Table 1 lines."""
    main_err, aug_err = summary["run_seed0_linear"], summary["run_seed0_augmented"]
    bias_only, mc = summary["table1_bias_only_no_noise"], summary["monte_carlo"]
    recovered, pred = (
        summary["table1_recovered_from_rest_mg"],
        summary["eq27_static_b_only_at_30s_m"],
    )
    return [
        f"# Section 5 reproduction ({summary['layout']}, edge {summary['edge_m']} m, {DURATION:g} s at {RATE:g} Hz)",
        "",
        "| quantity at 30 s | seed 0, eq 26 + RK4 | seed 0, augmented | Monte Carlo rms (eq 26) |",
        "|---|---|---|---|",
        (
            f"| rate error about z (deg/s) | {math.degrees(main_err['rate_error_z']):.3f} | "
            f"{math.degrees(aug_err['rate_error_z']):.3f} | {mc['rate_error_z_rms_deg_s']:.3f} |"
        ),
        (
            f"| angle error about z (deg) | {math.degrees(main_err['angle_error_z']):.2f} | "
            f"{math.degrees(aug_err['angle_error_z']):.2f} | {mc['angle_error_z_rms_deg']:.2f} |"
        ),
        (
            f"| attitude error (deg) | {math.degrees(main_err['attitude_error']):.2f} | "
            f"{math.degrees(aug_err['attitude_error']):.2f} | |"
        ),
        (
            f"| position error (m) | {main_err['position_error_norm']:.1f} | "
            f"{aug_err['position_error_norm']:.1f} | median {mc['position_error_median_m']:.1f} |"
        ),
        (
            f"| augmented, rate error about z (deg/s) | | | {mc['augmented_rate_error_z_rms_deg_s']:.3f} "
            f"({mc['augmented_seeds']} seeds) |"
        ),
        "",
        (
            f"Table 1 (mg): {', '.join(f'{v:g}' for v in TABLE1_MG)}; recovered from the rest intervals "
            f"as the paper does: {', '.join(f'{v:.2f}' for v in recovered)}."
        ),
        (
            f"Eq (27), bias only, static unit, 30 s: {', '.join(f'{v:.1f}' for v in pred)} m "
            f"(simulation on the table: {', '.join(format(main_err['position_error_' + a], '.1f') for a in 'xyz')} m)."
        ),
        (
            f"Table 1 bias alone (no noise) on the table: position error "
            f"{', '.join(format(bias_only['position_error_' + a], '.1f') for a in 'xyz')} m, "
            f"rate error {math.degrees(bias_only['rate_error_norm']):.1e} deg/s."
        ),
        "",
    ]


def claim_lines(claim: dict) -> list[str]:
    """The Markdown section on the 30 deg/h claim."""
    d, d3 = claim["d_equal_tilt_b_over_gT_deg_h"], claim["d_equal_eq27_terms_3b_over_gT_deg_h"]
    return [
        "## The 30 deg/h claim",
        (
            f"- Angular acceleration from Table 1's bias: |S_w b| = {np.max(np.abs(claim['S_w_times_table1_bias_rad_s2'])):.1e} rad/s^2; "
            f"rate error after 30 s with that bias alone: {claim['rate_error_from_table1_bias_alone_deg_h']:.2e} deg/h."
        ),
        (
            f"- Rate error from noise and quantisation at 30 s, sd: {claim['rate_error_sd_at_30s_deg_h_mc']:.0f} deg/h "
            f"(Monte Carlo), {claim['rate_error_sd_at_30s_deg_h_pred']:.0f} deg/h (predicted from S)."
        ),
        (
            f"- Angle error at 30 s, sd: {claim['angle_error_sd_at_30s_deg_mc']:.1f} deg (MC), "
            f"{claim['angle_error_sd_at_30s_deg_pred']:.1f} deg (predicted); "
            f"mean |angle|/T = {claim['mean_drift_angle_over_T_deg_h']:.0f} deg/h."
        ),
        (
            f"- d = b/(g T), T = 30 s: {d[0]:.1f} (x), {d[1]:.1f} (y) deg/h; "
            f"equal eq-27 terms, d = 3b/(g T): {d3[0]:.1f}, {d3[1]:.1f} deg/h."
        ),
        (
            f"- Independent element biases of the same size ({claim['differential_bias_sd_m_s2'] * 1e3 / GRAVITY:.1f} mg sd): "
            f"angular-acceleration bias sd {claim['wdot_bias_sd_rad_s2'][2]:.3f} rad/s^2, rate error after 30 s "
            f"{claim['rate_error_after_30s_from_differential_bias_deg_h'][2]:.2e} deg/h."
        ),
        (
            f"- Cube edge at which the noise alone gives 30 deg/h sd after 30 s: "
            f"{claim['edge_for_30_deg_h_noise_sd_at_30s_m']:.0f} m."
        ),
        "",
    ]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--edge", type=float, default=0.05, help="cube edge, m")
    parser.add_argument("--seeds", type=int, default=100, help="Monte Carlo runs")
    parser.add_argument("--out", type=Path, default=Path("results/section5"))
    add_engine_arguments(parser)
    args = parser.parse_args(argv)
    out: Path = args.out
    record = provenance.start(argv)
    layout = layout_in_metres(catalogue.load("hm2017-proposed"), args.edge)
    bias = table1_bias_per_element(layout)
    _, _, S, _ = layout_matrices(layout)

    # The reproduction run (seed 0), its figures, then the bias alone and the Monte Carlo.
    run, est, nav = one_run(layout, 0, bias)
    _, est_aug, nav_aug = one_run(layout, 0, bias, estimator="augmented")
    pred = predict_position_error(run.t, accel_bias=mg_to_mps2(TABLE1_MG))
    plot_raw_and_linear(layout, run, est, out)
    plot_rotation(run, est, est_aug, out)
    plot_position_error(run, nav, pred, out)
    _, est_b, nav_b = one_run(layout, 0, bias, noise=False)
    bias_only = errors_at_end(run, est_b, nav_b)
    engine = Engine.from_args(args)  # where the runs go (docs/sweep.md)
    mc = monte_carlo(layout, bias, S, args.seeds, out, engine)
    engine.close()

    summary = {
        "layout": layout.name,
        "edge_m": args.edge,
        "table": TABLE,
        "duration_s": DURATION,
        "rate_hz": RATE,
        "seed": 0,
        "table1_mg": TABLE1_MG.tolist(),
        "table1_recovered_from_rest_mg": rest_bias(run, est).tolist(),
        "run_seed0_linear": errors_at_end(run, est, nav),
        "run_seed0_augmented": errors_at_end(run, est_aug, nav_aug),
        "table1_bias_only_no_noise": bias_only,
        "eq27_static_b_only_at_30s_m": pred[-1].tolist(),
        "monte_carlo": {
            "seeds": args.seeds,
            "rate_error_z_rms_deg_s": float(np.degrees(np.sqrt(np.mean(mc["rate_end"] ** 2)))),
            "angle_error_z_rms_deg": float(np.degrees(np.sqrt(np.mean(mc["angle_end"] ** 2)))),
            "position_error_median_m": float(np.median(mc["pos_end"])),
            "augmented_rate_error_z_rms_deg_s": float(
                np.degrees(np.sqrt(np.mean(mc["rate_end_aug"] ** 2)))
            ),
            "augmented_seeds": len(mc["rate_end_aug"]),
        },
        "claim_30_deg_h": claim_30_deg_h(S, bias, bias_only, mc, args.edge),
    }
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    lines = summary_table(summary) + claim_lines(summary["claim_30_deg_h"])
    write_text_atomic(out / "summary.md", "\n".join(lines))
    record.write(out, seeds=range(args.seeds))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
