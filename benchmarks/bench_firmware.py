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
   printed all the same.
2. Frames per second over the pseudo-terminal with zero loss (every sample
   answered once, no resend, estimates within tolerance of the Python
   reference), next to what a real 115200-baud 8N1 link can carry.
3. Flash and RAM of the LPC1768 image (arm-none-eabi-size, from the build).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

from gfopt.catalogue import load
from gfopt.export.c_header import render_c_header
from gfopt.firmware import build, build_firmware
from gfopt._atomic import write_text_atomic
from gfopt.fil import run_fil
from gfopt.study import provenance

EDGE = 0.05
TARGET_INSTRUCTIONS = 2000
CALIBRATION_INSTRUCTIONS = 100_000


def instructions_per_update(name: str, runs: int = 3) -> dict[str, float]:
    header = render_c_header(load(name), edge_m=EDGE, fixed_point=True)
    elf = build("qemu-bench", header).program
    qemu = shutil.which("qemu-system-arm")
    results = []
    for _ in range(runs):
        out = subprocess.run(
            [qemu, "-M", "mps2-an385", "-display", "none", "-monitor", "none", "-serial", "none",
             "-icount", "shift=0,align=off,sleep=off", "-semihosting-config",
             "enable=on,target=native", "-kernel", str(elf)],
            capture_output=True, text=True, timeout=120, check=True)
        out = out.stdout + out.stderr  # semihosting console output goes to stderr
        v = {k: int(x) for k, x in re.findall(r"(\w+)=(\d+)", out)}
        per_tick = CALIBRATION_INSTRUCTIONS / (v["nop100k"] - v["nop0"])
        results.append({
            "n": v["n"],
            "coupled": v["coupled"],
            "counts": (v["counts"] - v["counts_empty"]) * per_tick / v["updates"],
            "float": (v["float"] - v["float_empty"]) * per_tick / v["updates"],
            "per_tick": per_tick,
        })
    return {k: statistics.median(r[k] for r in results) for k in results[0]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--boards", default="host,qemu")
    parser.add_argument("--window", type=int, default=32)
    args = parser.parse_args(argv)
    record = provenance.start(argv)
    report: dict = {"instructions": {}, "fil": {}, "frames": args.frames}
    ok = True

    print("1. Instructions per estimator update (QEMU mps2-an385 Cortex-M3, -icount shift=0)")
    print(f"{'layout':<17} {'N':>3} {'coupled':>8} {'counts path':>12} {'float path':>11}"
          f" {'ratio':>6} {'target':>7}")
    for name in ("hm2017-proposed", "hm2017-a1", "hm2017-a2", "hm2017-a3"):
        r = instructions_per_update(name)
        report["instructions"][name] = r
        label = {0: "none", 1: "linear", 2: "angular", 3: "both"}[int(r["coupled"])]
        meets = "-"
        if int(r["n"]) == 12:
            meets = "met" if r["counts"] <= TARGET_INSTRUCTIONS else "missed"
            if label == "none":
                ok &= r["counts"] <= TARGET_INSTRUCTIONS
        print(f"{name:<17} {int(r['n']):>3} {label:>8} {r['counts']:>12.0f} {r['float']:>11.0f}"
              f" {r['counts'] / r['float']:>6.2f} {meets:>7}")
    print(f"(calibration: {r['per_tick']:.2f} instructions per SysTick tick; ratio = counts path"
          " / float path baseline; target <= 2000 for N = 12)")

    print(f"\n2. FIL throughput over the pseudo-terminal, {args.frames} frames, zero loss")
    print(f"{'board':<6} {'frames/s':>9} {'115200 8N1 limit':>17} {'ratio':>7} {'lost':>5}"
          f" {'corrupt':>8} {'probes':>7} {'max |err| w (rad/s)':>21} {'zero loss':>10}")
    for board in args.boards.split(","):
        rep = run_fil(load("hm2017-proposed"), board=board, frames=args.frames, seed=0,
                      window=args.window)
        s, b = rep.stream, rep.board_stats
        # Lost: samples the board never saw in order; corrupt: blocks either side
        # rejected.  Probes are timeout resends of samples already delivered (the
        # board answers them from its ring): they cost time, not data.
        lost = b.out_of_order + (args.frames - b.samples)
        corrupt = b.bad + s.bad_at_host
        lossless = lost == 0 and corrupt == 0 and rep.passed
        report["fil"][board] = {"frames_per_s": rep.frames_per_s, "lost": lost, "corrupt": corrupt,
                                "link_limit_frames_per_s": rep.link_limit_frames_per_s,
                                "max_error_w": rep.errors["w"]["max"], "zero_loss": lossless}
        ok &= lossless
        print(f"{board:<6} {rep.frames_per_s:>9.0f} {rep.link_limit_frames_per_s:>17.1f}"
              f" {rep.frames_per_s / rep.link_limit_frames_per_s:>7.1f} {lost:>5} {corrupt:>8}"
              f" {s.timeouts:>7} {rep.errors['w']['max']:>21.2e} {str(lossless):>10}")
    print(f"(a real 115200-baud link carries 11520 B/s; an estimate frame is "
          f"{rep.estimate_bytes} B, a sample frame {rep.sample_bytes} B for N = 12)")

    print("\n3. LPC1768 image (hm2017-proposed, 100 Hz, 115200 baud)")
    image = build_firmware(load("hm2017-proposed"), "lpc1768", edge_m=EDGE)
    print(f"flash {image.flash_bytes} B of 524288 ({100 * image.flash_bytes / 524288:.2f} %), "
          f"RAM {image.ram_bytes} B of 32768 ({100 * image.ram_bytes / 32768:.2f} %)")
    report["image"] = {"flash_bytes": image.flash_bytes, "ram_bytes": image.ram_bytes}
    out = Path(__file__).resolve().parents[1] / "results" / "firmware"
    write_text_atomic(out / "bench_firmware.json", json.dumps(report, indent=2) + "\n")
    record.write(out, seeds=[0])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
