"""Smoke tests of the simulation studies: each runs end to end on a small budget and writes its files."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load(study: str):
    spec = importlib.util.spec_from_file_location(
        f"study_{study}", ROOT / "studies" / study / "run.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(
    "study,args,files",
    [
        (
            "section5",
            ["--seeds", "2"],
            [
                "fig6_raw_signals.png",
                "fig9_angular_rate.png",
                "fig11_position_error.png",
                "summary.json",
                "summary.md",
            ],
        ),
        (
            "gdop_vs_error",
            ["--seeds", "1", "--duration", "2"],
            ["table.md", "table.csv", "summary.json", "gdop_vs_error.png"],
        ),
        (
            "mounting_tolerance",
            ["--draws", "3"],
            ["table.md", "table.csv", "summary.json", "mounting_tolerance.png"],
        ),
    ],
)
def test_study_runs_and_writes_its_outputs(tmp_path, study, args, files):
    load(study).main([*args, "--out", str(tmp_path)])
    for name in files:
        assert (tmp_path / name).stat().st_size > 0, name
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporaries
    summary = json.loads((tmp_path / "summary.json").read_text())
    if study == "section5":
        # The Table 1 procedure recovers the injected biases; Table 1's bias gives no rate drift.
        assert summary["table1_recovered_from_rest_mg"] == pytest.approx([4.2, 2.5, 5.4], abs=0.1)
        assert abs(summary["table1_bias_only_no_noise"]["rate_error_norm"]) < 1e-9
    if study == "mounting_tolerance":
        for check in summary["simulation_check"]:
            assert check["simulated_dps"] == pytest.approx(check["predicted_dps"], rel=1e-6)
