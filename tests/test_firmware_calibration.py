"""Calibrated firmware: the header of a unit as built, and the C core's corrections against Python.

The calibration comes from the real pipeline (a simulated calibration recording of one
unit, fitted by :func:`gfopt.calibrate.calibrate`); the test vectors are the same unit
(same ``unit_seed``) in another scenario.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from gfopt import Layout
from gfopt.calibrate import (
    Calibration,
    calibrate,
    read_calibration,
    recording_from_run,
    write_calibration,
)
from gfopt.catalogue import load
from gfopt.errors import GfoptError
from gfopt.export.c_header import ADXL345_LSB_MPS2, render_c_header
from gfopt.firmware import build, calibration_digest
from gfopt.simulate import SensorModel, estimate, simulate

from helpers import run_cli

from test_calibrate import UNIT, _run
from test_firmware_core import _assert_float32_close, _numpy_reference, _run_vectors
from test_firmware_header import _parse_matrix

pytestmark = pytest.mark.requires("gcc")

EDGE = 0.05
RATE = 100.0
FRAMES = 300
UNIT_SEED = 5  # the unit test_calibrate's recording is of
#: The integer path's documented bound (docs/firmware.md), and the float32 path's with
#: the dense as-built S (measured up to 2.8e-5 on hm2017-a1 tumble).
RTOL_COUNTS, RTOL_FLOAT = 2e-5, 5e-5


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """(nominal layout in metres, calibration file, the fitted Calibration read back)."""
    run = _run(unit_seed=UNIT_SEED)
    fit = calibrate(run.layout, recording_from_run(run))
    path = tmp_path_factory.mktemp("cal") / "cal.json"
    write_calibration(fit.to_dict(provenance={"command": "gfopt calibrate (test)"}), path)
    return run.layout, path, read_calibration(path, run.layout)


def _unit_run(layout_m, scenario="tumble", seed=3):
    """The unit UNIT_SEED of `layout_m` (its errors as in test_calibrate) in `scenario`."""
    return simulate(
        layout_m,
        scenario=scenario,
        duration=(FRAMES - 1) / RATE,
        rate_hz=RATE,
        seed=seed,
        sensor_model=SensorModel.adxl345(**UNIT),
        unit_seed=UNIT_SEED,
    )


def _stacked(est) -> np.ndarray:
    return np.hstack([est.wdot, est.w, est.p])


def test_header_holds_the_unit_as_built(fitted):
    layout_m, _, cal = fitted
    header = render_c_header(
        load("hm2017-proposed"), edge_m=EDGE, fixed_point=True, calibration=cal
    )
    assert f'#define GFOPT_CALIBRATION_LAYOUT_HASH "{layout_m.content_hash()}"' in header
    assert "gfopt calibrate (test)" in header
    # S of the as-built unit, recomputed with NumPy from the calibration's geometry.
    r, th = cal.positions, cal.directions
    S = np.linalg.pinv(np.hstack([np.cross(r, th), th]))
    assert np.allclose(
        _parse_matrix(header, "gfopt_estimator"), S, rtol=1e-6, atol=1e-6 * abs(S).max()
    )

    def table(name, dtype=float):
        body = re.search(rf"{name}\[GFOPT_NUM_SENSORS\] = \{{\s*(.*?)\s*\}};", header, re.S).group(
            1
        )
        return np.array([dtype(v.strip().rstrip("f")) for v in body.split(",")])

    def define(name):
        return int(re.search(rf"#define {name} (\d+)", header).group(1))

    k = 1.0 / (1.0 + cal.scale_factor)
    assert np.allclose(table("gfopt_bias_mps2"), cal.bias, rtol=1e-7, atol=1e-9)
    assert np.allclose(table("gfopt_scale_correction"), k, rtol=1e-7)
    fb, fk = define("GFOPT_BIAS_COUNTS_Q_FRAC_BITS"), define("GFOPT_SCALE_CORRECTION_Q_FRAC_BITS")
    counts = table("gfopt_bias_counts_q", int) / 2.0**fb
    assert np.all(np.abs(counts - cal.bias / ADXL345_LSB_MPS2) <= 2.0**-fb)
    assert np.all(np.abs(table("gfopt_scale_correction_q", int) / 2.0**fk - k) <= 2.0**-fk)
    # Without a calibration: the nominal header, no correction tables.
    plain = render_c_header(load("hm2017-proposed"), edge_m=EDGE, fixed_point=True)
    assert "GFOPT_HAVE_CALIBRATION" not in plain and "gfopt_bias" not in plain


@pytest.mark.parametrize("name", ["hm2017-proposed", "hm2017-a3"])
def test_calibrated_c_core_matches_python(fitted, name):
    """Every path of the C core equals estimate(..., calibration=cal) on the unit's readings.

    hm2017-proposed: the fitted calibration; hm2017-a3 (coupled even as designed): the
    true unit (Calibration.exact), which the C core takes the same way.
    """
    layout_m, cal = fitted[0], fitted[2]
    run = _unit_run(load(name).scaled_to(EDGE, "m"))
    if name != "hm2017-proposed":
        layout_m, cal = run.layout, Calibration.exact(run)
    counts, readings = run.counts, run.counts * run.sensor_model.lsb
    ref = _stacked(estimate(layout_m, readings, RATE, estimator="recursive", calibration=cal))
    # Python's calibrated estimate, once more: corrected readings and as-built layout by hand.
    corrected = (readings - cal.bias) / (1.0 + cal.scale_factor)
    built = Layout(
        ids=layout_m.ids, positions=cal.positions, directions=cal.directions, length_unit="m"
    )
    assert np.allclose(_numpy_reference(built, corrected, 1 / RATE), ref, rtol=1e-9, atol=1e-9)
    header = render_c_header(load(name), edge_m=EDGE, fixed_point=True, calibration=cal)
    program = build("host-vectors", header).program
    for mode, samples, rtol in (
        ("counts", counts, RTOL_COUNTS),
        ("counts-hybrid", counts, RTOL_COUNTS),
        ("float", readings, RTOL_FLOAT),
        ("counts-float", counts, RTOL_FLOAT),
    ):
        _assert_float32_close(_run_vectors(program, mode, samples), ref, rtol)
    # The uncalibrated estimate is far from it: the corrections matter on this unit.
    nominal = _stacked(estimate(layout_m, readings, RATE, estimator="recursive"))
    with pytest.raises(AssertionError):
        _assert_float32_close(nominal, ref, 100 * RTOL_FLOAT)


def test_each_correction_is_applied(fitted):
    """Another bias on one element, or another scale factor, changes the C result as in Python.

    (Small enough that the rate stays inside the integer path's range, which Python's has not.)
    """
    layout_m, _, cal = fitted
    run = _unit_run(layout_m, "rotating-table", seed=4)
    counts, readings = run.counts, run.counts * run.sensor_model.lsb
    bias = cal.bias.copy()
    bias[0] += 0.02 * 9.80665  # 20 mg more on the first element
    scale = cal.scale_factor.copy()
    scale[5] += 0.02
    for changed in (
        dataclasses.replace(cal, bias=bias),
        dataclasses.replace(cal, scale_factor=scale),
    ):
        want = _stacked(
            estimate(layout_m, readings, RATE, estimator="recursive", calibration=changed)
        )
        program = build(
            "host-vectors",
            render_c_header(
                load("hm2017-proposed"), edge_m=EDGE, fixed_point=True, calibration=changed
            ),
        ).program
        for mode, samples, rtol in (
            ("counts", counts, RTOL_COUNTS),
            ("float", readings, RTOL_FLOAT),
        ):
            got = _run_vectors(program, mode, samples)
            _assert_float32_close(got, want, rtol)
            with pytest.raises(AssertionError):  # the fitted calibration's estimate differs
                _assert_float32_close(
                    got,
                    _stacked(
                        estimate(layout_m, readings, RATE, estimator="recursive", calibration=cal)
                    ),
                    100 * rtol,
                )


def test_header_refuses_what_does_not_fit(fitted):
    _, _, cal = fitted
    with pytest.raises(GfoptError, match="does not fit"):
        render_c_header(load("hm2017-a2"), edge_m=EDGE, calibration=cal)
    with pytest.raises(GfoptError, match="another --edge"):
        render_c_header(load("hm2017-proposed"), edge_m=0.06, calibration=cal)
    bias = cal.bias.copy()
    bias[3] = 200.0  # beyond the ADXL345's 16 g
    with pytest.raises(GfoptError, match=f"element {cal.ids[3]}: bias"):
        render_c_header(
            load("hm2017-proposed"), edge_m=EDGE, calibration=dataclasses.replace(cal, bias=bias)
        )


def test_corrections_on_the_nominal_geometry(fitted):
    """Bias and scale alone (the nominal, sparse and decoupled S): the sparse integer sums."""
    layout_m, _, cal = fitted
    cal = dataclasses.replace(cal, positions=layout_m.positions, directions=layout_m.directions)
    run = _unit_run(layout_m, "rotating-table", seed=6)
    counts, readings = run.counts, run.counts * run.sensor_model.lsb
    want = _stacked(estimate(layout_m, readings, RATE, estimator="recursive", calibration=cal))
    header = render_c_header(
        load("hm2017-proposed"), edge_m=EDGE, fixed_point=True, calibration=cal
    )
    assert np.count_nonzero(_parse_matrix(header, "gfopt_estimator")) < 6 * 12  # sparse
    program = build("host-vectors", header).program
    for mode, samples, rtol in (("counts", counts, RTOL_COUNTS), ("float", readings, RTOL_FLOAT)):
        _assert_float32_close(_run_vectors(program, mode, samples), want, rtol)


def test_cli_export_and_firmware_take_the_calibration(fitted, tmp_path):
    _, path, cal = fitted
    out = tmp_path / "unit.h"
    proc = run_cli(
        "export",
        "hm2017-proposed",
        "--format",
        "c",
        "--edge",
        EDGE,
        "--fixed-point",
        "--calibration",
        path,
        "-o",
        out,
    )
    assert proc.returncode == 0, proc.stderr
    assert out.read_text() == render_c_header(
        load("hm2017-proposed"), edge_m=EDGE, fixed_point=True, calibration=cal
    )
    proc = run_cli(
        "firmware",
        "hm2017-proposed",
        "--target",
        "host",
        "--edge",
        EDGE,
        "--calibration",
        path,
        "-o",
        tmp_path / "fw",
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "fw" / "gfopt_layout.h").read_text() == render_c_header(
        load("hm2017-proposed"), edge_m=EDGE, fixed_point=True, calibration=cal
    )


_C = ("--format", "c")


@pytest.mark.parametrize(
    "command, args, message",
    [
        ("export", ("hm2017-a3", *_C, "--edge", EDGE, "--calibration", "{cal}"), "layout hash"),
        (
            "export",
            ("hm2017-proposed", *_C, "--edge", 0.06, "--calibration", "{cal}"),
            "another --edge",
        ),
        (
            "export",
            ("hm2017-proposed", *_C, "--edge", EDGE, "--calibration", "{bad}"),
            "not a gfopt calibration file",
        ),
        (
            "export",
            ("hm2017-proposed", *_C, "--edge", EDGE, "--calibration"),
            "requires an argument",
        ),
        (
            "export",
            ("hm2017-proposed", "--format", "json", "--calibration", "{cal}"),
            "--format c only",
        ),
        ("firmware", ("hm2017-a3", "--edge", EDGE, "--calibration", "{cal}"), "layout hash"),
        (
            "firmware",
            ("hm2017-proposed", "--edge", EDGE, "--calibration", "{bad}"),
            "not a gfopt calibration file",
        ),
    ],
)
def test_cli_bad_calibration_writes_nothing(fitted, tmp_path, command, args, message):
    """Another layout or size, a malformed file, no file: one line, status 2, nothing written."""
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "something else"}')
    args = [str(a).format(cal=fitted[1], bad=bad) for a in args]
    out = tmp_path / ("out.h" if command == "export" else "fw")
    proc = run_cli(command, args[0], "-o", out, *args[1:])
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert not out.exists()


def test_fil_runs_the_calibrated_unit(fitted):
    """The host board built with the calibration matches Python's calibrated reference
    on that unit's samples, and not the nominal one."""
    from gfopt.fil import run_fil
    from gfopt.fil.harness import Tolerance, compare, reference_estimates, reference_frames

    layout_m, _, cal = fitted
    report = run_fil(
        load("hm2017-proposed"), board="host", frames=FRAMES, edge_m=EDGE, calibration=cal
    )
    assert report.passed, "\n".join(report.lines())
    counts, _ = reference_frames(layout_m, "rotating-table", FRAMES, RATE, 0, cal)
    nominal = reference_estimates(layout_m, counts, RATE)
    assert not compare(report.stream.estimates, nominal, Tolerance())[2]
    # The hello says the board is calibrated, with the digest of this calibration's tables.
    assert report.hello.calibrated
    header = render_c_header(
        load("hm2017-proposed"), edge_m=EDGE, sample_rate_hz=RATE, fixed_point=True, calibration=cal
    )
    assert report.hello.calibration_digest == calibration_digest(header)
    assert any("calibrated (digest " in line for line in report.lines())


def test_the_hello_tells_a_calibrated_board_from_a_nominal_one(fitted):
    """Protocol version 4: the board sends its calibration digest; the harness refuses a
    calibrated board for a nominal run and a nominal board for a calibrated run."""
    from gfopt.fil import open_board
    from gfopt.fil.harness import _check_calibration, _Link, expected_calibration_digest, handshake

    layout_m, _, cal = fitted
    layout = load("hm2017-proposed")
    digest = expected_calibration_digest(layout, EDGE, RATE, cal)
    assert digest.strip("0") and expected_calibration_digest(layout, EDGE, RATE, None) == "0" * 16
    other = Calibration.exact(_unit_run(layout_m, scenario="static"))  # same unit, exact values
    assert expected_calibration_digest(layout, EDGE, RATE, other) != digest
    with open_board("host", layout, edge_m=EDGE, sample_rate_hz=RATE, calibration=cal) as dev:
        hello, _ = handshake(_Link(dev, None), probes=0)
    assert hello.calibration_digest == digest
    _check_calibration(hello, digest, "dev")
    with pytest.raises(GfoptError, match="this run is nominal"):
        _check_calibration(hello, "0" * 16, "dev")
    with pytest.raises(GfoptError, match="another calibration"):
        _check_calibration(hello, expected_calibration_digest(layout, EDGE, RATE, other), "dev")
    with open_board("host", layout, edge_m=EDGE, sample_rate_hz=RATE) as dev:
        nominal, _ = handshake(_Link(dev, None), probes=0)
    assert nominal.calibration_digest == "0" * 16
    with pytest.raises(GfoptError, match="board carries no calibration"):
        _check_calibration(nominal, digest, "dev")


def test_cli_fil_refuses_a_calibration_of_another_layout(fitted):
    proc = run_cli("fil", "--layout", "hm2017-a3", "--frames", 10, "--calibration", fitted[1])
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "layout hash" in proc.stderr
