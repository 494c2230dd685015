"""Mounting tolerance: how kappa, GDOP and decoupling degrade when chips are placed imprecisely.

Run:  .venv/bin/python studies/mounting_tolerance/run.py  [--draws 200] [--edge 0.05]
      [--layout hm2017-proposed] [--out results/mounting_tolerance]
      [--workers N | --scheduler tcp://HOST:PORT]   (the draws on Dask, docs/sweep.md)

Each chip (or single element) of the layout, on a cube of edge `--edge` m, is
displaced by a random vector (std sigma_r per axis), or turned as a whole by a
random small rotation (std sigma_theta per axis), or each sensing axis is tilted
on its own (std sigma_theta per perpendicular direction), with the same draws as the simulator's
mounting-error model (``SensorModel.true_geometry``).  For every as-built
geometry the study computes kappa and GDOP (normalised, L/2 = 1), the coupling
the as-built layout itself has (max |C_w|, max |C_p|), and what the *nominal*
estimator S suffers: the angular acceleration that gravity leaks into it at
rest, ``S_w J_true [0; g_body]``, and the rate error this integrates to in
30 s; and, turning at 1 rad/s about z, the centripetal terms it no longer
cancels, ``|S_w K_true q(w)|``.  A static simulation for a few draws checks the leak against the
simulator.  Writes ``table.md``, ``table.csv``, ``summary.json``,
``mounting_tolerance.png`` (atomically).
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

from gfopt import (
    catalogue,
    centripetal_matrix,
    condition_number,
    coupling_matrix,
    gdop,
    regression_matrix,
)
from gfopt._atomic import write_text_atomic
from gfopt.units import mm_to_m, mrad_to_rad
from gfopt.export.plot import save_figure
from gfopt.study import provenance
from gfopt.sweep import Engine, add_engine_arguments
from gfopt.simulate import (
    GRAVITY,
    SensorModel,
    estimate,
    layout_in_metres,
    layout_matrices,
    simulate,
)

POSITION_MM = (0.0, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0)
ANGLE_MRAD = (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)
HORIZON_S = 30.0


def metrics(layout, positions, directions, S_nom) -> dict[str, float]:
    h = layout.half_edge
    J = regression_matrix(positions / h, directions)  # NumPy in, NumPy out
    C = coupling_matrix(positions / h, directions)
    # Nominal estimator on as-built readings at rest, level: a = J_true [0; (0, 0, g)].
    J_m = np.asarray(regression_matrix(positions, directions))
    leak = S_nom[:3] @ (J_m[:, 3:] @ np.array([0.0, 0.0, GRAVITY]))
    # ... and turning at 1 rad/s about z: the centripetal terms the nominal (decoupled)
    # estimator assumes cancel, S_w K_true q(w), no longer do.
    K_m = np.asarray(centripetal_matrix(positions, directions))
    turning = S_nom[:3] @ (K_m @ np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
    return {
        "kappa": float(condition_number(J)),
        "gdop": float(gdop(J)),
        "coupling_w": float(np.abs(C[:3]).max()),
        "coupling_p": float(np.abs(C[3:]).max()),
        "leak": float(np.linalg.norm(leak)),
        "rate_error_30s_dps": float(math.degrees(np.linalg.norm(leak) * HORIZON_S)),
        "turning": float(np.linalg.norm(turning)),
    }


def level_draws(layout, kind: str, level: float, n_draws: int, S_nom) -> list[dict[str, float]]:
    """:func:`metrics` of `n_draws` seeded as-built geometries at one perturbation level."""
    if kind == "position":
        model = SensorModel.ideal().replace(mount_position_std_m=mm_to_m(level))
    elif kind == "angle":
        model = SensorModel.ideal().replace(mount_angle_std_rad=mrad_to_rad(level))
    else:
        model = SensorModel.ideal().replace(misalignment_std_rad=mrad_to_rad(level))
    draws = []
    for seed in range(n_draws):
        pos, dirs = model.true_geometry(layout, np.random.default_rng(seed))
        draws.append(metrics(layout, pos, dirs, S_nom))
    return draws


def sweep_levels(layout, S_nom, n_draws: int, engine: Engine) -> list[dict]:
    """Median and 90th percentile of each metric, per kind of mounting error and level."""
    levels = [
        (kind, level)
        for kind, values in (("position", POSITION_MM), ("angle", ANGLE_MRAD), ("axis", ANGLE_MRAD))
        for level in values
    ]
    per_level = engine.map(level_draws, [(layout, k, v, n_draws, S_nom) for k, v in levels])
    rows = []
    for (kind, level), draws in zip(levels, per_level):
        row = {"kind": kind, "level": level, "unit": "mm" if kind == "position" else "mrad"}
        for key in draws[0]:
            values = np.array([d[key] for d in draws])
            row[key] = float(np.median(values))
            row[key + "_p90"] = float(np.percentile(values, 90))
        rows.append(row)
        print(row)
    return rows


def simulation_check(layout, seed: int, S_nom) -> dict[str, float]:
    """The simulated rate error at 30 s of one static run with mounting errors, and the prediction.

    The simulator, static and level, ideal sensors but the same mounting draws as :func:`metrics`.
    """
    model = SensorModel.ideal().replace(mount_angle_std_rad=2e-3, mount_position_std_m=0.2e-3)
    run = simulate(layout, "static", HORIZON_S, 100.0, seed, model)
    est = estimate(layout, run.readings, 100.0)
    pos, dirs = model.true_geometry(layout, np.random.default_rng(seed))
    pred = metrics(layout, pos, dirs, S_nom)["rate_error_30s_dps"]
    return {
        "seed": seed,
        "simulated_dps": float(math.degrees(np.linalg.norm(est.w[-1]))),
        "predicted_dps": pred,
    }


def markdown_table(layout, rows: list[dict], checks: list[dict], args) -> list[str]:
    """The Markdown table of the levels and of the simulation check."""
    md = [
        (
            f"{layout.name} on a {args.edge * 1000:g} mm cube, {args.draws} seeded draws per level; "
            "median (90th percentile). κ, GDOP and coupling are for the as-built geometry, normalised "
            "(L/2 = 1); the leak is the angular acceleration the nominal estimator reads at rest, level, "
            f"and the rate error is that leak integrated for {HORIZON_S:g} s; the last column is the "
            "angular-acceleration error of the nominal estimator while turning at 1 rad/s about z."
        ),
        "",
        "| perturbation | κ | GDOP | max abs C_w | max abs C_p | gravity leak (rad/s²) | rate error at 30 s (deg/s) | ω̇ error turning at 1 rad/s (rad/s²) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        md.append(
            f"| {r['kind']} {r['level']:g} {r['unit']} | {r['kappa']:.4f} ({r['kappa_p90']:.4f}) | "
            f"{r['gdop']:.4f} ({r['gdop_p90']:.4f}) | {r['coupling_w']:.2e} ({r['coupling_w_p90']:.2e}) | "
            f"{r['coupling_p']:.2e} ({r['coupling_p_p90']:.2e}) | {r['leak']:.2e} ({r['leak_p90']:.2e}) | "
            f"{r['rate_error_30s_dps']:.3g} ({r['rate_error_30s_dps_p90']:.3g}) | "
            f"{r['turning']:.2e} ({r['turning_p90']:.2e}) |"
        )
    md += [
        "",
        "Simulation check (static, 0.2 mm and 2 mrad mounting std, ideal sensors otherwise):",
        "",
        "| seed | simulated rate error at 30 s (deg/s) | predicted (deg/s) |",
        "|---|---|---|",
    ]
    md += [f"| {c['seed']} | {c['simulated_dps']:.4f} | {c['predicted_dps']:.4f} |" for c in checks]
    return md


def plot_levels(layout, rows: list[dict], args) -> None:
    """Median and 90th percentile of kappa, GDOP, |C_w| and the rate error against each level."""
    fig, axes = plt.subplots(3, 4, figsize=(14, 8.5))
    for row_i, kind in enumerate(("position", "angle", "axis")):
        sel = [r for r in rows if r["kind"] == kind]
        x = np.array([r["level"] for r in sel])
        for col, (key, label) in enumerate(
            (
                ("kappa", "κ"),
                ("gdop", "GDOP"),
                ("coupling_w", "max |C_w|"),
                ("rate_error_30s_dps", "rate error at 30 s (deg/s)"),
            )
        ):
            ax = axes[row_i, col]
            ax.plot(x, [r[key] for r in sel], "o-", label="median")
            ax.plot(x, [r[key + "_p90"] for r in sel], "s--", label="90th percentile")
            ax.set_xlabel(
                {"position": "chip position", "angle": "chip rotation", "axis": "single-axis tilt"}[
                    kind
                ]
                + f" std ({sel[0]['unit']})"
            )
            ax.set_ylabel(label)
            if key in ("coupling_w", "rate_error_30s_dps"):
                ax.set_yscale("symlog", linthresh=1e-6 if key == "coupling_w" else 1e-3)
            ax.legend(fontsize=7)
    fig.suptitle(
        f"{layout.name}: degradation with chip mounting errors ({args.edge * 1000:g} mm cube)"
    )
    fig.tight_layout()
    save_figure(fig, args.out / "mounting_tolerance.png")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=200)
    parser.add_argument("--edge", type=float, default=0.05)
    parser.add_argument("--layout", default="hm2017-proposed")
    parser.add_argument("--out", type=Path, default=Path("results/mounting_tolerance"))
    add_engine_arguments(parser)
    args = parser.parse_args(argv)
    record = provenance.start(argv)
    layout = layout_in_metres(catalogue.load(args.layout), args.edge)
    _, _, S_nom, _ = layout_matrices(layout)
    engine = Engine.from_args(args)  # where the draws go (docs/sweep.md)
    rows = sweep_levels(layout, S_nom, args.draws, engine)
    checks = engine.map(simulation_check, [(layout, seed, S_nom) for seed in range(3)])
    engine.close()
    summary = {
        "layout": layout.name,
        "edge_m": args.edge,
        "draws": args.draws,
        "horizon_s": HORIZON_S,
        "rows": rows,
        "simulation_check": checks,
    }
    write_text_atomic(args.out / "summary.json", json.dumps(summary, indent=2) + "\n")
    keys = ["kappa", "gdop", "coupling_w", "coupling_p", "leak", "rate_error_30s_dps", "turning"]
    csv = ["kind,level,unit," + ",".join(k + s for k in keys for s in ("", "_p90"))]
    csv += [
        f"{r['kind']},{r['level']},{r['unit']},"
        + ",".join(str(r[k + s]) for k in keys for s in ("", "_p90"))
        for r in rows
    ]
    write_text_atomic(args.out / "table.csv", "\n".join(csv) + "\n")
    md = markdown_table(layout, rows, checks, args)
    write_text_atomic(args.out / "table.md", "\n".join(md) + "\n")
    print("\n".join(md))
    plot_levels(layout, rows, args)
    record.write(args.out, seeds=range(max(args.draws, 3)))


if __name__ == "__main__":
    main()
