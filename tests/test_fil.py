"""Firmware in the loop on the emulated boards (host pty, QEMU mps2-an385), faults, errors."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from gfopt.catalogue import load
from gfopt.errors import GfoptError
from gfopt.fil import Tolerance, open_board, parse_faults, run_fil

from helpers import run_cli

# Every board here is built from the C sources: the host board with gcc.
pytestmark = pytest.mark.requires("gcc")
needs_qemu = pytest.mark.requires("qemu-system-arm", "arm-none-eabi-gcc")

FAULTS = "drop=0.003,flip=0.003,burst=0.02,stall=0.01"


def _check_clean(report, frames):
    assert report.passed, "\n".join(report.lines())
    s, b = report.stream, report.board_stats
    # Nothing corrupted, lost or out of order.  A loaded machine can still stall
    # the emulator past the retry timeout: such resends are timeout probes only.
    assert s.bad_at_host == 0 and b.bad == 0 and b.out_of_order == 0 and s.naks == 0
    assert b.samples == frames and s.sent == frames + s.resent
    assert s.resent <= s.timeouts * 16 and b.resent <= s.resent
    assert np.all(np.isfinite(s.estimates))
    # Far inside the limits: the C core and Python agree to float32 rounding.
    for q in ("wdot", "w", "p"):
        assert report.errors[q]["max"] < 0.2 * report.limits[q]


def _check_faulty(report, frames):
    assert report.passed, "\n".join(report.lines())
    s, b = report.stream, report.board_stats
    assert report.injected["dropped"] > 0 and report.injected["flipped"] > 0
    assert report.injected["bursts"] > 0
    assert s.resent > 0 and b.bad > 0  # the board rejected corrupt frames by CRC
    assert b.samples == frames  # every sample processed exactly once
    assert s.sent == frames + s.resent


def test_host_board_clean_and_coupled_with_faults():
    report = run_fil(load("hm2017-proposed"), board="host", frames=300, seed=1)
    _check_clean(report, 300)
    text = "\n".join(report.lines())
    for phrase in ("max", "rms", "resent", "round trip", "frames/s", "115200-baud", "PASS"):
        assert phrase in text
    faulty = run_fil(load("hm2017-a3"), board="host", scenario="tumble", frames=300, seed=2,
                     faults=parse_faults(FAULTS))
    _check_faulty(faulty, 300)


@needs_qemu
def test_qemu_board_clean_and_with_faults():
    report = run_fil(load("hm2017-proposed"), board="qemu", frames=300, seed=1)
    assert report.hello.board == "qemu"
    _check_clean(report, 300)
    faulty = run_fil(load("hm2017-a2"), board="qemu", frames=200, seed=4,
                     faults=parse_faults(FAULTS))
    assert faulty.hello.board == "qemu"
    _check_faulty(faulty, 200)


def test_boards_give_identical_estimates_and_tolerance_can_fail():
    layout = load("hm2017-a1")
    a = run_fil(layout, board="host", frames=150, seed=9)
    b = run_fil(layout, board="host", frames=150, seed=9, faults=parse_faults("drop=0.01"))
    # Delivery is exact: faults change the traffic, never the estimates.
    assert np.array_equal(a.stream.estimates, b.stream.estimates)
    strict = Tolerance(rtol={"wdot": 0.0, "w": 0.0, "p": 0.0},
                       atol={"wdot": 0.0, "w": 0.0, "p": 0.0})
    c = run_fil(layout, board="host", frames=150, seed=9, tolerance=strict)
    assert not c.passed and "FAIL" in c.lines()[-1]


def test_fil_cli(tmp_path):
    proc = run_cli("fil", "--layout", "hm2017-proposed", "--board", "host", "--frames", "100",
                   "--inject", "flip=0.005", "--seed", "3")
    assert proc.returncode == 0, proc.stderr
    assert "result: PASS" in proc.stdout and "injected:" in proc.stdout
    # A port that does not exist: one line, exit 2, no traceback.
    dead = run_cli("fil", "--layout", "hm2017-proposed", "--port", str(tmp_path / "ttyNONE"),
                   "--frames", "10")
    assert dead.returncode == 2 and dead.stderr.count("\n") == 1
    assert "cannot open serial port" in dead.stderr and "Traceback" not in dead.stderr


@pytest.mark.parametrize("args, message", [
    (["--inject", "drop=2"], "--inject drop"),
    (["--board", "host", "--port", "/dev/null"], "either --board or --port"),
    (["--frames", "1"], "--frames"),
    (["--window", "100"], "--window"),
    (["--timeout", "0"], "--timeout"),
    (["--scenario", "nowhere"], "unknown scenario"),
])
def test_fil_cli_bad_options(capsys, args, message):
    from gfopt.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(["fil", "--layout", "hm2017-proposed", *args])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and message in err and err.count("\n") == 1


def test_silent_board_is_an_error_not_a_hang():
    master, slave = os.openpty()
    try:
        start = time.monotonic()
        with pytest.raises(GfoptError, match="never answered the hello"):
            run_fil(load("hm2017-proposed"), port=os.ttyname(slave), frames=10)
        assert time.monotonic() - start < 15
    finally:
        os.close(master)
        os.close(slave)


def test_board_running_another_layout_is_refused():
    with open_board("host", load("hm2017-proposed"), edge_m=0.05, sample_rate_hz=100.0) as dev:
        with pytest.raises(GfoptError, match="runs geometry"):
            run_fil(load("hm2017-a3"), port=dev.device, frames=10)
        with pytest.raises(GfoptError, match="runs geometry"):
            run_fil(load("hm2017-proposed"), port=dev.device, frames=10, edge_m=0.06)
