"""Units: the one place gfopt converts lengths, accelerations and small angles to SI.

gfopt computes in SI (m, s, rad, m/s^2).  Layout files may give positions in
another length unit, and users give sensor errors in the units of a datasheet
(mg, ug/sqrt(Hz), ppm, mrad).  Every conversion goes through this module, so
each factor is written once::

    from gfopt import units

    units.metres_per("mm")          # 0.001
    units.mg_to_mps2(3.9)           # 0.038245935 (one ADXL345 LSB)
    units.mrad_to_rad(0.5)          # 0.0005

The helpers multiply in the order written in their docstrings, so a value
converted here is bit for bit the value of the same product written by hand.
They accept Python floats and NumPy arrays alike.
"""

from __future__ import annotations

import math

from gfopt.errors import GfoptError

__all__ = [
    "G0",
    "METRES_PER_UNIT",
    "RAD_S_TO_DEG_H",
    "deg_to_rad",
    "g_to_mps2",
    "metres_per",
    "mg_to_mps2",
    "mm_to_m",
    "mps2_to_mg",
    "mrad_to_rad",
    "ppm_to_fraction",
    "rad_to_deg",
    "to_metres",
    "ug_to_mps2",
]

#: Standard gravity, m/s^2 (the CGPM's g_n; the ADXL345 datasheet's "g").
G0 = 9.80665

#: Physical length units a layout may be written in, and metres per unit.
#: (A layout may also be ``"normalised"``, the paper's L/2 = 1; that is not a
#: physical unit and has no factor: see :data:`gfopt.layout.LENGTH_UNITS`.)
METRES_PER_UNIT: dict[str, float] = {
    "m": 1.0,
    "cm": 1e-2,
    "mm": 1e-3,
    "in": 0.0254,
}

#: rad/s to deg/h (for gyro-style drift figures).
RAD_S_TO_DEG_H = 180 / math.pi * 3600


def metres_per(unit: str) -> float:
    """Metres per `unit` (one of :data:`METRES_PER_UNIT`).

    Raises:
        GfoptError: a normalised or unknown unit.
    """
    if unit == "normalised":
        raise GfoptError(
            "layout is normalised (L/2 = 1); give the cube edge in metres", where="length unit"
        )
    try:
        return METRES_PER_UNIT[unit]
    except KeyError:
        raise GfoptError(
            f"unknown length unit {unit!r} (known: {', '.join(METRES_PER_UNIT)})",
            where="length unit",
        ) from None


def to_metres(value, unit: str):
    """``value * metres_per(unit)``."""
    return value * metres_per(unit)


def mm_to_m(value):
    """Millimetres to metres: ``value * 1e-3``."""
    return value * 1e-3


def g_to_mps2(value):
    """Multiples of standard gravity to m/s^2: ``value * G0``."""
    return value * G0


def mg_to_mps2(value):
    """Milli-g to m/s^2: ``value * 1e-3 * G0``."""
    return value * 1e-3 * G0


def mps2_to_mg(value):
    """m/s^2 to milli-g: ``value / (1e-3 * G0)``."""
    return value / (1e-3 * G0)


def ug_to_mps2(value):
    """Micro-g to m/s^2 (also ug/sqrt(Hz) to m/s^2/sqrt(Hz)): ``value * 1e-6 * G0``."""
    return value * 1e-6 * G0


def ppm_to_fraction(value):
    """Parts per million to a fraction: ``value * 1e-6``."""
    return value * 1e-6


def mrad_to_rad(value):
    """Milliradians to radians: ``value * 1e-3``."""
    return value * 1e-3


def deg_to_rad(value):
    """Degrees to radians (``math.radians`` for scalars, ``numpy.radians`` for arrays)."""
    if isinstance(value, (int, float)):
        return math.radians(value)
    import numpy as np

    return np.radians(value)


def rad_to_deg(value):
    """Radians to degrees (``math.degrees`` for scalars, ``numpy.degrees`` for arrays)."""
    if isinstance(value, (int, float)):
        return math.degrees(value)
    import numpy as np

    return np.degrees(value)
