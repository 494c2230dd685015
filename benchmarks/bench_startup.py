"""Start-up time of the `gfopt` command, against `python -c "import numpy"` in the same run.

Run:  .venv/bin/python benchmarks/bench_startup.py [--repeats 15] [--tree PATH]

Each command runs in a fresh interpreter `--repeats` times, interleaved with the
baseline (so that a busy machine slows both alike); the table gives the median
wall time of each and its ratio to the baseline's median.  `--tree` runs the
gfopt found in another checkout (its directory goes first on PYTHONPATH), which
gives the before/after figures of a change from one command.

Targets (issue 9, item 6): `gfopt --help` <= 2x, `gfopt show hm2017-proposed`
and `gfopt catalogue` <= 6x the baseline.  Exit status 1 when one is missed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

BASELINE = ("import numpy", [sys.executable, "-c", "import numpy"])
#: (label, gfopt arguments, target ratio to the baseline)
COMMANDS = (
    ("gfopt --help", ["--help"], 2.0),
    ("gfopt --version", ["--version"], None),
    ("gfopt show hm2017-proposed", ["show", "hm2017-proposed"], 6.0),
    ("gfopt catalogue", ["catalogue"], 6.0),
    ("gfopt equations hm2017-a3", ["equations", "hm2017-a3"], None),
)


def wall_time(argv: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--tree", type=Path, default=Path(__file__).resolve().parents[1],
                        help="checkout whose gfopt is timed (default: this one)")
    args = parser.parse_args()
    env = dict(os.environ, PYTHONPATH=str(args.tree.resolve()))
    runs = {label: [] for label, *_ in (BASELINE, *COMMANDS)}
    for argv in (BASELINE[1], *([sys.executable, "-m", "gfopt", *a] for _, a, _ in COMMANDS)):
        wall_time(argv, env)  # warm the file cache (and the .pyc files) once
    for _ in range(args.repeats):
        runs[BASELINE[0]].append(wall_time(BASELINE[1], env))
        for label, gfopt_args, _ in COMMANDS:
            runs[label].append(wall_time([sys.executable, "-m", "gfopt", *gfopt_args], env))
    base = statistics.median(runs[BASELINE[0]])
    print(f"gfopt from {args.tree.resolve()}; medians of {args.repeats} runs")
    print(f"{'command':32s} {'median s':>9s} {'ratio':>7s} {'target':>7s}")
    print(f"{'python -c import numpy':32s} {base:9.3f} {1.0:7.2f}")
    missed = 0
    for label, _, target in COMMANDS:
        t = statistics.median(runs[label])
        ok = "" if target is None else ("ok" if t / base <= target else "MISSED")
        missed += ok == "MISSED"
        tgt = "" if target is None else f"<= {target:g}x"
        print(f"{label:32s} {t:9.3f} {t / base:7.2f} {tgt:>7s} {ok}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
