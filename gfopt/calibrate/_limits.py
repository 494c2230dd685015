"""Datasheet limits the calibration's quality gate checks the fitted parameters against.

The numbers are the datasheets' *typical* initial tolerances (not guaranteed
maxima), widened by a stated margin: a fitted value beyond the limit means a
wrong fit (a wrong layout, wrong axes, a pose found in motion) far more often
than a part out of its specification.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

from gfopt.errors import FormatError
from gfopt.units import G0

__all__ = ["SENSOR_LIMITS", "SensorLimits", "sensor_limits"]

_MG = G0 * 1e-3
_DPS = math.pi / 180


@dataclasses.dataclass(frozen=True)
class SensorLimits:
    """Limits on a calibration's parameters (SI), with their source.

    Attributes:
        name: a short name.  source: where the numbers come from.
        acc_bias_mps2: largest |accelerometer bias|.  acc_scale: largest
            |scale-factor error| (fraction).  acc_misalignment_rad: largest
            angle between an accelerometer's fitted and nominal direction.
        gyro_bias_rps, gyro_scale, gyro_misalignment_rad: the same for gyros.
    """

    name: str
    source: str
    acc_bias_mps2: float
    acc_scale: float
    acc_misalignment_rad: float
    gyro_bias_rps: float
    gyro_scale: float
    gyro_misalignment_rad: float

    def to_dict(self) -> dict:
        """The limits as written into a calibration file."""
        return dataclasses.asdict(self)


#: Presets.  MPU-9150 (InvenSense PS-MPU-9150A-00 rev. 4.3, the chip family of
#: the MIMU4444): accelerometer zero-g initial tolerance +/-150 mg (x, y),
#: +/-250 mg (z), sensitivity initial tolerance +/-3 %, cross-axis +/-2 %;
#: gyro zero-rate initial tolerance +/-20 deg/s, sensitivity +/-3 %, cross-axis
#: +/-2 %.  ADXL345 (Analog Devices data sheet rev. G, gfopt's default
#: accelerometer): 0 g offset +/-150 mg (x, y), +/-250 mg (z), sensitivity at
#: full resolution 230..282 LSB/g about 256 (+/-10 %), cross-axis +/-1 %.
#: Limits: the larger of the axes' bias tolerances; twice the sensitivity
#: tolerance; misalignment 0.05 rad (the cross-axis tolerance plus about 2 deg
#: of mounting on the board).
SENSOR_LIMITS = {
    "mpu9150": SensorLimits(
        name="mpu9150",
        source="InvenSense MPU-9150 product specification rev. 4.3 (typical initial tolerances: "
        "accelerometer offset 250 mg, sensitivity 3 %, cross-axis 2 %; gyro offset 20 deg/s, "
        "sensitivity 3 %, cross-axis 2 %); limits: offsets as stated, twice the sensitivity "
        "tolerance, 0.05 rad misalignment (cross-axis plus mounting)",
        acc_bias_mps2=250 * _MG,
        acc_scale=0.06,
        acc_misalignment_rad=0.05,
        gyro_bias_rps=20 * _DPS,
        gyro_scale=0.06,
        gyro_misalignment_rad=0.05,
    ),
    "adxl345": SensorLimits(
        name="adxl345",
        source="Analog Devices ADXL345 data sheet rev. G (0 g offset up to 250 mg, sensitivity "
        "230..282 LSB/g, cross-axis 1 %); limits: the offset, twice the 10 % sensitivity "
        "tolerance, 0.05 rad misalignment; its gyro limits are the MPU-9150's",
        acc_bias_mps2=250 * _MG,
        acc_scale=0.2,
        acc_misalignment_rad=0.05,
        gyro_bias_rps=20 * _DPS,
        gyro_scale=0.06,
        gyro_misalignment_rad=0.05,
    ),
}


def sensor_limits(spec: str | SensorLimits | None) -> SensorLimits:
    """A preset by name (``mpu9150``, ``adxl345``), a JSON file of the fields, or as given.

    Raises:
        FormatError: an unknown name, or a file that is not a JSON object of
            the :class:`SensorLimits` fields (positive numbers).
    """
    if spec is None:
        return SENSOR_LIMITS["mpu9150"]
    if isinstance(spec, SensorLimits):
        return spec
    if spec in SENSOR_LIMITS:
        return SENSOR_LIMITS[spec]
    path = Path(spec)
    if not path.suffix == ".json":
        raise FormatError(
            f"unknown sensor {spec!r} (presets: {', '.join(SENSOR_LIMITS)}, or a .json file)",
            where="--sensor",
        )
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(f"cannot read sensor limits ({exc})", where=str(path)) from None
    fields = [f.name for f in dataclasses.fields(SensorLimits)]
    if not isinstance(record, dict):
        raise FormatError("expected a JSON object of sensor limits", where=str(path))
    base = SENSOR_LIMITS["mpu9150"].to_dict() | {"name": path.stem, "source": str(path)}
    unknown = sorted(set(record) - set(fields))
    if unknown:
        raise FormatError(
            f"unknown field {unknown[0]!r} (fields: {', '.join(fields)})", where=str(path)
        )
    merged = base | record
    for f in fields[2:]:
        v = merged[f]
        if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise FormatError(f"{f} must be a positive number, got {v!r}", where=str(path))
    return SensorLimits(**merged)
