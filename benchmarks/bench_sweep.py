"""Scale-out of `gfopt sweep`: speed-up of 2 workers over 1, scheduling overhead per task, and
what a 1000-task design study on 64 workers would take.

Run:  .venv/bin/python benchmarks/bench_sweep.py [--tasks 16] [--starts 64] [--repeats 2]
                                                  [--overhead-tasks 64]

Everything goes through the real engine (`gfopt.sweep.run_sweep` on an embedded
LocalCluster of processes), measured in this one run:

1. Speed-up: the same 16 independent `search` tasks (4 triaxial chips on the
   surface, `--starts` starts, seeds 0..15) on 1 worker and on 2 workers.  Each
   cluster is started and warmed first (one task per worker of the same shape,
   so each worker has compiled it; the second cluster finds the first one's
   compilations in the persistent cache), then the sweep is timed from
   `run_sweep` to its return, table writes included; the runs alternate between
   the two clusters (`--repeats` each, medians).  Target: >= 1.6x on two cores.
2. Overhead per task: `--overhead-tasks` tiny `simulate` tasks (0.05 s of data)
   on 1 warm worker; overhead = (wall - sum of the tasks' own seconds) / tasks,
   i.e. everything the engine adds: submission, scheduling, transfer, the row,
   the table.  Target: <= 50 ms.
3. Per-task cost of the default design-study task: `search` with 12 elements
   (`--starts` starts) on 1 worker, the first of its shape (compiling) and a
   later one (compiled).
4. Extrapolation to 1000 tasks on 64 workers, from the measured costs: the tasks
   are list-scheduled in grid order onto the first free worker (as the
   scheduler does), each worker pays one compilation per shape, and the
   measured overhead of every task is added on top, as if none of it overlapped
   with the work (an upper bound: the client and the scheduler are one process each).
"""

from __future__ import annotations

import argparse
import heapq
import os
import statistics
import tempfile
import time
from pathlib import Path

from gfopt.sweep import parse_spec, read_results, run_sweep
from gfopt.sweep._cluster import available_cores, connect

SIMULATE = """\
name = "bench-{name}"
task = "simulate"
[grid]
layout = ["hm2017-proposed"]
scenario = ["tumble"]
duration = [{duration}]
seed = {seeds}
"""

SEARCH = """\
name = "bench-search"
task = "search"
[grid]
{units}
starts = [{starts}]
time_limit = [600.0]
seed = {seeds}
"""
CHIPS = "chips = [4]\ntriaxial = [true]"


def search_spec(units: str, starts: int, seeds: list[int]):
    return parse_spec(SEARCH.format(units=units, starts=starts, seeds=seeds))


def simulate_spec(name: str, duration: float, seeds: list[int]):
    return parse_spec(SIMULATE.format(name=name, duration=duration, seeds=seeds))


def timed_sweep(spec, scheduler: str, folder: Path) -> tuple[float, object]:
    t0 = time.perf_counter()
    run_sweep(spec, folder, scheduler=scheduler)
    wall = time.perf_counter() - t0
    df = read_results(folder)
    bad = df[df.status != "ok"]
    if len(bad):
        raise SystemExit(f"benchmark task failed: {bad.error.iloc[0]}")
    return wall, df


def speedup(args, scratch: Path) -> dict[int, dict]:
    """Both clusters up at once; the timed sweeps alternate between them, so a change in
    the machine's load falls on both alike."""
    spec = search_spec(CHIPS, args.starts, list(range(args.tasks)))
    out: dict[int, dict] = {}
    with connect(workers=1) as one, connect(workers=2) as two:
        clients = {1: one, 2: two}
        for w, client in clients.items():
            warm = search_spec(CHIPS, args.starts, list(range(1000, 1000 + w)))
            warm_s, warm_df = timed_sweep(warm, client.scheduler.address, scratch / f"warm{w}")
            out[w] = {
                "warm": warm_s,
                "first": float(warm_df.seconds.max()),
                "warm_compiles": int(warm_df.jax_compiles.sum()),
                "warm_cache_hits": int(warm_df.jax_cache_hits.sum()),
                "walls": [],
            }
        for r in range(args.repeats):
            for w, client in clients.items():
                wall, df = timed_sweep(spec, client.scheduler.address, scratch / f"run{w}-{r}")
                out[w]["walls"].append(wall)
                out[w].setdefault("busy", []).append(float(df.seconds.sum()) / (w * wall))
                out[w].update(
                    task=statistics.median(df.seconds),
                    sum=float(df.seconds.sum()),
                    compiles=int(df.jax_compiles.sum()),
                    workers=df.worker.nunique(),
                )
        for w, client in clients.items():
            metrics = [v["metrics"]["memory"] for v in client.scheduler_info()["workers"].values()]
            out[w]["memory_mib"] = max(metrics) / 2**20
            out[w]["wall"] = statistics.median(out[w]["walls"])
            out[w]["busy_median"] = statistics.median(out[w]["busy"])
    return out


def cluster_start() -> float:
    t0 = time.perf_counter()
    with connect(workers=2):
        return time.perf_counter() - t0


def overhead(args, scratch: Path) -> dict[str, float]:
    spec = simulate_spec("overhead", 0.05, list(range(args.overhead_tasks)))
    with connect(workers=1) as client:
        address = client.scheduler.address
        timed_sweep(simulate_spec("warm", 0.05, [5000]), address, scratch / "owarm")
        wall, df = timed_sweep(spec, address, scratch / "overhead")
    n = len(df)
    return {
        "tasks": n,
        "wall": wall,
        "in_tasks": float(df.seconds.sum()),
        "per_task": (wall - float(df.seconds.sum())) / n,
        "task": statistics.median(df.seconds),
    }


def search_costs(args, scratch: Path) -> dict[str, float]:
    with connect(workers=1) as client:
        spec = search_spec("sensors = [12]", args.starts, [0, 1])
        _, df = timed_sweep(spec, client.scheduler.address, scratch / "search12")
        memory = [v["metrics"]["memory"] for v in client.scheduler_info()["workers"].values()]
    return {
        "first": float(df.seconds.iloc[0]),
        "later": float(df.seconds.iloc[1]),
        "gdop": float(df.gdop.iloc[1]),
        "memory_mib": max(memory) / 2**20,
    }


def makespan(costs: list[float], first_extra: float, workers: int, overhead_s: float) -> float:
    """Greedy list scheduling of `costs` in order onto `workers`; the first task on each
    worker also pays `first_extra` (its compilation); plus the overhead of every task,
    added as if none of it overlapped with the work (an upper bound)."""
    free = [(0.0, w, True) for w in range(workers)]
    heapq.heapify(free)
    end = 0.0
    for cost in costs:
        t, w, fresh = heapq.heappop(free)
        t += cost + (first_extra if fresh else 0.0)
        end = max(end, t)
        heapq.heappush(free, (t, w, False))
    return end + len(costs) * overhead_s


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=16)
    parser.add_argument("--starts", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--overhead-tasks", type=int, default=64)
    args = parser.parse_args(argv)
    print(f"cores available: {available_cores()}, load average at start: {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp)
        # A fresh persistent compilation cache: the first cluster compiles for real.
        os.environ["GFOPT_CACHE_DIR"] = str(scratch / "jax-cache")
        start_s = cluster_start()
        sp = speedup(args, scratch)
        oh = overhead(args, scratch)
        s12 = search_costs(args, scratch)

    print(f"\nembedded cluster of 2 workers: started in {start_s:.2f} s")
    print(
        f"\n1. {args.tasks} independent search tasks (4 triaxial chips, surface, "
        f"{args.starts} starts), warm workers, medians of {args.repeats} alternating runs"
    )
    print(
        f"{'workers':>8} {'warm-up s':>10} {'(executables, from cache)':>26} "
        f"{'sweep wall s':>13} {'runs':>14} {'median task s':>14} {'sum of tasks s':>15} "
        f"{'compiles':>9} {'used':>5} {'busy':>5} {'worker RSS MiB':>15}"
    )
    for w, r in sp.items():
        runs = ", ".join(f"{v:.1f}" for v in r["walls"])
        warm = f"({r['warm_compiles']}, {r['warm_cache_hits']})"
        print(
            f"{w:>8} {r['warm']:>10.2f} {warm:>26} {r['wall']:>13.2f} {runs:>14} "
            f"{r['task']:>14.3f} {r['sum']:>15.2f} {r['compiles']:>9} {r['workers']:>5} "
            f"{r['busy_median']:>5.0%} {r['memory_mib']:>15.0f}"
        )
    print(
        "(busy: the tasks' own seconds over workers x wall, i.e. how much of the time the "
        "engine kept every worker running a task; a median task that is slower on 2 workers "
        "than on 1 means the two processes did not get a core each)"
    )
    ratio = sp[1]["wall"] / sp[2]["wall"]
    print(
        f"speed-up 2 workers / 1 worker: {ratio:.2f}x (target >= 1.6x): "
        f"{'met' if ratio >= 1.6 else 'NOT met'}"
    )

    print(f"\n2. scheduling overhead: {oh['tasks']} tiny simulate tasks on 1 warm worker")
    print(
        f"wall {oh['wall']:.2f} s, in tasks {oh['in_tasks']:.2f} s (median task "
        f"{1e3 * oh['task']:.1f} ms): overhead {1e3 * oh['per_task']:.1f} ms per task "
        f"(target <= 50 ms): {'met' if oh['per_task'] <= 0.05 else 'NOT met'}"
    )

    print(
        f"\n3. search task, 12 elements ({args.starts} starts, no time limit) on 1 worker: "
        f"first (compiling) {s12['first']:.2f} s, later {s12['later']:.2f} s, "
        f"GDOP {s12['gdop']:.7f}; worker RSS after it {s12['memory_mib']:.0f} MiB"
    )

    print(
        "\n4. extrapolation: 1000 tasks on 64 workers (list scheduling of the measured costs, "
        "one compilation per worker, every task's overhead added on top)"
    )
    print(
        f"{'study':<40} {'per task s':>10} {'1 worker h':>11} {'64 workers min':>15} "
        f"{'efficiency':>11}"
    )
    studies = [
        ("search, 12 elements", s12["later"], s12["first"] - s12["later"]),
        ("search, 4 triaxial chips", sp[1]["task"], sp[1]["first"] - sp[1]["task"]),
        ("simulate, 0.05 s of data (tiny)", oh["task"], 0.0),
    ]
    for label, cost, compile_s in studies:
        costs = [cost] * 1000
        serial = 1000 * (cost + oh["per_task"]) + compile_s
        parallel = makespan(costs, max(0.0, compile_s), 64, oh["per_task"])
        ideal = 1000 * cost / 64
        print(
            f"{label:<40} {cost:>10.2f} {serial / 3600:>11.2f} {parallel / 60:>15.2f} "
            f"{ideal / parallel:>10.0%}"
        )
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    print(
        f"(the overhead term alone is 1000 x {1e3 * oh['per_task']:.1f} ms = "
        f"{1000 * oh['per_task']:.0f} s)"
    )


if __name__ == "__main__":
    main()
