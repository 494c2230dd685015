"""Does GDOP predict estimation error?  A seeded Monte Carlo over layouts.

Run:  .venv/bin/python studies/gdop_vs_error/run.py  [--seeds 20] [--duration 10] [--edge 0.05]
      [--out results/gdop_vs_error] [--workers N | --scheduler tcp://HOST:PORT]

Every catalogue layout, and every layout file (``*.json``) under
``results/search/`` if that folder exists, is put on the same cube (edge
`--edge` m) and flown through the ``tumble`` scenario with the ADXL345 model
(noise and quantisation, no bias) for `--seeds` seeds.  The RMS errors of
wdot, w and p are set against GDOP, its angular part and its linear part, and
against the prediction ``sqrt(tr(S Sigma S^T))`` from the estimator matrix and
the per-element noise.  Writes ``table.md``, ``table.csv``, ``summary.json`` and
``gdop_vs_error.png`` (atomically).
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

from gfopt import analyse, catalogue
from gfopt._atomic import write_text_atomic
from gfopt.errors import GfoptError
from gfopt.export.plot import save_figure
from gfopt.study import provenance
from gfopt.sweep import Engine, add_engine_arguments
from gfopt.interchange import read_layout
from gfopt.simulate import (
    SensorModel,
    augmented_observability,
    estimate,
    layout_in_metres,
    layout_matrices,
    recursion_growth_rate,
    simulate,
)

RATE = 100.0
#: A run whose rate error exceeds this (rad/s) counts as diverged.
DIVERGED = 10.0


def candidate_layouts(search_dir: Path) -> list[tuple[str, object]]:
    out = [(name, catalogue.load(name)) for name in catalogue.names()]
    if search_dir.is_dir():
        for path in sorted(search_dir.rglob("*.json")):
            try:
                out.append((f"search:{path.stem}", read_layout(path)))
            except GfoptError:
                continue  # not a layout file (e.g. a search log)
    return out


def spearman(x, y) -> float:
    rx = np.argsort(np.argsort(x))
    ry = np.argsort(np.argsort(y))
    return float(np.corrcoef(rx, ry)[0, 1]) if len(x) > 2 else float("nan")


def seed_errors(m, seed: int, duration: float, model, augmented: bool) -> dict:
    """One seed's run: the mean squared errors of the recursive (and augmented) estimate."""
    out: dict = {}
    with np.errstate(all="ignore"):
        run = simulate(m, "tumble", duration, RATE, seed, model)
        est = estimate(m, run.readings, RATE, estimator="recursive")
        if seed == 0:
            out["growth"] = recursion_growth_rate(m, run.w_true)
        if augmented:
            aug = estimate(m, run.readings, RATE, estimator="augmented")
            out["w_aug"] = np.mean(np.sum((aug.w - run.w_true) ** 2, axis=1))
        out["diverged"] = bool(
            not np.all(np.isfinite(est.w)) or np.abs(est.w - run.w_true).max() > DIVERGED
        )
        if not out["diverged"]:
            for key, truth, value in (
                ("wdot", run.wdot_true, est.wdot),
                ("w", run.w_true, est.w),
                ("p", run.p_true, est.p),
            ):
                out[key] = np.mean(np.sum((value - truth) ** 2, axis=1))
    return out


def monte_carlo_errors(m, seeds: int, duration: float, model, engine: Engine) -> dict:
    """Recursive (and, where it applies, augmented) errors on the tumble over `seeds` seeds.

    Returns the mean squared error norms per seed (``wdot``, ``w``, ``p`` over the
    seeds that did not diverge, ``w_aug`` over all), the divergence count and the
    recursion's growth rate along the seed-0 truth.  The runs go where `engine`
    sends them (docs/sweep.md).
    """
    errs = {"wdot": [], "w": [], "p": [], "w_aug": []}
    augmented = augmented_observability(m)[0]
    diverged = 0
    growth = []
    calls = [(m, seed, duration, model, augmented) for seed in range(seeds)]
    for seed, one in enumerate(engine.map(seed_errors, calls)):
        if seed == 0:
            growth = one["growth"]
        if augmented:
            errs["w_aug"].append(one["w_aug"])
        if one["diverged"]:
            diverged += 1
            continue
        for key in ("wdot", "w", "p"):
            errs[key].append(one[key])
    return {"errs": errs, "diverged": diverged, "growth": growth}


def layout_row(label: str, layout, m, metrics, args, model, engine: Engine) -> dict:
    """One row of the table: the layout's metrics, its predicted and simulated errors.

    `m` is `layout` in metres; `metrics` its :func:`gfopt.analyse` (normalised).
    """
    _, _, S, _ = layout_matrices(m)
    var = model.noise_std(m, RATE) ** 2 + model.lsb**2 / 12
    mc = monte_carlo_errors(m, args.seeds, args.duration, model, engine)
    rms = {k: math.sqrt(np.mean(v)) if v else float("nan") for k, v in mc["errs"].items()}
    return {
        "layout": label,
        "content_hash": layout.content_hash(),
        "n": layout.n_sensors,
        "kappa": metrics.kappa,
        "gdop": metrics.gdop,
        "gdop_angular": metrics.gdop_angular,
        "gdop_linear": metrics.gdop_linear,
        "coupling": metrics.coupling_label,
        "growth_median": float(np.median(mc["growth"])),
        "diverged": mc["diverged"],
        "rms_wdot": rms["wdot"],
        "pred_wdot": math.sqrt(np.sum((S[:3] ** 2) @ var)),
        "rms_w": rms["w"],
        "rms_w_augmented": rms["w_aug"],
        "rms_p": rms["p"],
        "pred_p": math.sqrt(np.sum((S[3:] ** 2) @ var)),
    }


def rank_statistics(rows: list[dict], seeds: int) -> dict:
    """Spearman correlation of each error with GDOP and with its part, over the layouts that ran."""
    g = np.array([r["gdop"] for r in rows])
    ga = np.array([r["gdop_angular"] for r in rows])
    gl = np.array([r["gdop_linear"] for r in rows])
    stats = {}
    ok = np.array([r["diverged"] < seeds for r in rows])
    for key, ref in (("rms_wdot", ga), ("rms_w", ga), ("rms_p", gl)):
        y = np.array([r[key] for r in rows])
        stats[key] = {
            "spearman_vs_gdop": spearman(g[ok], y[ok]),
            "spearman_vs_part": spearman(ref[ok], y[ok]),
            "ratio_to_part_min_max": [float((y / ref)[ok].min()), float((y / ref)[ok].max())],
            "layouts": int(ok.sum()),
        }
    return stats


TABLE_COLUMNS = (
    "layout", "n", "kappa", "gdop", "gdop_angular", "gdop_linear", "coupling", "growth_median",
    "diverged", "rms_wdot", "pred_wdot", "rms_w", "rms_w_augmented", "rms_p", "pred_p",
)  # fmt: skip


def markdown_table(rows: list[dict], stats: dict, args) -> list[str]:
    """The Markdown table of the layouts and of the rank correlations."""
    md = [
        (
            f"Tumble, {args.duration:g} s at {RATE:g} Hz, edge {args.edge} m, ADXL345 noise and "
            f"quantisation, {args.seeds} seeds, recursive estimator. Errors are RMS of the vector "
            "norm over the run, over the seeds that did not diverge (rate error > "
            f"{DIVERGED:g} rad/s); growth is the median over the run of the largest real "
            "eigenvalue of the recursion's error dynamics; the augmented column is the augmented "
            "estimator on the same runs (— where the layout does not allow it); GDOP is for the "
            "normalised cube (L/2 = 1)."
        ),
        "",
        "| layout | N | κ | GDOP | GDOP ang | GDOP lin | coupled | growth (1/s) | diverged | ω̇ rms (rad/s²) | ω̇ pred | ω rms (rad/s) | ω rms, augmented | p rms (m/s²) | p pred |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        md.append(
            f"| {r['layout']} | {r['n']} | {r['kappa']:.3f} | {r['gdop']:.3f} | {r['gdop_angular']:.3f} | "
            f"{r['gdop_linear']:.3f} | {r['coupling']} | {r['growth_median']:.2f} | "
            f"{r['diverged']}/{args.seeds} | {r['rms_wdot']:.3f} | {r['pred_wdot']:.3f} | "
            f"{r['rms_w']:.3f} | "
            + ("—" if math.isnan(r["rms_w_augmented"]) else f"{r['rms_w_augmented']:.3f}")
            + f" | {r['rms_p']:.4f} | {r['pred_p']:.4f} |"
        )
    md += [
        "",
        "| error | Spearman ρ vs GDOP | Spearman ρ vs its part | error / part (min, max) | layouts |",
        "|---|---|---|---|---|",
    ]
    for key, part in (("rms_wdot", "angular"), ("rms_w", "angular"), ("rms_p", "linear")):
        s = stats[key]
        md.append(
            f"| {key} | {s['spearman_vs_gdop']:.2f} | {s['spearman_vs_part']:.2f} ({part}) | "
            f"{s['ratio_to_part_min_max'][0]:.3f}, {s['ratio_to_part_min_max'][1]:.3f} | {s['layouts']} |"
        )
    return md


def plot_errors(rows: list[dict], path: Path) -> None:
    """Each RMS error against GDOP (top row) and against its part (bottom row)."""
    g = np.array([r["gdop"] for r in rows])
    ga = np.array([r["gdop_angular"] for r in rows])
    gl = np.array([r["gdop_linear"] for r in rows])
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5))
    for col, (key, unit) in enumerate(
        (("rms_wdot", "rad/s$^2$"), ("rms_w", "rad/s"), ("rms_p", "m/s$^2$"))
    ):
        y = np.array([r[key] for r in rows])
        part = gl if key == "rms_p" else ga
        for row, (x, name) in enumerate(
            ((g, "GDOP"), (part, "GDOP " + ("linear" if key == "rms_p" else "angular")))
        ):
            ax = axes[row, col]
            ax.scatter(x, y)
            for r, xi, yi in zip(rows, x, y):
                ax.annotate(r["layout"].replace("hm2017-", ""), (xi, yi), fontsize=7)
            if key != "rms_w":
                pred = np.array([r["pred_" + key[4:]] for r in rows])
                ax.scatter(x, pred, marker="x", color="r", label="predicted from S")
                ax.legend(fontsize=7)
            ax.set_xlabel(name)
            ax.set_ylabel(f"{key} ({unit})")
    fig.suptitle("RMS estimation error against GDOP and its parts (tumble, ADXL345)")
    fig.tight_layout()
    save_figure(fig, path)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--edge", type=float, default=0.05)
    parser.add_argument("--search", type=Path, default=Path("results/search"))
    parser.add_argument("--out", type=Path, default=Path("results/gdop_vs_error"))
    add_engine_arguments(parser)
    args = parser.parse_args(argv)
    record = provenance.start(argv)
    model = SensorModel.adxl345()
    engine = Engine.from_args(args)  # where the runs go (docs/sweep.md)
    rows = []
    for label, layout in candidate_layouts(args.search):
        try:
            m = layout_in_metres(layout, args.edge)
            metrics = analyse(layout)  # normalised GDOP, as the paper compares
        except GfoptError as exc:
            print(f"skip {label}: {exc}")
            continue
        rows.append(layout_row(label, layout, m, metrics, args, model, engine))
        print(rows[-1])
    engine.close()
    if not rows:
        raise SystemExit("no layouts")
    stats = rank_statistics(rows, args.seeds)
    summary = {
        "edge_m": args.edge,
        "duration_s": args.duration,
        "seeds": args.seeds,
        "scenario": "tumble",
        "estimator": "recursive",
        "rows": rows,
        "stats": stats,
    }
    write_text_atomic(args.out / "summary.json", json.dumps(summary, indent=2) + "\n")
    csv = [",".join(TABLE_COLUMNS)] + [",".join(str(r[h]) for h in TABLE_COLUMNS) for r in rows]
    write_text_atomic(args.out / "table.csv", "\n".join(csv) + "\n")
    md = markdown_table(rows, stats, args)
    write_text_atomic(args.out / "table.md", "\n".join(md) + "\n")
    print("\n".join(md))
    plot_errors(rows, args.out / "gdop_vs_error.png")
    record.write(args.out, seeds=range(args.seeds))


if __name__ == "__main__":
    main()
