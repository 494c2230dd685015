"""Where the time of `gfopt search --sensors 12` goes, stage by stage, cold and warm, against a
previous version of the code in the same run.

Run:  .venv/bin/python benchmarks/bench_search_stages.py [--baseline REV] [--warm 2]

Each run is a fresh interpreter (``--child``) that imports the search, enables the persistent
cache in a folder of its own version (empty for the cold run, then shared by its warm runs),
wraps the search's stage functions of ``gfopt/search/_search.py`` with timers, and calls
``search(SearchProblem(12), time_limit=30)`` as the CLI does; JAX's monitoring events count the
compilations and their seconds (tracing, lowering, XLA), persistent-cache hits apart.  The
baseline is ``git archive REV`` (default: the commit before the search compiled ahead,
``e061fb6~1``) put first on ``PYTHONPATH``, so both versions run in this environment.  Runs
alternate between the versions (cold, cold, then warm pairs) so that both see the same load.

Columns: process start to the end of the imports of ``gfopt.search`` and JAX; each stage's
wall seconds (relax is the cvxpy relaxations, with cvxpy's import; seed, explore, polish, swap;
verify the final analysis); *other* is the rest of ``search()`` (in the newer version: waiting
for the solvers compiled in a thread); compilations (count and summed seconds; the thread's
overlap other stages, so they do not add up to the wall) and persistent-cache hits.  The
tables are medians over the warm runs.  Prints Markdown; ``--json FILE`` keeps the raw runs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

START = time.perf_counter()
ROOT = Path(__file__).resolve().parents[1]
STAGES = ("relax_stage", "seed_stage", "explore_stage", "polish_stage", "swap_stage")
COMPILE_EVENTS = {
    "/jax/core/compile/jaxpr_trace_duration": "trace",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
    "/jax/core/compile/backend_compile_duration": "xla",
}


def child() -> dict:
    """One search in this process; its stage breakdown as a dict (printed as JSON)."""
    import jax
    from jax import monitoring

    from gfopt.search import SearchProblem, _search, enable_compilation_cache

    imported = time.perf_counter() - START
    counts = {"compiles": 0, "compile_s": 0.0, "cache_hits": 0}
    parts = dict.fromkeys(COMPILE_EVENTS.values(), 0.0)

    def on_duration(name: str, seconds: float, **_kw) -> None:
        if name in COMPILE_EVENTS:
            parts[COMPILE_EVENTS[name]] += seconds
            counts["compile_s"] += seconds
        if name == "/jax/core/compile/backend_compile_duration":
            counts["compiles"] += 1

    def on_event(name: str, **_kw) -> None:
        if name == "/jax/compilation_cache/cache_hits":
            counts["cache_hits"] += 1

    monitoring.register_event_duration_secs_listener(on_duration)
    monitoring.register_event_listener(on_event)
    enable_compilation_cache()
    spent = dict.fromkeys((*STAGES, "verify"), 0.0)

    def timed(name, fn):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[name] += time.perf_counter() - t0

        return wrapper

    for name in STAGES:
        setattr(_search, name, timed(name, getattr(_search, name)))
    _search._verified_result = timed("verify", _search._verified_result)
    t0 = time.perf_counter()
    result = _search.search(SearchProblem(12), time_limit=30.0)
    total = time.perf_counter() - t0
    return {
        "imports_s": imported,
        "search_s": total,
        **{k.removesuffix("_stage"): v for k, v in spent.items()},
        "other": total - sum(spent.values()),
        **counts,
        **{f"compile_{k}_s": v for k, v in parts.items()},
        "gdop": result.gdop,
        "jax": jax.__version__,
    }


def run_one(tree: Path | None, cache: Path) -> dict:
    env = {**os.environ, "GFOPT_CACHE_DIR": str(cache)}
    if tree is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(tree), env.get("PYTHONPATH", "")])
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--child"],
        capture_output=True,
        text=True,
        env=env,
        cwd=tree or ROOT,
    )
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise SystemExit(f"bench_search_stages: a run failed:\n{proc.stderr[-2000:]}")
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    row["wall_s"] = wall
    row["load_1min"] = os.getloadavg()[0]
    return row


def baseline_tree(rev: str, folder: Path) -> Path:
    archive = folder / "baseline.tar"
    with archive.open("wb") as out:
        subprocess.run(["git", "-C", str(ROOT), "archive", rev, "gfopt"], stdout=out, check=True)
    tree = folder / "baseline"
    with tarfile.open(archive) as tar:
        tar.extractall(tree, filter="data")
    return tree


COLUMNS = (
    ("wall_s", "wall s", "{:.1f}"),
    ("imports_s", "imports s", "{:.2f}"),
    ("relax", "relax s", "{:.2f}"),
    ("seed", "seed s", "{:.2f}"),
    ("explore", "explore s", "{:.2f}"),
    ("polish", "polish s", "{:.2f}"),
    ("swap", "swap s", "{:.2f}"),
    ("verify", "verify s", "{:.2f}"),
    ("other", "other s", "{:.2f}"),
    ("compiles", "compilations", "{:.0f}"),
    ("compile_s", "compiling s", "{:.1f}"),
    ("cache_hits", "cache hits", "{:.0f}"),
    ("gdop", "GDOP", "{:.7f}"),
)


def table(rows: list[tuple[str, dict]]) -> str:
    lines = [
        "| version | run | " + " | ".join(h for _, h, _ in COLUMNS) + " |",
        "|---|---|" + "---:|" * len(COLUMNS),
    ]
    for label, row in rows:
        cells = [fmt.format(row[key]) for key, _, fmt in COLUMNS]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def median_row(rows: list[dict]) -> dict:
    return {key: statistics.median(r[key] for r in rows) for key, _, _ in COLUMNS}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--baseline", default="e061fb6~1", help="git revision of the baseline")
    parser.add_argument("--warm", type=int, default=2, help="warm runs per version")
    parser.add_argument("--json", type=Path, help="write the raw runs here")
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child()))
        return 0
    with tempfile.TemporaryDirectory(prefix="gfopt-stages-") as tmp:
        folder = Path(tmp)
        versions = {
            f"before ({args.baseline})": baseline_tree(args.baseline, folder),
            "now": None,
        }
        runs: dict[str, list[dict]] = {v: [] for v in versions}
        for k in range(1 + args.warm):
            for label, tree in versions.items():
                cache = folder / f"cache-{list(versions).index(label)}"
                row = run_one(tree, cache)
                runs[label].append(row)
                kind = "cold" if k == 0 else f"warm {k}"
                print(f"  {label}, {kind}: {row['wall_s']:.1f} s", file=sys.stderr, flush=True)
    print("# `gfopt search --sensors 12`, stage by stage\n")
    print("Cold (empty persistent cache):\n")
    print(table([(f"{label} | cold", rs[0]) for label, rs in runs.items()]))
    print("\nWarm (medians over the warm runs):\n")
    print(table([(f"{label} | warm", median_row(rs[1:])) for label, rs in runs.items()]))
    before, now = (runs[label] for label in versions)
    loads = ", ".join(f"{r['load_1min']:.2f}" for rs in runs.values() for r in rs)
    cold = now[0]["wall_s"] / before[0]["wall_s"]
    warm = median_row(now[1:])["wall_s"] / median_row(before[1:])["wall_s"]
    print(f"\nratios now / before: cold wall {cold:.2f}, warm wall {warm:.2f}")
    print(f"load average (1 min) at the end of each run: {loads}")
    if args.json:
        args.json.write_text(json.dumps(runs, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
