"""Deliberate breakages of the firmware and the harness, each with the test that must catch it.

Each breakage is applied to a temporary copy of the package and the tests (never to the
working tree), and the named test is run against the copy; it must fail.  Run:

    .venv/bin/python tests/firmware_breakages.py            # all of them
    .venv/bin/python tests/firmware_breakages.py --only NAME [--only NAME ...]
    .venv/bin/python tests/firmware_breakages.py --list

Exit status 0 when every breakage made its test fail, 1 when one did not (the guard
is gone: fix the test), 2 when a breakage no longer applies (the code moved: update it).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FW = "gfopt/firmware"
LPC = f"{FW}/boards/lpc1768"
MODEL_TESTS = "tests/test_firmware_lpc_model.py"
FAIL_TESTS = "tests/test_fil_failures.py"

#: name -> (file, text, replacement, test, what it breaks on a real board)
BREAKAGES = {
    "stop-without-clearing-si": (
        f"{LPC}/lpc1768_i2c.c",
        "MMIO_WRITE(I2C_CONCLR(b->base), I2C_SI | I2C_STA | I2C_AA);",
        "MMIO_WRITE(I2C_CONCLR(b->base), I2C_STA | I2C_AA);",
        f"{MODEL_TESTS}::test_every_chip_answers_and_is_fully_configured",
        "STO waits for SI to clear: the STOP never goes out, every transfer times out",
    ),
    "pins-left-as-gpio-after-bus-clear": (
        f"{LPC}/lpc1768_i2c.c",
        "    pins(b, b->func);\n    peripheral_init(b);",
        "    peripheral_init(b);",
        f"{MODEL_TESTS}::test_every_chip_answers_and_is_fully_configured",
        "the I2C block never reaches SDA/SCL",
    ),
    "no-open-drain-on-i2c-pins": (
        f"{LPC}/lpc1768_i2c.c",
        "    MMIO_SET(PINMODE_OD0, GPIO_BIT(b->sda) | GPIO_BIT(b->scl));\n",
        "",
        f"{MODEL_TESTS}::test_every_chip_answers_and_is_fully_configured",
        "the pins drive high against the chips' acknowledge",
    ),
    "watchdog-fed-with-interrupts-on": (
        f"{LPC}/board_lpc1768.c",
        (
            "    CPU_IRQ_OFF(); /* the feed sequence must not be split by another APB access */\n"
            "    MMIO_WRITE(WDT_FEED, WDT_FEED_FIRST);\n"
            "    MMIO_WRITE(WDT_FEED, WDT_FEED_SECOND);\n"
            "    CPU_IRQ_ON();"
        ),
        "    MMIO_WRITE(WDT_FEED, WDT_FEED_FIRST);\n    MMIO_WRITE(WDT_FEED, WDT_FEED_SECOND);",
        f"{MODEL_TESTS}::test_watchdog_is_fed_during_a_fil_stream_at_115200_baud",
        "a UART interrupt between 0xAA and 0x55 is a feed error: an immediate reset",
    ),
    "watchdog-clocked-from-pclk": (
        f"{LPC}/board_lpc1768.c",
        "MMIO_WRITE(WDT_CLKSEL, WDCLKSEL_IRC);",
        "MMIO_WRITE(WDT_CLKSEL, 1u);",
        f"{MODEL_TESTS}::test_watchdog_counts_down_its_period",
        "250 000 counts of PCLK/4 = 6.25 MHz: a 40 ms watchdog",
    ),
    "watchdog-fed-only-on-an-empty-ring": (
        f"{FW}/src/gfopt_app.c",
        "    for (n = 0; n < GFOPT_APP_POLL_BYTES && (byte = board_read_byte()) >= 0; ++n) {",
        "    for (n = 0; (byte = board_read_byte()) >= 0; ++n) {",
        f"{MODEL_TESTS}::test_watchdog_is_fed_during_a_fil_stream_at_115200_baud",
        "at 115200 baud with a 32-sample window the ring never empties: no feed",
    ),
    "rsid-not-cleared": (
        f"{LPC}/board_lpc1768.c",
        "MMIO_WRITE(SC_RSID, RSID_ALL);",
        "MMIO_WRITE(SC_RSID, 0u);",
        f"{MODEL_TESTS}::test_rsid_is_write_one_to_clear",
        "every later boot reports the old causes too",
    ),
    "uart-divisor-off-by-one": (
        f"{LPC}/board_lpc1768.c",
        "MMIO_WRITE(U0DLL, DLL_OF(dl));",
        "MMIO_WRITE(U0DLL, DLL_OF(dl + 1u));",
        f"{MODEL_TESTS}::test_watchdog_is_fed_during_a_fil_stream_at_115200_baud",
        "10 % off the host's baud: every byte garbled",
    ),
    "i2c-timeout-not-timed": (
        f"{LPC}/lpc1768_i2c.c",
        "if ((uint32_t)(lpc_micros() - start) > LPC_I2C_TIMEOUT_US) {\n            return -1;",
        "if ((uint32_t)(lpc_micros() - start) > 4u * LPC_I2C_TIMEOUT_US) {\n            return -1;",
        f"{MODEL_TESTS}::test_clock_stretching_is_waited_for_within_the_timeout",
        "a stuck bus holds the main loop 4 ms per wait",
    ),
    "harness-no-progress-deadline": (
        "gfopt/fil/harness.py",
        "        if now - self.base_progress > self.progress_timeout_s:",
        "        if False:",
        f"{FAIL_TESTS}::test_a_board_that_answers_but_never_delivers_fails_in_bounded_time",
        "a wrong SACK makes the harness probe forever",
    ),
    "harness-reset-taken-for-a-slow-board": (
        "gfopt/fil/harness.py",
        "        if (sack.next_seq - self.base) & 0xFFFF >= 0x8000:",
        "        if False:",
        f"{FAIL_TESTS}::test_a_watchdog_reset_during_the_stream_is_reported_as_a_reset",
        "a board that rebooted is reported as a poor link or out of tolerance",
    ),
    "calibration-digest-without-its-q-format": (
        f"{FW}/src/gfopt_layout_config.c",
        "    h = fnv1a_word(h, GFOPT_BIAS_COUNTS_Q_FRAC_BITS);\n",
        "",
        "tests/test_firmware_calibration.py::test_fil_runs_the_calibrated_unit",
        "the host cannot tell this unit's calibration from one in another Q format",
    ),
    "harness-ignores-the-calibration-digest": (
        "gfopt/fil/harness.py",
        "    if hello.calibration_digest == expected:\n        return",
        "    if True:\n        return",
        "tests/test_firmware_calibration.py::test_the_hello_tells_a_calibrated_board_from_a_nominal_one",
        "a calibrated board passes for a nominal one, and the reverse",
    ),
    "harness-never-copies-requests": (
        "gfopt/fil/harness.py",
        "        if loss <= _ONE_COPY_LOSS:\n            return 1",
        "        if True:\n            return 1",
        f"{FAIL_TESTS}::test_requests_are_copied_to_the_measured_loss",
        "under heavy loss every lost request costs a silence",
    ),
}


def _copy(dest: Path) -> None:
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache")
    shutil.copytree(ROOT / "gfopt", dest / "gfopt", ignore=ignore)
    shutil.copytree(ROOT / "tests", dest / "tests", ignore=ignore)
    shutil.copy2(ROOT / "pyproject.toml", dest / "pyproject.toml")


def run_one(name: str, timeout_s: float) -> int:
    """0: the test failed as it must; 1: it passed; 2: the breakage does not apply."""
    path, old, new, test, _ = BREAKAGES[name]
    with tempfile.TemporaryDirectory(prefix="gfopt-breakage-") as tmp:
        dest = Path(tmp)
        _copy(dest)
        target = dest / path
        text = target.read_text()
        if text.count(old) != 1:
            print(f"{name}: does not apply (the text to break is not in {path} exactly once)")
            return 2
        target.write_text(text.replace(old, new))
        env = dict(os.environ, PYTHONPATH=str(dest), GFOPT_CACHE_DIR=str(dest / "cache"))
        cmd = [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-x",
            "-p",
            "no:xdist",
            "-p",
            "no:cacheprovider",
            f"--timeout={timeout_s:g}",
            test,
        ]
        proc = subprocess.run(cmd, cwd=dest, env=env, capture_output=True, text=True, check=False)
        check = subprocess.run(
            [sys.executable, "-c", "import gfopt; print(gfopt.__file__)"],
            cwd=dest,
            env=env,
            capture_output=True,
            text=True,
            check=False,
        )
        if not check.stdout.startswith(str(dest)):
            print(f"{name}: the copy was not the gfopt imported ({check.stdout.strip()})")
            return 2
    caught = proc.returncode != 0
    last = (proc.stdout.strip().splitlines() or [""])[-1]
    print(f"{name}: {'caught' if caught else 'NOT CAUGHT'} by {test.split('::')[-1]} ({last})")
    return 0 if caught else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", action="append", choices=sorted(BREAKAGES))
    parser.add_argument("--list", action="store_true")
    parser.add_argument("--timeout", type=float, default=90.0, help="per test run, seconds")
    args = parser.parse_args(argv)
    if args.list:
        for name, (path, _, _, test, why) in BREAKAGES.items():
            print(f"{name:40s} {path}: {why}\n{'':40s} caught by {test}")
        return 0
    worst = 0
    for name in args.only or BREAKAGES:
        worst = max(worst, run_one(name, args.timeout))
    return worst


if __name__ == "__main__":
    sys.exit(main())
