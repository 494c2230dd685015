"""The checked options of a simulation: the same checks and messages for Python and the CLI."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gfopt import catalogue
from gfopt.errors import GfoptError, RankDeficientError
from gfopt.layout import Layout
from gfopt.simulate import (
    ESTIMATORS,
    SCENARIO_NAMES,
    SCENARIOS,
    SensorModel,
    estimate,
    layout_in_metres,
    scenario_options,
)

G = 9.80665  # standard gravity, written out here on purpose (not gfopt.units.G0)


def test_choices_are_the_library_tables():
    assert SCENARIO_NAMES == ("static", "rotating-table", "tumble", "csv", "calibration")
    assert tuple(SCENARIOS) == SCENARIO_NAMES
    assert ESTIMATORS == ("auto", "linear", "recursive", "augmented")


def test_from_options_converts_datasheet_units():
    model = SensorModel.from_options(
        odr=400.0, bias_mg=2.0, scale_ppm=300.0, misalign_mrad=1.5, mount_mm=0.2, mount_mrad=4.0
    )
    assert model == SensorModel.adxl345(
        odr_hz=400.0,
        bias_std=2.0 * 1e-3 * G,
        scale_factor_std=300.0 * 1e-6,
        misalignment_std_rad=1.5 * 1e-3,
        mount_position_std_m=0.2 * 1e-3,
        mount_angle_std_rad=4.0 * 1e-3,
    )
    assert model.bias_std == pytest.approx(0.0196133, rel=1e-12)
    assert SensorModel.from_options() == SensorModel.adxl345()
    assert SensorModel.from_options(ideal=True, bias_mg=5.0) == SensorModel.ideal()
    off = SensorModel.from_options(noise=False, quantise=False)
    assert not off.noise and not off.quantise and not off.saturate


@pytest.mark.parametrize(
    "options,message",
    [
        ({"odr": 0.0}, "odr: must be positive, got 0.0"),
        ({"odr": math.inf}, "odr: must be positive"),
        ({"bias_mg": -1.0}, "bias_mg: must be zero or positive, got -1.0"),
        ({"scale_ppm": math.nan}, "scale_ppm: must be zero or positive"),
        ({"mount_mm": math.inf}, "mount_mm: must be zero or positive"),
        ({"mount_mrad": -0.1, "ideal": True}, "mount_mrad: must be zero or positive"),
        ({"misalign_mrad": True}, "misalign_mrad: must be zero or positive"),
    ],
)
def test_from_options_refuses_impossible_values(options, message):
    with pytest.raises(GfoptError) as info:
        SensorModel.from_options(**options)
    assert message in str(info.value)


def test_scenario_options():
    assert scenario_options("csv", trajectory="t.csv") == {"path": "t.csv"}
    assert scenario_options("rotating-table", tilt_deg=2.0, table_rate_dps=90.0) == {
        "tilt_deg": 2.0,
        "rate_dps": 90.0,
    }
    assert scenario_options("tumble") == {}
    for kwargs, message in (
        ({"scenario": "spin"}, "scenario: unknown scenario 'spin' (known: static, rotating"),
        ({"scenario": "csv"}, "trajectory: scenario csv needs a trajectory file"),
        ({"scenario": "static", "trajectory": "t.csv"}, "trajectory: only scenario csv"),
        ({"scenario": "tumble", "tilt_deg": 1.0}, "tilt_deg: applies to scenario rotating-table"),
        ({"scenario": "static", "table_rate_dps": 9.0}, "table_rate_dps: applies to scenario"),
        ({"scenario": "rotating-table", "tilt_deg": math.nan}, "tilt_deg: must be a finite"),
    ):
        with pytest.raises(GfoptError) as info:
            scenario_options(**kwargs)
        assert message in str(info.value)


def test_estimate_refuses_a_rank_deficient_layout():
    # Six elements along x at three points on the x axis: rotation about x is not observed.
    base = catalogue.load("hm2017-a1")
    positions = np.array([[x, 0.0, 0.0] for x in (-0.02, 0.0, 0.02, -0.02, 0.0, 0.02)])
    directions = np.array([[0, 1.0, 0], [0, 1.0, 0], [0, 0, 1.0], [0, 0, 1.0], [1.0, 0, 0],
                           [1.0, 0, 0]])  # fmt: skip
    layout = Layout(
        name="line", ids=base.ids, positions=positions, directions=directions, length_unit="m"
    )
    with pytest.raises(RankDeficientError, match="layout line: regression matrix J has rank"):
        estimate(layout, np.zeros((4, 6)), 100.0)
    # The same check does not refuse a good layout.
    good = layout_in_metres(base)
    assert estimate(good, np.zeros((4, 6)), 100.0).w.shape == (4, 3)


def test_lazy_export_table_names_what_each_module_defines():
    import importlib

    import gfopt.simulate as package

    for name, module in package._EXPORTS.items():
        assert name in importlib.import_module(module).__all__, (name, module)
