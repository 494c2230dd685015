"""Time for the commands that read a layout file to answer, before and after a change.

Run:  .venv/bin/python benchmarks/bench_layout_io.py [--repeats 3] [--baseline PATH] [--timeout 60]

Each command runs `gfopt` in a fresh interpreter on layout files written here
from fixed seeds: the catalogue's hm2017-proposed; the 6-element layout in
metres of issue 9 item 1 (random positions of a few centimetres, one of which
lies 3e-10 from 2 sqrt(6)/609); 32 random triads (96 elements); 32 triads at
short rational points with exact rotations; the same moved by 5e-10.  With
`--baseline`, the same commands run with the gfopt of another checkout (its
directory first on PYTHONPATH), interleaved with this one's, and the table
gives both medians and their ratio.  A run past `--timeout` seconds is
stopped and shown as ``>T``; a baseline that timed out is not repeated.

Target (issue 9, item 1): every command answers within 5 s for every valid
layout of up to 96 elements.  Exit status 1 when this checkout misses it.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_S = 5.0
COMMANDS = (
    ("show --json", ["show", "{file}", "--json"]),
    ("show", ["show", "{file}"]),
    ("equations", ["equations", "{file}"]),
    ("export json", ["export", "{file}", "-o", "{out}.json"]),
    ("export c", ["export", "{file}", "-o", "{out}.h", "--edge", "0.05"]),
)
#: Layouts already in metres take no --edge.
_EDGE = ["--edge", "0.05"]


def _triads(rng: np.random.Generator, m: int, exact: bool, noise: float = 0.0):
    from gfopt import Layout

    if exact:
        s, c = np.sqrt(0.5), np.sqrt(0.75)
        rotations = (
            np.eye(3),
            np.array([[s, s, 0], [-s, s, 0], [0, 0, 1]]),
            np.array([[1, 0, 0], [0, 0.6, 0.8], [0, -0.8, 0.6]]),
            np.array([[1, 2, 2], [2, 1, -2], [-2, 2, -1]]) / 3,
            np.array([[1, 0, 0], [0, 0.5, c], [0, -c, 0.5]]),
        )
        centres = rng.integers(-1000, 1001, size=(m, 3)) / 1000.0
        centres = np.clip(centres + noise * rng.choice([-1, 1], size=(m, 3)), -1, 1)
        axes = [rotations[k] for k in rng.integers(len(rotations), size=m)]
    else:
        centres = rng.uniform(-1, 1, size=(m, 3))
        axes = []
        for _ in range(m):
            q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
            axes.append((q * np.sign(np.linalg.det(q))).T)
    return Layout.from_chips(centres, axes, cube_edge=2.0, name="triads")


def write_layouts(folder: Path) -> dict[str, Path]:
    """The benchmark's layout files (fixed seeds), by label."""
    from gfopt import Layout
    from gfopt.catalogue import load
    from gfopt.interchange import write_layout

    rng = np.random.default_rng(4)  # the reproducer
    positions = rng.uniform(-0.01, 0.01, (6, 3))
    directions = rng.normal(size=(6, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    layouts = {
        "hm2017-proposed (12)": load("hm2017-proposed"),
        "issue 9 reproducer, m (6)": Layout(
            ids=tuple(f"a{i}" for i in range(1, 7)),
            positions=positions,
            directions=directions,
            length_unit="m",
            name="reproducer",
        ),
        "random triads (96)": _triads(np.random.default_rng(1), 32, exact=False),
        "exact triads (96)": _triads(np.random.default_rng(2), 32, exact=True),
        "exact triads + 5e-10 (96)": _triads(np.random.default_rng(2), 32, exact=True, noise=5e-10),
    }
    paths = {}
    for k, (label, layout) in enumerate(layouts.items()):
        paths[label] = folder / f"layout{k}.json"
        write_layout(layout, paths[label])
    return paths


def run_once(tree: Path, argv: list[str], timeout: float) -> float:
    """Wall time of one `gfopt` run, or inf when it ran past `timeout` (it is stopped)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    t0 = time.perf_counter()
    try:
        # cwd: a neutral folder, since `python -m` puts the working directory before PYTHONPATH.
        done = subprocess.run(
            [sys.executable, "-m", "gfopt", *argv],
            env=env,
            timeout=timeout,
            cwd=tempfile.gettempdir(),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
    except subprocess.TimeoutExpired:
        return float("inf")
    if done.returncode != 0:
        raise SystemExit(f"gfopt {' '.join(argv)} failed under {tree}: {done.stderr.strip()}")
    return time.perf_counter() - t0


def _cell(seconds: float, timeout: float) -> str:
    return f">{timeout:g}" if seconds == float("inf") else f"{seconds:.2f}"


def _row(label: str, name: str, after: float, before_runs, timeout: float) -> str:
    row = f"| {label:27s} | {name:11s} |"
    if before_runs is None:
        return row + f" {_cell(after, timeout):>7s} |"
    before = statistics.median(before_runs)
    ratio = f">{timeout / after:.0f}" if before == float("inf") else f"{before / after:.1f}"
    return row + f" {_cell(before, timeout):>8s} | {_cell(after, timeout):>7s} | {ratio:>12s} |"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline", type=Path, help="checkout to compare with (before)")
    parser.add_argument("--timeout", type=float, default=60.0)
    args = parser.parse_args()
    here = Path(__file__).resolve().parents[1]
    trees = {"after": here} | ({"before": args.baseline.resolve()} if args.baseline else {})
    sys.path.insert(0, str(here))
    print(f"after: {here}" + (f"; before: {args.baseline.resolve()}" if args.baseline else ""))
    print(
        f"median wall seconds of {args.repeats} fresh runs (timeout {args.timeout:g} s; "
        "a timed-out run is not repeated)\n"
    )
    head = f"| {'layout (elements)':27s} | {'command':11s} |"
    head += " before s | after s | before/after |" if args.baseline else " after s |"
    print(head)
    print("|" + "|".join("---" for _ in head.split("|")[1:-1]) + "|", flush=True)
    missed = 0
    with tempfile.TemporaryDirectory() as tmp:
        for label, path in write_layouts(Path(tmp)).items():
            for name, template in COMMANDS:
                argv = [a.format(file=path, out=Path(tmp) / "out") for a in template]
                if "reproducer" in label and argv[-2:] == _EDGE:
                    argv = argv[:-2]
                times = {which: [] for which in trees}
                for _ in range(args.repeats):  # interleaved: a busy machine slows both alike
                    for which, tree in trees.items():
                        if not times[which] or times[which][-1] != float("inf"):
                            times[which].append(run_once(tree, argv, args.timeout))
                after = statistics.median(times["after"])
                missed += after > TARGET_S
                print(_row(label, name, after, times.get("before"), args.timeout), flush=True)
    print(
        f"\ntarget: every command within {TARGET_S:g} s: "
        + ("met" if not missed else f"MISSED in {missed} case(s)")
    )
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
