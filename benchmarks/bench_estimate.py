"""Gyro-free rate on the four MIMU4444 recordings against the board's own gyros.

For each recording ``exp_k`` (data/mimu4444):

1. ``gfopt calibrate mimu4444-corners exp_k -o cal_k.json`` (cold process, timed);
2. ``gfopt estimate mimu4444-corners exp_k --calibration cal_k.json --no-gyro --json``
   (cold process, timed): RMS |w_est - w_gyro| as a percentage of RMS |w_gyro| over the
   samples with no clipped gyro and |w_gyro| > 300 deg/s, and the clip agreement (while a
   gyro axis clips, the estimate on that axis beyond 0.9 x full scale with the same sign);
3. the same estimate with the calibration of the next recording (cross-recording);
4. the fusion with gyros (same calibration), for scale.

The gyro reference is the mean of the 8 gyro triads in board axes, biases from the static
intervals of the same recording (:func:`gfopt.estimate.gyro_reference`); its own spread is
printed too.  Targets (issue 18): gyro-free <= 5 %, cross-recording <= 10 %, clip agreement
>= 90 %, calibrate + estimate <= 30 s.  Writes nothing outside a temporary directory.

    python benchmarks/bench_estimate.py [--recordings 1 2 3 4]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CPU_S: list[float] = []
DATA = Path(__file__).resolve().parents[1] / "data" / "mimu4444"
LAYOUT = "mimu4444-corners"


def _cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _gfopt(*args: str) -> tuple[int, str, str, float]:
    """Run ``gfopt ARGS`` cold; return (status, stdout, stderr, wall s); CPU s go to CPU_S."""
    t0, c0 = time.perf_counter(), _cpu()
    proc = subprocess.run(
        [sys.executable, "-m", "gfopt", *args], capture_output=True, text=True, check=False
    )
    CPU_S.append(_cpu() - c0)
    return proc.returncode, proc.stdout, proc.stderr.strip(), time.perf_counter() - t0


def _estimate(rec: Path, cal: Path, out: Path, *extra: str) -> tuple[dict | None, str, float]:
    rc, stdout, stderr, wall = _gfopt("estimate", LAYOUT, str(rec), "--calibration", str(cal),
                                      "-o", str(out), "--json", *extra)  # fmt: skip
    return (json.loads(stdout) if rc == 0 else None), stderr, wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recordings", type=int, nargs="+", default=[1, 2, 3, 4])
    args = parser.parse_args(argv)
    ks = args.recordings
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cal_ok: dict[int, Path] = {}
        cal_time: dict[int, float] = {}
        cal_cpu: dict[int, float] = {}
        for k in ks:
            rec, cal = DATA / f"exp_{k}.bin.xz", tmp / f"cal_{k}.json"
            rc, _, stderr, wall = _gfopt("calibrate", LAYOUT, str(rec), "-o", str(cal))
            cal_time[k] = wall
            cal_cpu[k] = CPU_S[-1]
            if rc == 0:
                cal_ok[k] = cal
            else:
                print(f"exp_{k}: calibration refused (exit {rc}): {stderr}", file=sys.stderr)
        for i, k in enumerate(ks):
            rec = DATA / f"exp_{k}.bin.xz"
            row = {
                "recording": f"exp_{k}",
                "calibrate_s": cal_time[k],
                "calibrate_cpu_s": cal_cpu[k],
            }
            if k in cal_ok:
                s, _, wall = _estimate(rec, cal_ok[k], tmp / "est.csv", "--no-gyro")
                row["estimate_s"], row["estimate_cpu_s"] = wall, CPU_S[-1]
                if s is not None:
                    c = s["against_gyro_reference"]
                    row["gyro_free_pct"] = c.get("rms_error_percent")
                    row["median_pct"] = c.get("median_relative_error_percent")
                    row["clip_agree_pct"] = (
                        100 * c["clip_agreement_all"]
                        if c.get("clip_agreement_all") is not None
                        else None
                    )
                    row["ref_spread_pct"] = s.get("gyro_reference_quality", {}).get(
                        "chip_spread_percent"
                    )
                fused, _, _ = _estimate(rec, cal_ok[k], tmp / "fused.csv")
                if fused is not None:
                    row["fusion_pct"] = fused["against_gyro_reference"].get("rms_error_percent")
            other = next(
                (
                    ks[(i + j) % len(ks)]
                    for j in range(1, len(ks))
                    if ks[(i + j) % len(ks)] in cal_ok
                ),
                None,
            )
            if other is not None:
                s, _, _ = _estimate(rec, cal_ok[other], tmp / "cross.csv", "--no-gyro")
                if s is not None:
                    row["cross_pct"] = s["against_gyro_reference"].get("rms_error_percent")
                    row["cross_from"] = f"exp_{other}"
            rows.append(row)

    def f(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)

    head = (
        f"{'recording':<10} {'gyro-free %':>11} {'median %':>9} {'cross %':>8} {'(cal of)':>9} "
        f"{'clip agree %':>12} {'fusion %':>9} {'ref spread %':>12} {'cal s':>6} {'est s':>6} {'total s':>8} "
        f"{'cpu s':>6}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        total = r["calibrate_s"] + r["estimate_s"] if "estimate_s" in r else None
        cpu = r["calibrate_cpu_s"] + r["estimate_cpu_s"] if "estimate_cpu_s" in r else None
        print(
            f"{r['recording']:<10} {f(r.get('gyro_free_pct')):>11} {f(r.get('median_pct')):>9} "
            f"{f(r.get('cross_pct')):>8} {r.get('cross_from', '-'):>9} {f(r.get('clip_agree_pct'), '{:.1f}'):>12} "
            f"{f(r.get('fusion_pct')):>9} {f(r.get('ref_spread_pct')):>12} {r['calibrate_s']:>6.1f} "
            f"{f(r.get('estimate_s'), '{:.1f}'):>6} {f(total, '{:.1f}'):>8} {f(cpu, '{:.1f}'):>6}"
        )
    print(
        "s: wall time of a cold process each (cal: gfopt calibrate, est: gfopt estimate --no-gyro); "
        "cpu s: their user + system CPU time together"
    )
    print(
        "targets: gyro-free <= 5 %, cross <= 10 %, clip agreement >= 90 %, calibrate + estimate <= 30 s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
