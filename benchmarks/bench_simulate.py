"""Speed of gfopt.simulate: sensor-samples per second, and the `gfopt simulate` command end to end.

Run:  .venv/bin/python benchmarks/bench_simulate.py [--repeats 5] [--cli-runs 5]

Prints two tables (medians over repeats, after one warm-up call that compiles):
1. simulate + estimate throughput in sensor-samples/s (samples x elements / wall
   time) for each scenario and estimator, against a baseline measured in the same
   run: the recursive estimator alone written as a plain per-sample NumPy loop (on
   30 s of data), next to the compiled recursive estimator alone.
2. `gfopt simulate hm2017-proposed --duration 30 --rate 100 -o RUN.csv` wall time
   with process start, against `gfopt --help` (interpreter + imports only).
Targets: >= 1e6 sensor-samples/s; the 30-s, 100-Hz, 12-signal command < 5 s.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gfopt import catalogue
from gfopt.simulate import SensorModel, estimate, estimator_matrices, layout_in_metres, simulate


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up (compilation)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def numpy_loop_rk4(S, C, a, h):
    """Baseline: the recursive estimator as a per-sample Python loop."""

    def q(w):
        return np.array([w[0] ** 2, w[1] ** 2, w[2] ** 2, w[0] * w[1], w[0] * w[2], w[1] * w[2]])

    Sw, Cw = S[:3], C[:3]
    w = np.zeros(3)
    out = np.zeros((len(a), 3))
    for k in range(1, len(a)):
        u0, u1 = Sw @ a[k - 1], Sw @ a[k]
        um = 0.5 * (u0 + u1)
        k1 = u0 - Cw @ q(w)
        k2 = um - Cw @ q(w + h / 2 * k1)
        k3 = um - Cw @ q(w + h / 2 * k2)
        k4 = u1 - Cw @ q(w + h * k3)
        w = w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k] = w
    return out


def throughput_table(args) -> None:
    """Table 1: simulate + estimate throughput against the NumPy-loop baseline."""
    layout = layout_in_metres(catalogue.load("hm2017-proposed"))
    n = layout.n_sensors
    rate = 100.0
    model = SensorModel.adxl345()

    print(
        f"1. simulate + estimate, hm2017-proposed ({n} signals), {args.duration:g} s at {rate:g} Hz, "
        f"median of {args.repeats}"
    )
    print(f"{'case':<34}{'seconds':>10}{'sensor-samples/s':>20}{'vs baseline':>14}")
    run = simulate(layout, "rotating-table", 30.0, rate, 0, model)
    S, C = estimator_matrices(layout)
    base_t = median_time(
        lambda: numpy_loop_rk4(S, C, run.readings, 1 / rate), max(1, args.repeats // 2)
    )
    base_rate = run.readings.size / base_t
    print(f"{'baseline: NumPy loop, recursive':<34}{base_t:>10.4f}{base_rate:>20.3e}{1.0:>14.1f}")
    big = simulate(layout, "rotating-table", args.duration, rate, 1, model).readings
    t_est = median_time(lambda: estimate(layout, big, rate, estimator="recursive"), args.repeats)
    print(
        f"{'estimate only: recursive (JAX)':<34}{t_est:>10.4f}{big.size / t_est:>20.3e}"
        f"{big.size / t_est / base_rate:>14.1f}"
    )
    results = {}
    for scenario in ("rotating-table", "tumble"):
        for est_name in ("linear", "recursive", "augmented"):

            def case(scenario=scenario, est_name=est_name):
                r = simulate(layout, scenario, args.duration, rate, 1, model)
                estimate(layout, r.readings, rate, estimator=est_name)
                return r

            samples = simulate(layout, scenario, args.duration, rate, 1, model).readings.size
            t = median_time(case, args.repeats)
            results[(scenario, est_name)] = samples / t
            print(
                f"{scenario + ' + ' + est_name:<34}{t:>10.4f}{samples / t:>20.3e}{samples / t / base_rate:>14.1f}"
            )
    worst = min(results.values())
    print(
        f"slowest case: {worst:.3e} sensor-samples/s (target 1e6: {'met' if worst >= 1e6 else 'NOT met'})"
    )


def command_table(args) -> None:
    """Table 2: the 30-s command end to end against `gfopt --help`."""
    gfopt = shutil.which("gfopt") or str(Path(sys.executable).with_name("gfopt"))
    with tempfile.TemporaryDirectory() as tmp:

        def wall(cmd):
            times = []
            for _ in range(args.cli_runs):
                t0 = time.perf_counter()
                subprocess.run(cmd, check=True, capture_output=True, cwd=tmp)
                times.append(time.perf_counter() - t0)
            return statistics.median(times)

        t_help = wall([gfopt, "--help"])
        t_sim = wall(
            [
                gfopt,
                "simulate",
                "hm2017-proposed",
                "--scenario",
                "rotating-table",
                "--duration",
                "30",
                "--rate",
                "100",
                "--seed",
                "0",
                "-o",
                "run.csv",
            ]
        )
    print()
    print(f"2. command end to end, process start included, median of {args.cli_runs}")
    print(f"{'command':<60}{'seconds':>10}{'ratio':>8}")
    print(f"{'gfopt --help (baseline)':<60}{t_help:>10.3f}{1.0:>8.2f}")
    print(
        f"{'gfopt simulate hm2017-proposed --duration 30 --rate 100 -o':<60}{t_sim:>10.3f}{t_sim / t_help:>8.2f}"
    )
    print(f"target < 5 s: {'met' if t_sim < 5 else 'NOT met'}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cli-runs", type=int, default=5)
    parser.add_argument("--duration", type=float, default=3000.0, help="seconds of data per call")
    args = parser.parse_args(argv)
    throughput_table(args)
    command_table(args)


if __name__ == "__main__":
    main()
