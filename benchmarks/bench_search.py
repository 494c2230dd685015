"""Benchmark of `gfopt search`: targets of the layout-search issue, in one table.

Run:  .venv/bin/python benchmarks/bench_search.py [--quick]
      .venv/bin/python benchmarks/bench_search.py --cache-only   (section 2's default runs alone, ~1.5 min)

Prints and writes (atomically) results/search/bench_search.md, .csv and .json:

1. four triaxial chips reach sqrt(9/8) within 1e-6, decoupled (exact check);
2. the default `gfopt search --sensors 12` four times, in fresh processes
   sharing a cache that is empty before the first (first: compiling and the
   relaxations' solves included; then loaded from the cache); `--mount interior` with its bounds inside the time limit;
   a longer run for the best 12-element layout;
3. N in {6, 9, 12, 15, 18, 24}: best found against the bound, free and aligned;
4. baselines on the same objective, constraints and starts, each given exact
   derivatives by JAX (jit-compiled gradient, constraint Jacobian, and for
   IPOPT the Hessians): scipy SLSQP and IPOPT (cyipopt).  Time each needs to
   reach a decoupled GDOP <= 1.035, ratios in the same run, medians over seeds.
"""

from __future__ import annotations

import argparse
import json
import math
import os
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
from gfopt.search._cache import CACHE_ENV
from gfopt.search._continuous import random_starts
from gfopt.search._model import DesignSpace
from gfopt.study import provenance

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "search"
SQRT_9_8 = math.sqrt(9 / 8)


# -- baselines: the same objective and constraints, exact JAX derivatives ---------------
class ExactProblem:
    """GDOP^2 + gauge and the decoupling rows of one design, with jit-compiled derivatives.

    The same functions gfopt's own solver minimises (``DesignSpace.objective``
    and ``gauge``), differentiated by JAX: gradient, constraint Jacobian and
    the Hessians IPOPT asks for.  One compilation serves every start (the
    slot choice is data).
    """

    def __init__(self, problem):
        import jax
        import jax.numpy as jnp

        space = DesignSpace(problem)
        zeros = jnp.zeros(problem.n_units, jnp.int32)

        def f(x, slots):
            return space.objective(x, slots, zeros)[0] + space.gauge(x)

        def c(x, slots):
            return space.objective(x, slots, zeros)[1]

        self.f = jax.jit(f)
        self.grad = jax.jit(jax.grad(f))
        self.c = jax.jit(c)
        self.jac = jax.jit(jax.jacfwd(c))
        self.hess = jax.jit(jax.hessian(f))
        self.con_hess = jax.jit(
            lambda x, slots, v: jax.hessian(lambda y: jnp.dot(v, c(y, slots)))(x)
        )
        self.gdop = jax.jit(lambda x, slots: space.figures(x, slots, zeros)[0])

    def numpy(self, fn, slots):
        return lambda x, *rest: np.asarray(fn(x, slots, *rest), dtype=np.float64)


def _solve_one(method, ep, x0, slots):
    """One local solve with exact derivatives; returns the final x."""
    fun, jac = ep.numpy(ep.f, slots), ep.numpy(ep.grad, slots)
    con = {"type": "eq", "fun": ep.numpy(ep.c, slots), "jac": ep.numpy(ep.jac, slots)}
    if method == "SLSQP":
        return scipy.optimize.minimize(
            fun,
            x0,
            jac=jac,
            method="SLSQP",
            constraints=[con],
            options={"maxiter": 300, "ftol": 1e-12},
        ).x
    import cyipopt

    con["hess"] = ep.numpy(ep.con_hess, slots)
    return cyipopt.minimize_ipopt(
        fun,
        x0,
        jac=jac,
        hess=ep.numpy(ep.hess, slots),
        constraints=[con],
        options={"max_iter": 300, "tol": 1e-10, "print_level": 0},
    ).x


def multistart(method, ep, x0s, slots, target, time_cap):
    """`method` from each start in turn, until a decoupled design reaches `target`.

    Returns ``(seconds to reach GDOP <= target or None, best GDOP, seconds
    when that best was reached, seconds spent, starts used)``.
    """
    t0 = time.perf_counter()
    best, reached, t_best, used = math.inf, None, math.nan, 0
    for x0, s in zip(x0s, slots):
        x = _solve_one(method, ep, x0, s)
        used += 1
        viol = float(np.max(np.abs(np.asarray(ep.c(x, s)))))
        g = float(ep.gdop(x, s))
        if viol <= 1e-8 and g < best:
            best, t_best = g, time.perf_counter() - t0
        if best <= target:
            reached = time.perf_counter() - t0
            break
        if time.perf_counter() - t0 > time_cap:
            break
    return reached, best, t_best, time.perf_counter() - t0, used


# -- sections -----------------------------------------------------------------------
def chips4():
    r = search(SearchProblem(4, triaxial=True), starts=64, seed=0)
    return {
        "gdop": r.gdop,
        "error": abs(r.gdop - SQRT_9_8),
        "kappa": r.kappa,
        "check": r.check.kind,
        "exact_decoupled": bool(r.check.kind == "exact" and r.check.angular and r.check.linear),
        "seconds": r.seconds,
    }


#: Runs of the default command: the first with an empty cache, then the warm ones.
DEFAULT_RUNS = 4


def default_runs():
    """`gfopt search --sensors 12` in fresh processes sharing a cache, empty before the first."""
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, CACHE_ENV: str(Path(tmp) / "jax-cache")}
        exe = Path(sys.executable).with_name("gfopt")
        for k in range(DEFAULT_RUNS):
            path = Path(tmp) / f"s12-{k}.json"
            load = os.getloadavg()[0]
            t0 = time.perf_counter()
            proc = subprocess.run(
                [str(exe), "search", "--sensors", "12", "-o", str(path), "--json"],
                capture_output=True,
                text=True,
                env=env,
            )
            wall = time.perf_counter() - t0
            if proc.returncode:
                raise SystemExit(proc.stderr)
            summary = json.loads(proc.stdout)
            m = gfopt.analyse(read_layout(path))
            runs.append(
                {
                    "wall": wall,
                    "search_s": summary["seconds"],
                    "gdop": m.gdop,
                    "kappa": m.kappa,
                    "coupling": m.coupling_label,
                    "load_1min": load,
                }
            )
            print(
                f"  run {k + 1}: {wall:.1f} s wall, GDOP {m.gdop:.7f}, load average {load:.2f}",
                flush=True,
            )
    return runs


def _warm_median(runs) -> float:
    return statistics.median(r["wall"] for r in runs[1:])


def cache_table(runs) -> str:
    """The default runs as a table: wall, search time, GDOP, load average at the start."""
    first, second = runs[:2]
    lines = [
        "| run | cache | wall s | search s | GDOP | load average (1 min) |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for k, r in enumerate(runs):
        lines.append(
            f"| {k + 1} | {'empty' if k == 0 else 'filled'} | {r['wall']:.1f} | "
            f"{r['search_s']:.1f} | {r['gdop']:.7f} | {r['load_1min']:.2f} |"
        )
    lines += [
        "",
        f"second / first: {second['wall'] / first['wall']:.2f}; median of the "
        f"{len(runs) - 1} warm runs {_warm_median(runs):.1f} s; target: second <= 10 s wall "
        f"({'met' if second['wall'] <= 10 else 'NOT met'}).",
    ]
    return "\n".join(lines) + "\n"


def interior(starts):
    """`--mount interior`: the whole search, bounds included, inside the time limit."""
    t0 = time.perf_counter()
    r = search(SearchProblem(12, mount="interior"), starts=starts, seed=0, time_limit=30)
    return {
        "wall": time.perf_counter() - t0,
        "gdop": r.gdop,
        "feasible": r.feasible,
        "certified": r.bounds.certified,
        "bound": r.bounds.best,
    }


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
            rows.append(
                {
                    "N": n,
                    "directions": "aligned" if aligned else "free",
                    "decouple": decouple,
                    "gdop": r.gdop,
                    "kappa": r.kappa,
                    "decoupled": r.feasible,
                    "bound": r.bounds.best,
                    "bound_source": r.bounds.best_source,
                    "bound_uncoupled": r.bounds.best_uncoupled,
                    "relaxation": r.bounds.relaxation,
                    "gap_pct": None if r.gap is None else 100 * r.gap / r.bounds.best,
                    "check": r.check.kind,
                    "starts": r.starts,
                    "seconds": r.seconds,
                }
            )
            print(
                f"  N={n:2d} {rows[-1]['directions']:7s} GDOP {r.gdop:.6f} kappa {r.kappa:.4f} "
                f"bound {r.bounds.best:.6f} decoupled {r.feasible} {r.seconds:.1f}s",
                flush=True,
            )
    return rows


BASELINES = ("SLSQP", "IPOPT")


def baseline(seeds, starts, target, cap):
    """gfopt against SLSQP and IPOPT (exact JAX derivatives) on the same starts and target."""
    n = 12
    p = SearchProblem(n)
    search(p, starts=64, seed=99, relaxation=False)  # compile once, outside the timed runs
    ep = ExactProblem(p)
    out = []
    for seed in seeds:
        import jax

        # The starts gfopt draws for this seed (no relaxation seeds), batch by batch.
        xs, ss = [], []
        key = jax.random.PRNGKey(seed)
        for b in range(math.ceil(starts / 64)):
            x, s, _ = random_starts(p, jax.random.fold_in(key, b), 64)
            xs.append(np.asarray(x)), ss.append(np.asarray(s))
        x0s, slots = np.concatenate(xs)[:starts], np.concatenate(ss)[:starts]
        if seed == seeds[0]:  # compile the baselines' derivatives outside the timed runs
            for method in BASELINES:
                _solve_one(method, ep, x0s[0], slots[0])
        t0 = time.perf_counter()
        r = search(p, starts=starts, seed=seed, relaxation=False, certify=False)
        t_gf = time.perf_counter() - t0
        row = {
            "seed": seed,
            "target": target,
            "gfopt_s": t_gf,
            "gfopt_gdop": r.gdop,
            "gfopt_reached": bool(r.feasible and r.gdop <= target),
        }
        for method in BASELINES:
            reached, best, t_best, spent, used = multistart(method, ep, x0s, slots, target, cap)
            row[method] = {
                "reached_s": reached,
                "best_gdop": best,
                "best_s": t_best,
                "spent_s": spent,
                "starts_used": used,
                "ratio": None if reached is None else reached / t_gf,
                "ratio_lower": (reached if reached is not None else spent) / t_gf,
            }
            print(
                f"  seed {seed}: gfopt {t_gf:.1f}s -> {r.gdop:.6f}; {method} "
                f"{f'reached in {reached:.1f}s' if reached else f'not reached in {spent:.0f}s'} "
                f"(best {best:.6f}, {used} starts)",
                flush=True,
            )
        out.append(row)
    return out


def _ratio_text(base, method):
    ratios = [r[method]["ratio_lower"] for r in base]
    lower = any(r[method]["reached_s"] is None for r in base)
    return statistics.median(ratios), ("lower bound: " if lower else "")


def _cell(v, fmt="{:.1f}"):
    return "—" if v is None else fmt.format(v)


def report(quick, c4, runs, inner, b, rows, base, total):
    first, second = runs[:2]
    lines = [
        "# gfopt search benchmark",
        "",
        f"Command: `.venv/bin/python benchmarks/bench_search.py{' --quick' if quick else ''}`; "
        f"total {total:.0f} s.",
        "",
        "## Targets",
        "",
        "| target | measured | met |",
        "|---|---|---|",
        f"| 4 triaxial chips: GDOP = sqrt(9/8) within 1e-6, decoupled | GDOP {c4['gdop']:.9f} "
        f"(error {c4['error']:.1e}), decoupling check {c4['check']} | "
        f"{'yes' if c4['error'] < 1e-6 and c4['exact_decoupled'] else 'NO'} |",
        f"| 12 elements, decoupled, GDOP <= 1.035 | GDOP {b.gdop:.7f}, kappa {b.kappa:.6f}, "
        f"coupling {b.metrics.coupling_label} | {'yes' if b.feasible and b.gdop <= 1.035 else 'NO'} |",
        f"| default `gfopt search --sensors 12` <= 60 s wall (empty compilation cache) | "
        f"{first['wall']:.1f} s, GDOP {first['gdop']:.7f}, coupling {first['coupling']} | "
        f"{'yes' if first['wall'] <= 60 else 'NO'} |",
        f"| the same command again <= 10 s wall (compilation cache filled) | "
        f"{second['wall']:.1f} s (search {second['search_s']:.1f} s), GDOP {second['gdop']:.7f}; "
        f"median of {len(runs) - 1} warm runs {_warm_median(runs):.1f} s | "
        f"{'yes' if second['wall'] <= 10 else 'NO'} |",
        f"| load average (1 min) at the start of the runs | "
        f"{', '.join(format(r['load_1min'], '.2f') for r in runs)} | reported |",
        f"| `--mount interior`, 12 elements, bounds inside `--time-limit 30` | "
        f"{inner['wall']:.1f} s in all, GDOP {inner['gdop']:.6f}, certified bound "
        f"{inner['certified']:.6f} | {'yes' if inner['wall'] <= 60 else 'NO'} |",
    ]
    for method in BASELINES:
        med, lower = _ratio_text(base, method)
        lines.append(
            f"| time to GDOP <= {base[0]['target']} against {method} (exact JAX derivatives), "
            f"median | {med:.2f}x ({lower}{method} time / gfopt time) | reported |"
        )
    lines += [
        "",
        "## 12 elements: bounds",
        "",
        f"best found GDOP {b.gdop:.7f} (kappa {b.kappa:.6f}), decoupled {b.feasible}; "
        f"best lower bound with decoupling {b.bounds.best:.7f} ({b.bounds.best_source}), "
        f"without {b.bounds.best_uncoupled:.7f} (analytic {b.bounds.analytic:.6f}; dual bound "
        f"of the relaxation over the candidate grid with J^T K = 0: {_cell(b.bounds.relaxation, '{:.7f}')}, "
        f"without: {_cell(b.bounds.relaxation_uncoupled, '{:.7f}')}; dual certificate over the "
        f"whole surface {_cell(b.bounds.certified, '{:.7f}')}).",
        "",
        "## Best found against the bound (surface mount)",
        "",
        "Bound: the largest valid over the whole design space (analytic trace bound, dual "
        "certificate); N = 6 asks for angular decoupling only, as full decoupling of 6 elements "
        "is impossible.  No gap is given where no decoupled layout was found.",
        "",
        "| N | directions | decouple | GDOP | kappa | decoupled | check | bound | gap % | starts | time s |",
        "|---:|---|---|---:|---:|---|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        gap = r["gap_pct"]
        gap = None if gap is None else (gap if abs(gap) > 1e-9 else 0.0)
        lines.append(
            f"| {r['N']} | {r['directions']} | {r['decouple']} | {r['gdop']:.6f} | {r['kappa']:.4f} | "
            f"{'yes' if r['decoupled'] else 'NO'} | {r['check']} | {r['bound']:.6f} | "
            f"{_cell(gap, '{:.2f}')} | {r['starts']} | {r['seconds']:.1f} |"
        )
    lines += [
        "",
        f"## Baselines (12 elements, decouple full, the same {base[0]['SLSQP']['starts_used'] and 64} "
        "random starts; exact JAX derivatives)",
        "",
        "Time to the first decoupled layout (residual <= 1e-8) with GDOP <= the target; "
        "gfopt's time is its whole search (exploration of all starts, polish, swaps), the "
        "baselines stop at the first start that reaches the target.",
        "",
        "| seed | gfopt s | gfopt GDOP | "
        + " | ".join(f"{m} s to target | {m} best GDOP (starts) | {m} / gfopt" for m in BASELINES)
        + " |",
        "|---:|---:|---:|" + "---:|---:|---:|" * len(BASELINES),
    ]
    for r in base:
        cells = []
        for m in BASELINES:
            d = r[m]
            cells += [
                _cell(d["reached_s"])
                if d["reached_s"] is not None
                else f"not in {d['spent_s']:.0f}",
                f"{d['best_gdop']:.6f} ({d['starts_used']})",
                ("" if d["reached_s"] is not None else ">=") + f"{d['ratio_lower']:.2f}",
            ]
        lines.append(
            f"| {r['seed']} | {r['gfopt_s']:.2f} | {r['gfopt_gdop']:.6f} | "
            + " | ".join(cells)
            + " |"
        )
    for m in BASELINES:
        med, lower = _ratio_text(base, m)
        lines.append("")
        lines.append(f"Median {m} / gfopt: {lower}{med:.2f}x.")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer sizes, starts and seeds")
    ap.add_argument(
        "--only-baseline", action="store_true", help="section 5 alone (no files written)"
    )
    ap.add_argument(
        "--cache-only",
        action="store_true",
        help="the default runs of section 2 alone (no files written)",
    )
    args = ap.parse_args(argv)
    quick = args.quick
    record = provenance.start(argv)
    t_all = time.perf_counter()
    if args.only_baseline:
        print(baseline([0] if quick else [0, 1, 2], 64, 1.035, 60 if quick else 90))
        return
    if args.cache_only:
        print(cache_table(default_runs()))
        return
    print("1. four triaxial chips", flush=True)
    c4 = chips4()
    print("2. default run, four times (fresh processes, one cache)", flush=True)
    runs = default_runs()
    print("   interior mount", flush=True)
    inner = interior(64)
    print("   best 12-element search", flush=True)
    b = best12(256 if quick else 1024)
    print("3. table", flush=True)
    rows = table([6, 12] if quick else [6, 9, 12, 15, 18, 24], 64 if quick else 128)
    print("4. baselines", flush=True)
    base = baseline([0] if quick else [0, 1, 2], 64, 1.035, 60 if quick else 90)
    text = report(quick, c4, runs, inner, b, rows, base, time.perf_counter() - t_all)
    print(text)
    OUT.mkdir(parents=True, exist_ok=True)
    write_text_atomic(OUT / "bench_search.md", text)
    keys = list(rows[0])
    csv = [",".join(keys)] + [
        ",".join(
            "" if r[k] is None else repr(r[k]) if isinstance(r[k], float) else str(r[k])
            for k in keys
        )
        for r in rows
    ]
    write_text_atomic(OUT / "bench_search.csv", "\n".join(csv) + "\n")
    write_text_atomic(
        OUT / "bench_search.json",
        json.dumps(
            {
                "chips4": c4,
                "default_runs": runs,
                "interior": inner,
                "best12": {"gdop": b.gdop, "kappa": b.kappa, "bounds": b.bounds.as_dict()},
                "table": rows,
                "baselines": base,
            },
            indent=2,
        ),
    )
    record.write(OUT, seeds=sorted({0, 1, 99, *(r["seed"] for r in base)}))


if __name__ == "__main__":
    main()
