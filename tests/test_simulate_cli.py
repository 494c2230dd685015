"""End-to-end tests of `gfopt simulate` (the real console script)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

GFOPT = str(Path(sys.executable).with_name("gfopt"))


def gfopt(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [GFOPT, *args], cwd=cwd, capture_output=True, text=True, timeout=120, check=False
    )


def test_ideal_run_writes_csv_and_plot_and_summary(tmp_path):
    res = gfopt(
        "simulate",
        "hm2017-a1",
        "--scenario",
        "tumble",
        "--duration",
        "5",
        "--seed",
        "3",
        "--ideal",
        "-o",
        "run.csv",
        "--plot",
        "run.png",
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    df = pd.read_csv(tmp_path / "run.csv")
    for q in ("w", "wdot", "p"):
        for a in "xyz":
            assert {f"{q}_{a}_true", f"{q}_{a}_est"} <= set(df.columns)
    assert len(df) == 501 and df["t"].iloc[-1] == pytest.approx(5.0)
    err = np.abs(
        df[["w_x_est", "w_y_est", "w_z_est"]].to_numpy()
        - df[["w_x_true", "w_y_true", "w_z_true"]].to_numpy()
    )
    assert err.max() < 1e-3
    assert (tmp_path / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "estimator recursive" in res.stdout and "rms error" in res.stdout
    rows = [line.split() for line in res.stdout.splitlines() if line.startswith("w_")]
    assert len(rows) == 3 and all(float(r[2]) < 1e-3 for r in rows)


def test_adxl345_run_has_counts_and_tachometer(tmp_path):
    res = gfopt(
        "simulate",
        "hm2017-proposed",
        "--duration",
        "3",
        "--seed",
        "1",
        "--estimator",
        "augmented",
        "--edge",
        "0.1",
        "-o",
        "run.csv",
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    df = pd.read_csv(tmp_path / "run.csv")
    assert "tachometer" in df and "n_a11" in df and "a_a43" in df
    lsb = 3.9e-3 * 9.80665
    assert np.allclose(df["a_a11"], df["n_a11"] * lsb, rtol=1e-9)


@pytest.mark.parametrize(
    "args,message",
    [
        (["--scenario", "spin"], "scenario: unknown scenario 'spin'"),
        (["--duration", "0"], "duration: must be positive"),
        (["--rate", "-5"], "rate: must be positive"),
        (
            ["--scenario", "csv", "--trajectory", "bad.csv"],
            "bad.csv:3: column w_z: 'x' is not a number",
        ),
        (["--estimator", "augmented", "--scenario", "static"], None),
        (["--seed", "-3"], "seed: must be a non-negative integer"),
        (["--plot", "fig.jpg"], "fig.jpg: plot file must end in .png, .pdf or .svg"),
        (["--edge", "0"], "--edge: must be positive"),
        (["--odr", "0"], "--odr: must be positive"),
        (["--bias-mg", "-1"], "--bias-mg: must be zero or positive, got -1.0"),
        (["--scenario", "csv"], "--trajectory: scenario csv needs a trajectory file"),
        (["--estimator", "kalman"], "--estimator: unknown estimator 'kalman' (known: auto,"),
        (
            ["--scenario", "tumble", "--tilt-deg", "2"],
            "--tilt-deg: applies to scenario rotating-table only",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, message):
    (tmp_path / "bad.csv").write_text(
        "t,w_x,w_y,w_z,p_x,p_y,p_z\n0,0,0,0,0,0,9.8\n1,0,0,x,0,0,9.8\n"
    )
    layout = "hm2017-a1" if message is None else "hm2017-proposed"
    res = gfopt("simulate", layout, *args, "-o", "out.csv", cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gfopt: error: "), res.stderr
    assert message is None or message in lines[0], lines[0]
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "out.csv").exists()


def test_switching_noise_and_quantisation_off(tmp_path):
    res = gfopt(
        "simulate",
        "hm2017-proposed",
        "--duration",
        "2",
        "--no-noise",
        "--no-quantise",
        "-o",
        "run.csv",
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    df = pd.read_csv(tmp_path / "run.csv")
    assert not any(c.startswith("n_") for c in df.columns)  # no counts without quantisation
    assert np.allclose(df["wdot_z_est"], df["wdot_z_true"], atol=1e-9)
