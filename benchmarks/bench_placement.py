"""Wall time of `gfopt import-placement` (and of `export --format kicad-pos`) on 200-part files.

Run:  .venv/bin/python benchmarks/bench_placement.py [--repeats 5] [--parts 200]

Each run is `gfopt` in a fresh interpreter, as a user runs it, on placement files
written here from a fixed seed: a board of `--parts` parts (IMUs among resistors and
capacitors on both sides, at multiples of 90°) in KiCad's ASCII .pos, KiCad's CSV and
JLCPCB's CPL, selecting 8 IMUs by value and, for the worst case, every part by
designator.  The table gives the median and the slowest of the repeats and the
in-process time of the library call alone.

Target (issue 21, item 4): import of a 200-part file within 2 s.  Exit status 1 when
a median misses it.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_S = 2.0


def board(rng: np.random.Generator, n_parts: int, n_imus: int = 8) -> list[tuple]:
    """(ref, value, package, x mm, y mm, rotation, side) of `n_parts` parts, `n_imus` IMUs."""
    rows = []
    for k in range(n_parts):
        imu = k < n_imus
        ref = f"U{k + 1}" if imu else (f"R{k + 1}" if k % 2 else f"C{k + 1}")
        value = "ICM-42688-P" if imu else ("10k" if k % 2 else "100nF")
        package = "LGA-14_2.5x3mm_P0.5mm" if imu else "R_0402_1005Metric"
        x, y = rng.uniform(100, 160), -rng.uniform(60, 120)
        rows.append(
            (
                ref,
                value,
                package,
                round(x, 4),
                round(y, 4),
                float(rng.choice([0, 90, 180, -90])),
                "top" if k % 3 else "bottom",
            )
        )
    return rows


def write_files(folder: Path, rows: list[tuple]) -> dict[str, Path]:
    """The same board as KiCad .pos, KiCad CSV and JLCPCB CPL."""
    pos = [
        "### Footprint positions - created on 2024-03-14T10:21:07+0100 ###",
        "### Printed by KiCad version 8.0.1",
        "## Unit = mm, Angle = deg.",
        "## Side : All",
        f"{'# Ref':<8}  {'Val':<11}  {'Package':<21}  {'PosX':>9}  {'PosY':>9}  {'Rot':>8}  Side",
    ]
    pos += [
        f"{r:<8}  {v:<11}  {p:<21}  {x:9.4f}  {y:9.4f}  {a:8.4f}  {s}"
        for r, v, p, x, y, a, s in rows
    ]
    kicad_csv = ["Ref,Val,Package,PosX,PosY,Rot,Side"]
    kicad_csv += [f'"{r}","{v}","{p}",{x:f},{y:f},{a:f},{s}' for r, v, p, x, y, a, s in rows]
    cpl = ["Designator,Val,Mid X,Mid Y,Layer,Rotation"]
    cpl += [f"{r},{v},{x:g}mm,{y:g}mm,{s.capitalize()},{a % 360:g}" for r, v, p, x, y, a, s in rows]
    files = {
        "kicad .pos": ("board-all-pos.pos", pos + ["## End"]),
        "kicad csv": ("board-all-pos.csv", kicad_csv),
        "jlcpcb cpl": ("board-cpl.csv", cpl),
    }
    paths = {}
    for label, (name, lines) in files.items():
        paths[label] = folder / name
        paths[label].write_text("\n".join(lines) + "\n")
    return paths


def run_once(argv: list[str]) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "gfopt", *argv],
        capture_output=True,
        text=True,
        cwd=tempfile.gettempdir(),
    )
    if done.returncode != 0:
        raise SystemExit(f"gfopt {' '.join(argv)} failed: {done.stderr.strip()}")
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--parts", type=int, default=200)
    args = parser.parse_args()
    here = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(here))
    from gfopt.placement import import_placement

    print(
        f"gfopt import-placement, a {args.parts}-part board; wall seconds of "
        f"{args.repeats} fresh runs\n"
    )
    head = "| file | selection | chips | median s | slowest s | library s |"
    print(head + "\n|---|---|---|---|---|---|", flush=True)
    missed = 0
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        paths = write_files(folder, board(np.random.default_rng(21), args.parts))
        selections = (
            ("--value ICM-42688-P", {"value": "ICM-42688-P"}),
            ("--refs '*' --gyros", {"refs": "*", "gyros": True}),
        )
        for label, path in paths.items():
            for text, options in selections:
                argv = [
                    "import-placement",
                    str(path),
                    *text.replace("'", "").split(),
                    "-o",
                    str(folder / "out.json"),
                ]
                times = [run_once(argv) for _ in range(args.repeats)]
                t0 = time.perf_counter()
                layout = import_placement(path, **options)
                library = time.perf_counter() - t0
                median = statistics.median(times)
                missed += median > TARGET_S
                print(
                    f"| {label} | {text} | {len(layout.chip_ids)} | {median:.2f} | "
                    f"{max(times):.2f} | {library:.3f} |",
                    flush=True,
                )
        export = ["export", str(folder / "out.json"), "-o", str(folder / "back.pos")]
        times = [run_once(export) for _ in range(args.repeats)]
        print(
            f"| export --format kicad-pos | last layout | {args.parts} | "
            f"{statistics.median(times):.2f} | {max(times):.2f} | |"
        )
    print(
        f"\ntarget: import within {TARGET_S:g} s: "
        + ("met" if not missed else f"MISSED in {missed} case(s)")
    )
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
