"""Speed of `gfopt calibrate` on the default recording of a 12-element unit.

Run:  .venv/bin/python benchmarks/bench_calibrate.py [--runs 3]

Makes the default calibration recording of hm2017-proposed (a typical
hand-assembled unit: --bias-mg 50 --scale-ppm 10000 --misalign-mrad 5
--mount-mm 0.3 --mount-mrad 3, unit seed 0) with `gfopt simulate --scenario
calibration -o REC.csv`, then times, in one run (medians over --runs):

1. `gfopt calibrate hm2017-proposed REC.csv -o CAL.json` end to end, process
   start and CSV reading included, against `gfopt --help` (interpreter and imports);
2. the fit alone in one process (`gfopt.calibrate.calibrate`), first call
   (compiles) and later calls (compiled).

Target: the command within 30 s on this machine.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 30.0
UNIT = [
    "--bias-mg",
    "50",
    "--scale-ppm",
    "10000",
    "--misalign-mrad",
    "5",
    "--mount-mm",
    "0.3",
    "--mount-mrad",
    "3",
]


def wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args(argv)
    gfopt = [sys.executable, "-m", "gfopt"]
    with tempfile.TemporaryDirectory() as tmp:
        rec, cal = Path(tmp) / "rec.csv", Path(tmp) / "cal.json"
        subprocess.run(
            [
                *gfopt,
                "simulate",
                "hm2017-proposed",
                "--scenario",
                "calibration",
                *UNIT,
                "--unit-seed",
                "0",
                "--seed",
                "1",
                "-o",
                str(rec),
            ],
            check=True,
            capture_output=True,
        )
        command = [
            wall([*gfopt, "calibrate", "hm2017-proposed", str(rec), "-o", str(cal)])
            for _ in range(args.runs)
        ]
        startup = [wall([*gfopt, "--help"]) for _ in range(args.runs)]

        from gfopt import catalogue
        from gfopt.calibrate import calibrate, read_recording
        from gfopt.simulate import layout_in_metres

        layout = layout_in_metres(catalogue.load("hm2017-proposed"), 0.05)
        t0 = time.perf_counter()
        recording = read_recording(rec, layout)
        read_s = time.perf_counter() - t0
        fits = []
        for _ in range(args.runs + 1):
            t0 = time.perf_counter()
            fit = calibrate(layout, recording)
            fits.append(time.perf_counter() - t0)
        samples = recording.readings.shape[0]
    cmd_s, start_s = statistics.median(command), statistics.median(startup)
    rows = [
        ("gfopt --help (interpreter + imports)", start_s, ""),
        ("gfopt calibrate, end to end", cmd_s, f"{cmd_s / TARGET_S:.2f} of the 30-s target"),
        ("read_recording alone", read_s, ""),
        ("calibrate(), first call (compiles)", fits[0], ""),
        (
            "calibrate(), compiled",
            statistics.median(fits[1:]),
            f"{fits[0] / statistics.median(fits[1:]):.1f}x faster",
        ),
    ]
    print(
        f"default recording: {samples} samples x {layout.n_sensors} elements, "
        f"{fit.static_poses} poses, {fit.spins} spins; medians of {args.runs} runs"
    )
    print(f"{'case':<40} {'seconds':>9}  note")
    for name, seconds, note in rows:
        print(f"{name:<40} {seconds:>9.2f}  {note}")


if __name__ == "__main__":
    main()
