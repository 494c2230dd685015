"""The ``gfopt search`` command, run as a user runs it."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from gfopt.interchange import read_layout

GFOPT = Path(sys.executable).with_name("gfopt")


def run(*args, cwd=None):
    return subprocess.run([str(GFOPT), *args], capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--sensors", "5"], "at least 6"),
        (["--sensors", "12", "--chips", "4"], "exclude each other"),
        (["--sensors", "6"], "cannot be fully decoupled"),
        (["--sensors", "12", "--triaxial"], "--triaxial needs --chips"),
        (["--chips", "4"], "add --triaxial"),
        (["--sensors", "12", "--time-limit", "0"], "--time-limit"),
        (["--sensors", "12", "--starts", "0"], "--starts"),
        (["--chips", "9", "--triaxial", "--mount", "corners"], "do not fit"),
        (["--sensors", "12", "--edge", "-0.1"], "--edge"),
        (["--sensors", "12", "-o", "out.txt"], "json or .csv"),
        (["--sensors", "12", "--pareto", "--objective", "kappa"], "--pareto"),
        (["--sensors", "12", "--seed", "-1"], "--seed"),
        (["--sensors", "12", "--mount", "sphere"], "unknown mount set 'sphere'"),
        (["--sensors", "12", "--objective", "speed"], "unknown objective 'speed'"),
        (["--sensors", "12", "--decouple", "half"], "unknown mode 'half'"),
        ([], "give --sensors"),
    ],
)
def test_bad_options_exit_2_with_one_line(args, needle, tmp_path):
    res = run("search", *args, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gfopt: error: ")
    assert needle in lines[0]
    assert list(tmp_path.iterdir()) == []  # nothing half-written


def test_search_writes_layout_scaled_and_front(tmp_path):
    out = tmp_path / "chips.json"
    res = run(
        "search",
        "--chips",
        "4",
        "--triaxial",
        "--mount",
        "corners",
        "--edge",
        "0.05",
        "--seed",
        "7",
        "-o",
        str(out),
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    assert "GDOP" in res.stdout and "1.0606602" in res.stdout
    layout = read_layout(out)
    assert layout.cube_edge == pytest.approx(0.05) and layout.length_unit == "m"
    src = layout.source
    assert src["generator"] == "gfopt search" and src["seed"] == 7
    assert src["options"]["n_units"] == 4 and src["options"]["triaxial"] is True
    assert all(math.isclose(abs(v), 0.025) for v in layout.positions.ravel())
    data = json.loads(out.read_text())
    assert data["format"] == "gfopt-layout"

    prefix = tmp_path / "front"
    res = run(
        "search",
        "--chips",
        "4",
        "--triaxial",
        "--mount",
        "corners",
        "--pareto",
        "--front",
        str(prefix),
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    for suffix in (".csv", ".md", ".png"):
        assert prefix.with_suffix(suffix).stat().st_size > 0
    header = prefix.with_suffix(".csv").read_text().splitlines()[0]
    assert header == "weight,kappa,gdop,coupling,feasible,dominated"


def test_search_json_is_one_object_with_the_summary(tmp_path):
    out = tmp_path / "chips.json"
    res = run(
        "search", "--chips", "4", "--triaxial", "--mount", "corners", "--json", "-o", str(out)
    )
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)  # the whole of stdout is one JSON object
    assert summary["gdop"] == pytest.approx(math.sqrt(9 / 8), abs=1e-12)
    assert summary["kappa"] == pytest.approx(math.sqrt(2))
    assert summary["gdop_angular"] ** 2 + summary["gdop_linear"] ** 2 == pytest.approx(9 / 8)
    assert summary["decoupled"] is True and summary["coupling"] == "none"
    assert summary["decoupling_check"]["kind"] == "exact"
    assert summary["bound"] == pytest.approx(math.sqrt(9 / 8)) and summary["bound_source"] in (
        "analytic",
        "exact",
    )
    assert summary["gap"] == pytest.approx(0.0, abs=1e-12)
    assert summary["starts"] == math.comb(8, 4) and summary["seed"] == 0
    assert summary["seconds"] > 0 and summary["layout"] == str(out)
    assert read_layout(out).n_sensors == 12


def test_search_json_reports_no_gap_without_a_decoupled_layout(tmp_path):
    res = run("search", "--sensors", "7", "--mount", "faces", "--aligned", "--json")
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["decoupled"] is False and summary["gap"] is None
    assert summary["bounds"]["exact"] is None
    assert summary["decoupling_check"]["kind"] == "exact"  # decided exactly: coupled
    assert summary["decoupling_check"]["decoupled"] != {"angular": True, "linear": True}
    assert summary["layout"] is None
