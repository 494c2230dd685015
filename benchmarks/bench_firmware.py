"""Firmware targets: instructions per estimator update, FIL throughput, LPC1768 image size.

Run:  .venv/bin/python benchmarks/bench_firmware.py [--frames 100000] [--boards host,qemu]

1. Instructions per update (target <= 2000 for N = 12).  The ``qemu-bench``
   image runs under ``qemu-system-arm -M mps2-an385 -icount shift=0``, where
   every guest instruction advances virtual time equally and SysTick counts
   virtual time.  The image times 1000 updates, the same loop calling an empty
   function (subtracted), and calibrates ticks per instruction in the same run
   with 100 x 1000 NOPs against the same loop without them (exactly 100000
   instructions).  It measures the firmware's path (raw counts, Q-format S,
   exact int64 dot products) and, as the baseline, the plain float32 path from
   readings in m/s^2.  The count is deterministic; the median of three runs is
   printed all the same.  The last row is a calibrated unit of hm2017-proposed
   (the true unit of a simulated typical hand-assembled one, unit seed 0): the
   as-built S and C are dense and each reading is corrected for bias and scale.
2. Frames per second over the pseudo-terminal with zero loss (every sample
   answered once, no resend, estimates within tolerance of the Python
   reference), next to what a real 115200-baud 8N1 link can carry.
3. Flash and RAM of the LPC1768 image (arm-none-eabi-size, from the build),
   next to the same image built by the sources of ``--baseline-rev`` (the
   commit before the bench-unit work; its own build code, from ``git archive``).
4. The link under faults (``--inject drop=0.01,flip=0.01``): for each of
   ``--runs`` seeds, a clean run and a faulty run of ``--fault-frames``
   frames on the same board, one after the other, each against the Python
   reference; frames the host sent per sample delivered (target <= 3),
   goodput in samples/s, the ratio of the faulty to the clean median over the
   seeds (target >= 0.30) and the worst seed's ratio, the share of the faulty
   runs spent waiting on a timer, stalls (target 0).
5. The link under heavier faults (``drop=P,flip=P`` for P in ``--heavy-rates``,
   default 1, 2, 3 and 5 %): for each rate and board, ``--heavy-runs`` seeds of
   ``--heavy-frames`` frames: how many runs passed, how many the harness
   stopped with its reason (dead board, reset, link too poor, each a one-line
   message), goodput and frames sent per sample of those that finished, and
   the corrupt frames expected to have passed CRC-16.  The harness adapts to
   the measured loss (copies of each estimate request, no back-off while
   corrupt blocks arrive); there is no target beyond "fails loudly, in
   bounded time, or delivers".
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from gfopt.catalogue import load
from gfopt.export.c_header import render_c_header
from gfopt.firmware import build, build_firmware
from gfopt._atomic import write_text_atomic
from gfopt.errors import GfoptError
from gfopt.fil import parse_faults, run_fil
from gfopt.study import provenance

EDGE = 0.05
TARGET_INSTRUCTIONS = 2000
TARGET_FRAMES_PER_SAMPLE = 3.0
TARGET_GOODPUT_RATIO = 0.30
FAULTS = "drop=0.01,flip=0.01"
#: main before the bench-unit work (protocol v1, no I2C recovery, no watchdog).
BASELINE_REV = "55f3c15"
CALIBRATION_INSTRUCTIONS = 100_000


#: A typical hand-assembled unit (docs/calibration.md), the one the calibrated rows use.
UNIT_ERRORS = {
    "bias_mg": 50,
    "scale_ppm": 10000,
    "misalign_mrad": 5,
    "mount_mm": 0.3,
    "mount_mrad": 3,
}


def unit_calibration(name: str, unit_seed: int = 0):
    """The true calibration (Calibration.exact) of one simulated unit of `name` at EDGE."""
    from gfopt.calibrate import Calibration
    from gfopt.simulate import SensorModel, layout_in_metres, simulate

    model = SensorModel.from_options(**UNIT_ERRORS)
    run = simulate(
        layout_in_metres(load(name), EDGE), "static", 0.1, 100.0, 0, model, unit_seed=unit_seed
    )
    return Calibration.exact(run)


def instructions_per_update(name: str, runs: int = 3, calibration=None) -> dict[str, float]:
    header = render_c_header(load(name), edge_m=EDGE, fixed_point=True, calibration=calibration)
    elf = build("qemu-bench", header).program
    qemu = shutil.which("qemu-system-arm")
    results = []
    for _ in range(runs):
        out = subprocess.run(
            [
                qemu,
                "-M",
                "mps2-an385",
                "-display",
                "none",
                "-monitor",
                "none",
                "-serial",
                "none",
                "-icount",
                "shift=0,align=off,sleep=off",
                "-semihosting-config",
                "enable=on,target=native",
                "-kernel",
                str(elf),
            ],
            capture_output=True,
            text=True,
            timeout=120,
            check=True,
        )
        out = out.stdout + out.stderr  # semihosting console output goes to stderr
        v = {k: int(x) for k, x in re.findall(r"(\w+)=(\d+)", out)}
        per_tick = CALIBRATION_INSTRUCTIONS / (v["nop100k"] - v["nop0"])
        results.append(
            {
                "n": v["n"],
                "coupled": v["coupled"],
                "counts": (v["counts"] - v["counts_empty"]) * per_tick / v["updates"],
                "float": (v["float"] - v["float_empty"]) * per_tick / v["updates"],
                "per_tick": per_tick,
            }
        )
    return {k: statistics.median(r[k] for r in results) for k in results[0]}


def baseline_image_size(rev: str) -> tuple[int, int] | None:
    """(flash, RAM) of the LPC1768 image built by gfopt at `rev` (its own sources and build)."""
    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory(prefix="gfopt-baseline-") as tmp:
        archive = subprocess.run(
            ["git", "-C", str(root), "archive", rev, "gfopt"], capture_output=True
        )
        if archive.returncode != 0:
            return None
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        code = (
            "from gfopt.catalogue import load; from gfopt.firmware import build_firmware; "
            f"b = build_firmware(load('hm2017-proposed'), 'lpc1768', edge_m={EDGE}); "
            "print(b.flash_bytes, b.ram_bytes)"
        )
        env = {**os.environ, "PYTHONPATH": tmp, "GFOPT_CACHE_DIR": str(Path(tmp) / "cache")}
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp
        )
        if out.returncode != 0:
            return None
        flash, ram = out.stdout.split()[-2:]
        return int(flash), int(ram)


def link_under_faults(board: str, runs: int, frames: int) -> tuple[dict, bool]:
    """`runs` seeds on one board, each a clean run then a faulty run, interleaved.

    Interleaving gives both the same share of a shared machine's load: the
    ratio is of the medians over the seeds, and each seed's own ratio is kept.
    """
    layout = load("hm2017-proposed")
    clean, faulty, per_sample, ratios, timer, stalls, failed = [], [], [], [], [], 0, 0
    for seed in range(runs):
        ok = run_fil(layout, board=board, frames=frames, seed=seed)
        failed += not ok.passed
        clean.append(ok.frames_per_s)
        try:
            rep = run_fil(
                layout, board=board, frames=frames, seed=seed, faults=parse_faults(FAULTS)
            )
        except GfoptError as exc:
            if _stop_reason(str(exc)) is None:
                raise
            stalls += 1
            continue
        failed += not rep.passed or rep.board_stats.samples != frames
        per_sample.append(rep.stream.frames_per_sample)
        faulty.append(rep.frames_per_s)
        ratios.append(rep.frames_per_s / ok.frames_per_s)
        timer.append(rep.stream.timer_wait_s / rep.stream.seconds)
    nan = float("nan")
    row = {
        "board": board,
        "runs": runs,
        "stalls": stalls,
        "failed": failed,
        "clean_median": statistics.median(clean),
        "goodput_median": statistics.median(faulty) if faulty else nan,
        "goodput_min": min(faulty, default=nan),
        "per_sample_median": statistics.median(per_sample) if per_sample else nan,
        "per_sample_max": max(per_sample, default=nan),
        "ratio_min": min(ratios, default=nan),
        "timer_share_median": statistics.median(timer) if timer else nan,
    }
    row["ratio"] = row["goodput_median"] / row["clean_median"]
    ok = (
        stalls == 0
        and failed == 0
        and row["per_sample_max"] <= TARGET_FRAMES_PER_SAMPLE
        and row["ratio"] >= TARGET_GOODPUT_RATIO
    )
    return row, ok


#: The harness's one-line reasons for stopping a run (gfopt.fil.harness).
STOP_REASONS = {
    "stopped answering": "dead",
    "reset during the stream": "reset",
    "link too poor": "poor link",
    "made no progress": "no progress",
}
HEAVY_RATES = "0.01,0.02,0.03,0.05"


def _stop_reason(message: str) -> str | None:
    return next((v for k, v in STOP_REASONS.items() if k in message), None)


def link_under_heavy_faults(board: str, rate: float, runs: int, frames: int) -> dict:
    """`runs` seeds of `frames` frames at drop = flip = `rate`: outcomes and figures."""
    layout = load("hm2017-proposed")
    goodput, per_sample, undetected, stops = [], [], [], {}
    passed = out_of_tolerance = 0
    for seed in range(runs):
        try:
            rep = run_fil(
                layout,
                board=board,
                frames=frames,
                seed=seed,
                faults=parse_faults(f"drop={rate:g},flip={rate:g}"),
            )
        except GfoptError as exc:
            reason = _stop_reason(str(exc))
            if reason is None:
                raise
            stops[reason] = stops.get(reason, 0) + 1
            continue
        passed += rep.passed
        out_of_tolerance += not rep.passed
        goodput.append(rep.frames_per_s)
        per_sample.append(rep.stream.frames_per_sample)
        undetected.append(rep.undetected_expected)
    nan = float("nan")
    return {
        "board": board,
        "rate": rate,
        "runs": runs,
        "frames": frames,
        "passed": passed,
        "out_of_tolerance": out_of_tolerance,
        "stopped": stops,
        "goodput_median": statistics.median(goodput) if goodput else nan,
        "per_sample_median": statistics.median(per_sample) if per_sample else nan,
        "undetected_expected_median": statistics.median(undetected) if undetected else nan,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--boards", default="host,qemu")
    parser.add_argument("--window", type=int, default=32)
    parser.add_argument("--sections", default="1,2,3,4,5", help="which tables (1-5) to measure")
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--fault-frames", type=int, default=2000)
    parser.add_argument("--fault-boards", default="qemu,host")
    parser.add_argument("--baseline-rev", default=BASELINE_REV)
    parser.add_argument("--heavy-rates", default=HEAVY_RATES)
    parser.add_argument("--heavy-runs", type=int, default=5)
    parser.add_argument("--heavy-frames", type=int, default=1000)
    parser.add_argument("--heavy-boards", default="host,qemu")
    args = parser.parse_args(argv)
    sections = set(args.sections.split(","))
    record = provenance.start(argv)
    report: dict = {"instructions": {}, "fil": {}, "frames": args.frames}
    ok = True
    if "1" in sections:
        ok &= section_instructions(report)
    if "2" in sections:
        ok &= section_throughput(args, report)
    if "3" in sections:
        section_image(args, report)
    if "4" in sections:
        ok &= section_faults(args, report)
    if "5" in sections:
        section_heavy_faults(args, report)
    if sections >= {"1", "2", "3", "4", "5"}:  # only a whole run replaces the results
        out = Path(__file__).resolve().parents[1] / "results" / "firmware"
        write_text_atomic(out / "bench_firmware.json", json.dumps(report, indent=2) + "\n")
        record.write(out, seeds=list(range(max(args.runs, 1))))
    return 0 if ok else 1


def section_instructions(report: dict) -> bool:
    ok = True
    print("1. Instructions per estimator update (QEMU mps2-an385 Cortex-M3, -icount shift=0)")
    print(
        f"{'layout':<26} {'N':>3} {'coupled':>8} {'counts path':>12} {'float path':>11}"
        f" {'ratio':>6} {'target':>7}"
    )
    rows = [
        (name, name, None) for name in ("hm2017-proposed", "hm2017-a1", "hm2017-a2", "hm2017-a3")
    ]
    rows.append(
        ("hm2017-proposed calibrated", "hm2017-proposed", unit_calibration("hm2017-proposed"))
    )
    for label_row, name, calibration in rows:
        r = instructions_per_update(name, calibration=calibration)
        report["instructions"][label_row] = r
        label = {0: "none", 1: "linear", 2: "angular", 3: "both"}[int(r["coupled"])]
        meets = "-"
        if int(r["n"]) == 12:
            meets = "met" if r["counts"] <= TARGET_INSTRUCTIONS else "missed"
            if label == "none" or calibration is not None:
                ok &= r["counts"] <= TARGET_INSTRUCTIONS
        print(
            f"{label_row:<26} {int(r['n']):>3} {label:>8} {r['counts']:>12.0f}"
            f" {r['float']:>11.0f} {r['counts'] / r['float']:>6.2f} {meets:>7}"
        )
    print(
        f"(calibration: {r['per_tick']:.2f} instructions per SysTick tick; ratio = counts path"
        " / float path baseline; target <= 2000 for N = 12)"
    )
    return ok


def section_throughput(args, report: dict) -> bool:
    ok = True
    print(f"\n2. FIL throughput over the pseudo-terminal, {args.frames} frames, zero loss")
    print(
        f"{'board':<6} {'frames/s':>9} {'115200 8N1 limit':>17} {'ratio':>7} {'lost':>5}"
        f" {'corrupt':>8} {'probes':>7} {'max |err| w (rad/s)':>21} {'zero loss':>10}"
    )
    for board in args.boards.split(","):
        rep = run_fil(
            load("hm2017-proposed"), board=board, frames=args.frames, seed=0, window=args.window
        )
        s, b = rep.stream, rep.board_stats
        # Lost: samples the board never saw in order; corrupt: blocks either side
        # rejected.  Probes are empty estimate requests after a quiet spell (the
        # board answers with a SACK): they cost time, never a resend.
        lost = b.out_of_order + (args.frames - b.samples)
        corrupt = b.bad + s.bad_at_host
        lossless = lost == 0 and corrupt == 0 and rep.passed
        report["fil"][board] = {
            "frames_per_s": rep.frames_per_s,
            "lost": lost,
            "corrupt": corrupt,
            "link_limit_frames_per_s": rep.link_limit_frames_per_s,
            "max_error_w": rep.errors["w"]["max"],
            "zero_loss": lossless,
        }
        ok &= lossless
        print(
            f"{board:<6} {rep.frames_per_s:>9.0f} {rep.link_limit_frames_per_s:>17.1f}"
            f" {rep.frames_per_s / rep.link_limit_frames_per_s:>7.1f} {lost:>5} {corrupt:>8}"
            f" {s.timeouts:>7} {rep.errors['w']['max']:>21.2e} {str(lossless):>10}"
        )
    print(
        f"(a real 115200-baud link carries 11520 B/s; an estimate frame is "
        f"{rep.estimate_bytes} B, a sample frame {rep.sample_bytes} B for N = 12)"
    )

    return ok


def section_image(args, report: dict) -> None:
    print("\n3. LPC1768 image (hm2017-proposed, 100 Hz, 115200 baud)")
    image = build_firmware(load("hm2017-proposed"), "lpc1768", edge_m=EDGE)
    report["image"] = {"flash_bytes": image.flash_bytes, "ram_bytes": image.ram_bytes}
    calibrated = build_firmware(
        load("hm2017-proposed"),
        "lpc1768",
        edge_m=EDGE,
        calibration=unit_calibration("hm2017-proposed"),
    )
    report["image_calibrated"] = {
        "flash_bytes": calibrated.flash_bytes,
        "ram_bytes": calibrated.ram_bytes,
    }
    before = baseline_image_size(args.baseline_rev)
    if before is not None:
        report["image_before"] = {
            "rev": args.baseline_rev,
            "flash_bytes": before[0],
            "ram_bytes": before[1],
        }
    print(f"{'':<10} {'flash B':>8} {'% of 512K':>10} {'RAM B':>7} {'% of 32K':>9}")
    for label, size in (
        ("before", before),
        ("after", (image.flash_bytes, image.ram_bytes)),
        ("calibrated", (calibrated.flash_bytes, calibrated.ram_bytes)),
    ):
        if size is None:
            print(f"{label:<10} (could not build {args.baseline_rev})")
            continue
        flash, ram = size
        print(
            f"{label:<10} {flash:>8} {100 * flash / 524288:>10.2f} {ram:>7} "
            f"{100 * ram / 32768:>9.2f}"
        )
    print(
        f"(before: the sources and build code of {args.baseline_rev}; after: this tree; "
        "calibrated: this tree with a calibration of one unit, unit seed 0)"
    )


def section_faults(args, report: dict) -> bool:
    ok = True
    print(
        f"\n4. Link under faults ({FAULTS}), hm2017-proposed, rotating-table, "
        f"{args.runs} seeds of {args.fault_frames} frames per board, clean and faulty "
        "interleaved"
    )
    print(
        f"{'board':<6} {'clean/s':>8} {'faulty/s':>9} {'min/s':>7} {'ratio':>6} {'worst':>6} "
        f"{'frames/sample':>14} {'max':>6} {'timer':>6} {'stalls':>7} {'failed':>7} "
        f"{'targets':>8}"
    )
    report["faults"] = {"inject": FAULTS, "runs": args.runs, "frames": args.fault_frames}
    for board in args.fault_boards.split(","):
        row, met = link_under_faults(board, args.runs, args.fault_frames)
        report["faults"][board] = row
        ok &= met
        print(
            f"{board:<6} {row['clean_median']:>8.0f} {row['goodput_median']:>9.0f} "
            f"{row['goodput_min']:>7.0f} {row['ratio']:>6.2f} {row['ratio_min']:>6.2f} "
            f"{row['per_sample_median']:>14.2f} {row['per_sample_max']:>6.2f} "
            f"{row['timer_share_median']:>6.2f} {row['stalls']:>7} {row['failed']:>7} "
            f"{'met' if met else 'missed':>8}"
        )
    print(
        "(samples delivered per second, medians over the seeds; ratio = faulty / clean medians,"
        " same board, same run; worst = the lowest ratio of one seed's pair; timer = median"
        " share of a faulty run spent in silences that only a timeout ended; targets:"
        f" frames/sample <= {TARGET_FRAMES_PER_SAMPLE:g}, ratio >= {TARGET_GOODPUT_RATIO:.2f},"
        " no stall, every run within tolerance)"
    )
    return ok


def section_heavy_faults(args, report: dict) -> None:
    print(
        f"\n5. Link under heavier faults (drop = flip = P), hm2017-proposed, rotating-table, "
        f"{args.heavy_runs} seeds of {args.heavy_frames} frames per rate and board"
    )
    print(
        f"{'board':<6} {'P':>5} {'passed':>7} {'out of tol':>10} {'stopped':<22} "
        f"{'goodput/s':>10} {'frames/sample':>14} {'CRC misses':>11}"
    )
    report["heavy_faults"] = []
    for board in args.heavy_boards.split(","):
        for rate in (float(r) for r in args.heavy_rates.split(",")):
            row = link_under_heavy_faults(board, rate, args.heavy_runs, args.heavy_frames)
            report["heavy_faults"].append(row)
            stopped = ", ".join(f"{k} {v}" for k, v in row["stopped"].items()) or "none"
            print(
                f"{board:<6} {100 * rate:>4.0f}% {row['passed']:>7} {row['out_of_tolerance']:>10} "
                f"{stopped:<22} {row['goodput_median']:>10.0f} "
                f"{row['per_sample_median']:>14.2f} {row['undetected_expected_median']:>11.2f}"
            )
    print(
        "(medians over the runs that finished; stopped = runs the harness ended with its "
        "one-line reason; CRC misses = corrupt frames expected to have passed CRC-16, "
        "bad blocks / 65536)"
    )


if __name__ == "__main__":
    sys.exit(main())
