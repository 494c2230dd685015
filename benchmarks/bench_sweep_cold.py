"""A small sweep from cold: 8 searches (9 and 12 elements, 128 starts, seeds 1-4) on 1 and on 2
embedded workers, the cluster's start and each worker's set-up included.

Run:  .venv/bin/python benchmarks/bench_sweep_cold.py [--repeats 1]

The wall time runs from `gfopt.sweep.run_sweep`'s call (the cluster starts inside it) to its
return; the start-up (cluster start and worker set-up, `SweepReport.start_seconds`) is reported
apart, with the tasks' own seconds and the compilations (or persistent-cache loads) they counted.
The persistent compilation cache is whatever `$GFOPT_CACHE_DIR` holds (warm after a first
run).  The runs alternate between 1 and 2 workers; medians over the repeats.  Target: 2 workers
>= 1.5x faster than 1, start included, on two cores.  The load average is printed: on a machine
where the two workers do not each get a core, no speed-up can show.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from gfopt.sweep import parse_spec, read_results, run_sweep

SPEC = (
    'name = "b8"\ntask = "search"\n[grid]\nsensors = [9, 12]\nstarts = [128]\nseed = [1, 2, 3, 4]\n'
)


def one(spec, workers: int) -> dict:
    folder = Path(tempfile.mkdtemp(prefix="gfopt-sweep-cold-"))
    try:
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        report = run_sweep(spec, folder, workers=workers)
        wall = time.perf_counter() - t0
        rows = read_results(folder)
        if not (rows.status == "ok").all():
            raise SystemExit(f"a task failed: {rows.error.tolist()}")
        return {
            "wall": wall,
            "start": report.start_seconds,
            "tasks": float(rows.seconds.sum()),
            "compiles": int(rows.jax_compiles.sum()),
            "load": load,
        }
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args(argv)
    spec = parse_spec(SPEC)
    runs: dict[int, list[dict]] = {1: [], 2: []}
    print("| workers | wall s | start-up s | tasks' own s | compilations | load (1 min) |")
    print("|---:|---:|---:|---:|---:|---:|")
    for _ in range(args.repeats):
        for workers in (1, 2):
            r = one(spec, workers)
            runs[workers].append(r)
            print(
                f"| {workers} | {r['wall']:.1f} | {r['start']:.1f} | {r['tasks']:.1f} | "
                f"{r['compiles']} | {r['load']:.2f} |",
                flush=True,
            )
    w1 = statistics.median(r["wall"] for r in runs[1])
    w2 = statistics.median(r["wall"] for r in runs[2])
    print(
        f"\nmedian wall: 1 worker {w1:.1f} s, 2 workers {w2:.1f} s, speed-up {w1 / w2:.2f}x "
        "(target >= 1.5x, start-up included)"
    )


if __name__ == "__main__":
    main()
