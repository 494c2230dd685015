"""`gfopt simulate --scenario handheld`: end to end through the real console script once, then
in this process (:func:`gfopt.cli.run`: the same parsing and exit statuses) to keep them quick."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

GFOPT = str(Path(sys.executable).with_name("gfopt"))
HANDHELD = (
    "simulate",
    "mimu4444-corners",
    "--scenario",
    "handheld",
    "--duration",
    "80",
    "--poses",
    "2",
    "--seed",
    "1",
    "--unit-seed",
    "2",
)


def gfopt(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [GFOPT, *args], cwd=cwd, capture_output=True, text=True, timeout=120, check=False
    )


def in_process(capsys, monkeypatch, cwd: Path, *args: str) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``gfopt ARGS`` run by :func:`gfopt.cli.run` in `cwd`."""
    from gfopt.cli import run

    monkeypatch.chdir(cwd)
    capsys.readouterr()
    status = run(list(args))
    out = capsys.readouterr()
    return status, out.out, out.err


def test_writes_the_recording_and_its_truth(tmp_path):
    from gfopt import catalogue
    from gfopt.recording import read_recording
    from gfopt.simulate import HandheldMotion, simulate_handheld

    res = gfopt(
        *HANDHELD,
        "--gravity",
        "9.8123",
        "-o",
        "rec.h5",
        "--truth",
        "truth.json",
        "--json",
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["poses"] == 2 and summary["gravity"] == 9.8123 and summary["drift_level"] == 1.0
    board = catalogue.load("mimu4444-corners")
    rec = read_recording(tmp_path / "rec.h5", layout=board)
    run = simulate_handheld(
        board, seed=1, unit_seed=2, duration=80.0, gravity=9.8123, motion=HandheldMotion(poses=2)
    )
    np.testing.assert_array_equal(rec.readings, run.recording.readings)
    np.testing.assert_array_equal(rec.clipped, run.recording.clipped)
    assert summary["clipped_samples"] == int(run.recording.clipped.any(axis=1).sum())
    truth = json.loads((tmp_path / "truth.json").read_text())
    assert truth["unit_seed"] == 2 and truth["gravity"] == 9.8123
    np.testing.assert_array_equal(np.array(truth["p"]), run.truth.p)


def test_text_summary_and_no_drift(tmp_path, capsys, monkeypatch):
    status, out, err = in_process(capsys, monkeypatch, tmp_path, *HANDHELD, "--drift", "0")
    assert status == 0, err
    assert "2 static poses" in out and "drift level 0" in out
    assert "largest accelerometer drift 0.00 mg" in out


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (("--tilt-deg", "3"), "--tilt-deg: does not apply to --scenario handheld"),
        (("--calibration", "cal.json"), "--calibration:"),
        (("--poses", "4"), "--duration:"),
        (("--drift", "-1"), "--drift: must be zero or positive"),
    ],
)
def test_bad_options_exit_2_in_one_line(tmp_path, capsys, monkeypatch, extra, message):
    status, _, err = in_process(capsys, monkeypatch, tmp_path, *HANDHELD, *extra, "-o", "rec.csv")
    assert status == 2
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "rec.csv").exists()


def test_handheld_options_refused_for_table_scenarios(tmp_path, capsys, monkeypatch):
    status, _, err = in_process(
        capsys,
        monkeypatch,
        tmp_path,
        "simulate",
        "hm2017-proposed",
        "--scenario",
        "tumble",
        "--drift",
        "1",
    )
    assert status == 2 and "--drift: applies to --scenario handheld only" in err


def _calibration_file(path: Path, status: str) -> None:
    """A version-2 calibration of hm2017-proposed (5 cm) as ``gfopt calibrate`` writes one."""
    from gfopt import catalogue
    from gfopt.calibrate import write_calibration
    from gfopt.simulate import layout_in_metres

    layout = layout_in_metres(catalogue.load("hm2017-proposed"), 0.05)
    elements = [
        {
            "id": sensor,
            "kind": "accelerometer",
            "group": layout.chips[i] or sensor,
            "bias": 0.01,
            "bias_std": 0.001,
            "bias_unit": "m/s^2",
            "bias_drift": 0.0,
            "bias_drift_std": None,
            "scale_factor": 0.001,
            "scale_factor_std": 1e-4,
            "direction": layout.directions[i].tolist(),
            "gain": (1.001 * layout.directions[i]).tolist(),
            "gain_std": [1e-4] * 3,
            "nominal_direction": layout.directions[i].tolist(),
            "position_m": layout.positions[i].tolist(),
            "position_std": [1e-4] * 3,
            "nominal_position_m": layout.positions[i].tolist(),
        }
        for i, sensor in enumerate(layout.ids)
    ]
    write_calibration(
        {
            "format": "gfopt-calibration",
            "version": 2,
            "status": status,
            "failures": [] if status == "ok" else ["reduced chi2 7.3 outside [0.5, 2]"],
            "layout": {
                "name": layout.name,
                "content_hash": layout.content_hash(),
                "length_unit": "m",
                "cube_edge": layout.cube_edge,
                "n_sensors": layout.n_sensors,
            },
            "gauge": "test",
            "gravity": {"value_mps2": 9.81, "std": None, "fitted": False},
            "t_ref_s": 0.0,
            "elements": elements,
            "parameters": [],
            "estimate": [],
            "covariance": [],
            "undetermined": [],
            "fit": {"converged": True, "chi2": 7.3, "dof": 1, "reduced_chi2": 7.3},
            "static_intervals": [],
            "report": {},
        },
        path,
    )


def test_simulate_refuses_a_calibration_marked_failed(tmp_path, capsys, monkeypatch):
    args = ("simulate", "hm2017-proposed", "--scenario", "static", "--duration", "1", "--json")
    _calibration_file(tmp_path / "ok.json", "ok")
    status, _, err = in_process(capsys, monkeypatch, tmp_path, *args, "--calibration", "ok.json")
    assert status == 0, err
    _calibration_file(tmp_path / "failed.json", "failed")
    status, _, err = in_process(
        capsys, monkeypatch, tmp_path, *args, "--calibration", "failed.json", "-o", "run.csv"
    )
    assert status == 2 and "marked failed" in err and "chi2 7.3" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "run.csv").exists()
