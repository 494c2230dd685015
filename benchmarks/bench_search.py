"""Benchmark of `gfopt search`: targets of the layout-search issue, in one table.

Run:  .venv/bin/python benchmarks/bench_search.py [--quick]

Prints and writes (atomically) results/search/bench_search.md and .csv:

1. four triaxial chips reach sqrt(9/8) within 1e-6, decoupled (exact check);
2. the default `gfopt search --sensors 12` (a fresh process: compile included):
   wall time, GDOP, kappa, bounds with and without decoupling, and a longer
   run for the best 12-element layout;
3. N in {6, 9, 12, 15, 18, 24}: best found against the bound, free and aligned;
4. a scipy SLSQP multistart on the same objective, constraints and starts:
   time each needs to reach the same GDOP, ratio in the same run, medians
   over seeds.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.optimize

import gfopt
from gfopt._atomic import write_text_atomic
from gfopt.interchange import read_layout, write_layout
from gfopt.search import SearchProblem, search
from gfopt.search._continuous import random_starts
from gfopt.search._mounts import MOUNTS
from gfopt.study import provenance

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "search"
SQRT_9_8 = math.sqrt(9 / 8)


# -- the baseline a user would write: numpy + scipy SLSQP -----------------------
def _np_geometry(x, slots, n):
    m = MOUNTS["surface"]
    u = x[: 2 * n].reshape(n, 2)
    r = m.base[slots] + np.einsum("nk,nkd->nd", np.sin(u), m.tangents[slots])
    v = x[2 * n :].reshape(n, 3)
    th = v / np.linalg.norm(v, axis=1, keepdims=True)
    return r, th


def _np_terms(x, slots, n):
    r, th = _np_geometry(x, slots, n)
    J = np.concatenate([np.cross(r, th), th], 1)
    dot = np.sum(r * th, 1)
    K = np.concatenate(
        [
            th * r - dot[:, None],
            np.stack(
                [th[:, 0] * r[:, 1] + th[:, 1] * r[:, 0], th[:, 0] * r[:, 2] + th[:, 2] * r[:, 0],
                 th[:, 1] * r[:, 2] + th[:, 2] * r[:, 1]], 1),
        ],
        1,
    )
    M = J.T @ J + 1e-12 * np.eye(6)
    return np.trace(np.linalg.inv(M)), np.linalg.solve(M, J.T @ K).ravel()


def scipy_multistart(n, x0s, slots, target, time_cap):
    """SLSQP from each start in turn.

    Returns ``(seconds to reach GDOP <= target or None, best GDOP, seconds
    when that best was reached, seconds spent)``.
    """
    t0 = time.perf_counter()
    best = math.inf
    reached = None
    t_best = math.nan
    for x0, s in zip(x0s, slots):
        res = scipy.optimize.minimize(
            lambda x, s=s: _np_terms(x, s, n)[0],
            x0,
            method="SLSQP",
            constraints=[{"type": "eq", "fun": lambda x, s=s: _np_terms(x, s, n)[1]}],
            options={"maxiter": 300, "ftol": 1e-12},
        )
        f, c = _np_terms(res.x, s, n)
        if np.max(np.abs(c)) <= 1e-8 and math.sqrt(f) < best:
            best, t_best = math.sqrt(f), time.perf_counter() - t0
        if reached is None and best <= target:
            reached = time.perf_counter() - t0
            break
        if time.perf_counter() - t0 > time_cap:
            break
    return reached, best, t_best, time.perf_counter() - t0


# -- sections -----------------------------------------------------------------------
def chips4():
    r = search(SearchProblem(4, triaxial=True), starts=64, seed=0)
    return {
        "gdop": r.gdop,
        "error": abs(r.gdop - SQRT_9_8),
        "kappa": r.kappa,
        "exact_decoupled": bool(r.symbolic and r.symbolic["decoupled_angular"] and r.symbolic["decoupled_linear"]),
        "seconds": r.seconds,
    }


def default_run():
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s12.json"
        exe = Path(sys.executable).with_name("gfopt")
        t0 = time.perf_counter()
        proc = subprocess.run([str(exe), "search", "--sensors", "12", "-o", str(path), "--quiet"],
                              capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode:
            raise SystemExit(proc.stderr)
        layout = read_layout(path)
    m = gfopt.analyse(layout)
    return {"wall": wall, "gdop": m.gdop, "kappa": m.kappa, "coupling": m.coupling_label}


def best12(starts):
    r = search(SearchProblem(12), starts=starts, seed=1)
    write_layout(r.layout.replace(name="search-n12-best"), OUT / "best-n12.json")
    return r


def table(ns, starts):
    rows = []
    for n in ns:
        for aligned in (False, True):
            # Six elements cannot be fully decoupled (J is square): angular only.
            decouple = "angular" if n == 6 else "full"
            r = search(SearchProblem(n, aligned=aligned, decouple=decouple), starts=starts, seed=0)
            rows.append({
                "N": n,
                "directions": "aligned" if aligned else "free",
                "decouple": decouple,
                "gdop": r.gdop,
                "kappa": r.kappa,
                "decoupled": r.feasible,
                "bound": r.bounds.best,
                "bound_uncoupled": r.bounds.best_uncoupled,
                "relaxation": r.bounds.relaxation,
                "gap_pct": 100 * (r.gdop - r.bounds.best) / r.bounds.best,
                "starts": r.starts,
                "seconds": r.seconds,
            })
            print(f"  N={n:2d} {rows[-1]['directions']:7s} GDOP {r.gdop:.6f} kappa {r.kappa:.4f} "
                  f"bound {r.bounds.best:.6f} decoupled {r.feasible} {r.seconds:.1f}s", flush=True)
    return rows


def baseline(seeds, starts, cap):
    """gfopt against SLSQP on the same starts; both must reach the same GDOP."""
    n = 12
    p = SearchProblem(n)
    search(p, starts=64, seed=99)  # compile once, outside the timed runs
    out = []
    for seed in seeds:
        import jax

        t0 = time.perf_counter()
        r = search(p, starts=starts, seed=seed, relaxation=False)
        t_gf = time.perf_counter() - t0
        # The same starts gfopt drew (its random starts for this seed, batch by batch).
        xs, ss = [], []
        key = jax.random.PRNGKey(seed)
        for b in range(math.ceil(starts / 64)):
            x, s, _ = random_starts(p, jax.random.fold_in(key, b), 64)
            xs.append(np.asarray(x)), ss.append(np.asarray(s))
        x0s, slots = np.concatenate(xs)[:starts], np.concatenate(ss)[:starts]
        target = r.gdop + 1e-6
        reached, best_sp, t_best, spent = scipy_multistart(n, x0s, slots, target, cap)
        if reached is None:
            # SLSQP never got there: compare at the GDOP SLSQP did reach, which
            # it took t_best to reach and gfopt at most t_gf (it went further):
            # the ratio is then a lower bound.
            out.append({"seed": seed, "gfopt_s": t_gf, "gfopt_gdop": r.gdop, "scipy_s": None,
                        "scipy_gdop": best_sp, "scipy_spent": spent, "scipy_best_s": t_best,
                        "ratio_lower": t_best / t_gf})
        else:
            out.append({"seed": seed, "gfopt_s": t_gf, "gfopt_gdop": r.gdop, "scipy_s": reached,
                        "scipy_gdop": best_sp, "scipy_spent": spent, "scipy_best_s": t_best,
                        "ratio_lower": reached / t_gf})
        print(f"  seed {seed}: gfopt {t_gf:.1f}s -> {r.gdop:.6f}; SLSQP "
              f"{'reached in %.1fs' % reached if reached else 'not reached in %.0fs' % spent} "
              f"(best {best_sp:.6f})", flush=True)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer sizes, starts and seeds (~4 min)")
    args = ap.parse_args(argv)
    quick = args.quick
    record = provenance.start(argv)
    t_all = time.perf_counter()
    print("1. four triaxial chips", flush=True)
    c4 = chips4()
    print("2. default run (fresh process)", flush=True)
    d = default_run()
    print("   best 12-element search", flush=True)
    b = best12(256 if quick else 1024)
    print("3. table", flush=True)
    rows = table([6, 12] if quick else [6, 9, 12, 15, 18, 24], 64 if quick else 128)
    print("4. SLSQP baseline", flush=True)
    base = baseline([0] if quick else [0, 1, 2], 64, 60 if quick else 90)

    ratios = [r["ratio_lower"] for r in base]
    lines = ["# gfopt search benchmark", "",
             f"Command: `.venv/bin/python benchmarks/bench_search.py{' --quick' if quick else ''}`; "
             f"total {time.perf_counter() - t_all:.0f} s.", "",
             "## Targets", "",
             "| target | measured | met |", "|---|---|---|",
             f"| 4 triaxial chips: GDOP = sqrt(9/8) within 1e-6, decoupled | GDOP {c4['gdop']:.9f} "
             f"(error {c4['error']:.1e}), exact decoupling {c4['exact_decoupled']} | "
             f"{'yes' if c4['error'] < 1e-6 and c4['exact_decoupled'] else 'NO'} |",
             f"| 12 elements, decoupled, GDOP <= 1.035 | GDOP {b.gdop:.7f}, kappa {b.kappa:.6f}, "
             f"coupling {b.metrics.coupling_label} | {'yes' if b.feasible and b.gdop <= 1.035 else 'NO'} |",
             f"| default `gfopt search --sensors 12` <= 60 s wall | {d['wall']:.1f} s, GDOP {d['gdop']:.7f}, "
             f"coupling {d['coupling']} | {'yes' if d['wall'] <= 60 else 'NO'} |",
             f"| gfopt >= 10x faster than SLSQP multistart (median) | {statistics.median(ratios):.1f}x"
             f"{' (lower bound: SLSQP never reached it)' if any(r['scipy_s'] is None for r in base) else ''} | "
             f"{'yes' if statistics.median(ratios) >= 10 else 'NO'} |",
             "",
             "## 12 elements: bounds", "",
             f"best found GDOP {b.gdop:.7f} (kappa {b.kappa:.6f}), decoupled {b.feasible}; "
             f"certified lower bound with decoupling {b.bounds.best:.7f}, without {b.bounds.best_uncoupled:.7f} "
             f"(analytic {b.bounds.analytic:.6f}; relaxation over the candidate grid with J^T K = 0: "
             f"{b.bounds.relaxation:.7f}, without: {b.bounds.relaxation_uncoupled:.7f}; dual certificate "
             f"over the whole surface {b.bounds.certified:.7f}).", "",
             "## Best found against the bound (surface mount)", "",
             "Bound: the largest valid over the whole design space (analytic trace bound, dual "
             "certificate); N = 6 asks for angular decoupling only, as full decoupling of 6 elements "
             "is impossible.", "",
             "| N | directions | decouple | GDOP | kappa | decoupled | bound | gap % | starts | time s |",
             "|---:|---|---|---:|---:|---|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['N']} | {r['directions']} | {r['decouple']} | {r['gdop']:.6f} | {r['kappa']:.4f} | "
                     f"{'yes' if r['decoupled'] else 'NO'} | {r['bound']:.6f} | {(r['gap_pct'] if abs(r['gap_pct']) > 1e-9 else 0.0):.2f} | "
                     f"{r['starts']} | {r['seconds']:.1f} |")
    lines += ["", "## SLSQP baseline (12 elements, decouple full, same starts)", "",
              "| seed | gfopt s | gfopt GDOP | SLSQP s to reach gfopt's GDOP | SLSQP best GDOP (s to reach it) | ratio |",
              "|---:|---:|---:|---:|---:|---:|"]
    for r in base:
        lines.append(f"| {r['seed']} | {r['gfopt_s']:.2f} | {r['gfopt_gdop']:.6f} | "
                     f"{'%.1f' % r['scipy_s'] if r['scipy_s'] else 'not reached in %.0f' % r['scipy_spent']} | "
                     f"{r['scipy_gdop']:.6f} ({r['scipy_best_s']:.1f}) | {'' if r['scipy_s'] else '>='}{r['ratio_lower']:.1f} |")
    lines += ["", f"Median ratio {'>= ' if any(r['scipy_s'] is None for r in base) else ''}"
              f"{statistics.median(ratios):.1f}x.  Ratio = SLSQP's time to reach the GDOP both reached "
              "(gfopt's, or SLSQP's best when SLSQP never reached gfopt's) over gfopt's whole search time "
              "(64 starts, exploration + polish, no relaxation; compiled once before timing — the cold "
              "default run above includes compilation)."]
    text = "\n".join(lines) + "\n"
    print(text)
    OUT.mkdir(parents=True, exist_ok=True)
    write_text_atomic(OUT / "bench_search.md", text)
    csv = ["N,directions,decouple,gdop,kappa,decoupled,bound,bound_uncoupled,gap_pct,starts,seconds"]
    csv += [f"{r['N']},{r['directions']},{r['decouple']},{r['gdop']!r},{r['kappa']!r},{r['decoupled']},{r['bound']!r},"
            f"{r['bound_uncoupled']!r},{r['gap_pct']!r},{r['starts']},{r['seconds']!r}" for r in rows]
    write_text_atomic(OUT / "bench_search.csv", "\n".join(csv) + "\n")
    write_text_atomic(OUT / "bench_search.json", json.dumps(
        {"chips4": c4, "default": d, "best12": {"gdop": b.gdop, "kappa": b.kappa, "bounds": b.bounds.as_dict()},
         "table": rows, "baseline": base}, indent=2))
    record.write(OUT, seeds=sorted({0, 1, 99, *(r["seed"] for r in base)}))


if __name__ == "__main__":
    main()
