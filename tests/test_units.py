"""gfopt.units: each factor against its definition, written out independently here."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gfopt import units
from gfopt.errors import GfoptError
from gfopt.layout import LENGTH_UNITS

finite = st.floats(-1e6, 1e6, allow_nan=False)


def test_constants_are_the_definitions():
    assert units.G0 == 9.80665  # CGPM 1901, exact by definition
    assert units.METRES_PER_UNIT == {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
    assert units.RAD_S_TO_DEG_H == pytest.approx(206264.806247, rel=1e-12)  # 3600 * 180 / pi


def test_layout_units_are_the_units_table_plus_normalised():
    assert LENGTH_UNITS == {"normalised": None, **units.METRES_PER_UNIT}


def test_metres_per_refuses_normalised_and_unknown():
    with pytest.raises(GfoptError, match="normalised"):
        units.metres_per("normalised")
    with pytest.raises(GfoptError, match="unknown length unit 'ft'"):
        units.metres_per("ft")


@given(finite)
def test_helpers_equal_the_products_written_by_hand(x):
    # Bit-for-bit: callers replaced hand-written products with these helpers.
    assert units.mg_to_mps2(x) == x * 1e-3 * 9.80665
    assert units.ug_to_mps2(x) == x * 1e-6 * 9.80665
    assert units.g_to_mps2(x) == x * 9.80665
    assert units.mps2_to_mg(x) == x / (1e-3 * 9.80665)
    assert units.ppm_to_fraction(x) == x * 1e-6
    assert units.mrad_to_rad(x) == x * 1e-3
    assert units.mm_to_m(x) == x * 1e-3
    assert units.to_metres(x, "in") == x * 0.0254
    assert units.deg_to_rad(x) == math.radians(x)
    assert units.rad_to_deg(x) == math.degrees(x)


def test_round_trips_and_arrays():
    a = np.linspace(-20.0, 20.0, 41)
    assert np.allclose(units.mps2_to_mg(units.mg_to_mps2(a)), a, rtol=1e-15, atol=0)
    assert np.array_equal(units.deg_to_rad(a), np.radians(a))
    assert np.allclose(units.rad_to_deg(units.deg_to_rad(a)), a, rtol=1e-15, atol=1e-15)
    # One ADXL345 LSB (3.9 mg) and its +/-16 g range, in m/s^2.
    assert units.mg_to_mps2(3.9) == pytest.approx(0.038245935, rel=1e-15)
    assert units.g_to_mps2(16) == pytest.approx(156.9064, rel=1e-15)
