"""Start-up time of the `gfopt` command, against `python -c "import numpy"` in the same run.

Run:  .venv/bin/python benchmarks/bench_startup.py [--repeats 15] [--tree PATH]

Each command runs in a fresh interpreter `--repeats` times, interleaved with the
baseline (so that a busy machine slows both alike).  The table gives, for each,
the median wall time and the median CPU time (user + system of the child
process), and their ratios to the baseline's medians.  On a shared machine the
wall times carry the waits for a core; the CPU times do not, so both are shown.
`--tree` runs the gfopt found in another checkout (its directory goes first on
PYTHONPATH), which gives the before/after figures of a change from one command.

Targets (issue 9, item 6): `gfopt --help` <= 2x, `gfopt show hm2017-proposed`
and `gfopt catalogue` <= 6x the baseline.  Exit status 1 when one is missed by
both measures.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

BASELINE = ("python -c 'import numpy'", ["-c", "import numpy"])
#: (label, arguments of the interpreter, target ratio to the baseline)
COMMANDS = (
    ("gfopt --help", ["-m", "gfopt", "--help"], 2.0),
    ("gfopt --version", ["-m", "gfopt", "--version"], None),
    ("gfopt show hm2017-proposed", ["-m", "gfopt", "show", "hm2017-proposed"], 6.0),
    ("gfopt catalogue", ["-m", "gfopt", "catalogue"], 6.0),
    ("gfopt equations hm2017-a3", ["-m", "gfopt", "equations", "hm2017-a3"], None),
)


def timed_run(args: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the child) of one run of the interpreter with `args`."""
    t0 = time.perf_counter()
    # `python -m` puts the working directory first on sys.path: run in the timed tree.
    proc = subprocess.Popen(
        [sys.executable, *args],
        env=env,
        cwd=cwd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(args)} exited with status {proc.returncode}")
    return wall, usage.ru_utime + usage.ru_stime


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument(
        "--tree",
        type=Path,
        default=Path(__file__).resolve().parents[1],
        help="checkout whose gfopt is timed (default: this one)",
    )
    args = parser.parse_args()
    tree = args.tree.resolve()
    env = dict(os.environ, PYTHONPATH=str(tree))
    rows = (BASELINE + (None,), *COMMANDS)
    for _, argv, _ in rows:
        timed_run(argv, env, tree)  # warm the file cache and the .pyc files once
    runs: dict[str, list[tuple[float, float]]] = {label: [] for label, _, _ in rows}
    for _ in range(args.repeats):
        for label, argv, _ in rows:
            runs[label].append(timed_run(argv, env, tree))
    med = {
        label: tuple(statistics.median(v[i] for v in r) for i in (0, 1))
        for label, r in runs.items()
    }
    base_wall, base_cpu = med[BASELINE[0]]
    print(
        f"gfopt from {tree}; medians of {args.repeats} runs; "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    print(f"{'command':28s} {'wall s':>7s} {'ratio':>6s} {'CPU s':>7s} {'ratio':>6s}  target")
    missed = 0
    for label, _, target in rows:
        wall, cpu = med[label]
        verdict = ""
        if target is not None:
            ok = [r <= target for r in (wall / base_wall, cpu / base_cpu)]
            verdict = f"<= {target:g}x: wall {'ok' if ok[0] else 'MISSED'}, CPU {'ok' if ok[1] else 'MISSED'}"
            missed += not any(ok)
        print(
            f"{label:28s} {wall:7.3f} {wall / base_wall:6.2f} {cpu:7.3f} {cpu / base_cpu:6.2f}  {verdict}"
        )
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
