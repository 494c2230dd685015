"""Sensor models: the exact specific force at each element, then the ADXL345's errors.

The exact reading of element ``i`` is the paper's eq (20) with gravity in
``p``: ``a_i = theta_i . p + (r_i x theta_i) . wdot + K_i . q(w)``.  The
ADXL345 model then applies, in this order (each term can be switched off):

1. mounting errors: each chip (or single element) is displaced by a random
   vector (std `mount_position_std_m` per axis) and rotated by a random small
   rotation (std `mount_angle_std_rad` per axis); the readings come from this
   *true* layout while estimators use the nominal one;
2. axis misalignment: each sensing direction tilts by a random small angle
   (std `misalignment_std_rad` in each of the two perpendicular directions);
3. output data rate: the chip samples at `odr_hz`; the host, sampling at its
   own rate, reads the latest output (sample and hold);
4. scale factor ``(1 + s_i)`` and constant bias ``b_i``;
5. white noise of density 290, 290, 430 ug/sqrt(Hz) on chip axes x, y, z
   (x for single-axis elements), times sqrt(bandwidth) with bandwidth
   ``odr_hz / 2``; one draw per output sample;
6. saturation at +/-16 g and full-resolution quantisation at 3.9 mg/LSB
   (13-bit two's complement counts, -4096..4095).

All random terms come from one NumPy generator seeded with `seed`, drawn in a
fixed order, so the same seed gives the same readings.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from gfopt.errors import GfoptError
from gfopt.layout import Layout
from gfopt.simulate import _HOMES
from gfopt.simulate._options import check_nonnegative, check_positive
from gfopt.units import g_to_mps2, mg_to_mps2, mm_to_m, mrad_to_rad, ppm_to_fraction, ug_to_mps2

__all__ = [*_HOMES[__name__], "SENSOR_NAMES"]

#: ADXL345 full-resolution scale: 3.9 mg per LSB, in m/s^2.
ADXL345_LSB = mg_to_mps2(3.9)
#: The accelerometer models :meth:`SensorModel.named` knows.
SENSOR_NAMES = ("adxl345", "mimu4444")


def chip_axis_index(layout: Layout) -> np.ndarray:
    """For each element, its axis number within its chip (0 = x, 1 = y, 2 = z; 0 alone)."""
    index = np.zeros(layout.n_sensors, dtype=np.int64)
    for chip in layout.chip_ids:
        for j, i in enumerate(layout.chip_members(chip)):
            index[i] = j
    return index


def _small_rotation(angles: np.ndarray) -> np.ndarray:
    """Rotation matrices exp([angles x]) for ``(M, 3)`` rotation vectors."""
    theta = np.linalg.norm(angles, axis=-1)[..., None, None]
    k = np.zeros(angles.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2] = -angles[..., 2], angles[..., 1]
    k[..., 1, 0], k[..., 1, 2] = angles[..., 2], -angles[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -angles[..., 1], angles[..., 0]
    safe = np.where(theta > 0, theta, 1.0)
    a = np.where(theta > 0, np.sin(safe) / safe, 1.0)
    b = np.where(theta > 0, (1 - np.cos(safe)) / safe**2, 0.5)
    return np.eye(3) + a * k + b * (k @ k)


@dataclasses.dataclass(frozen=True)
class SensorModel:
    """A seeded accelerometer error model; every term can be set or switched off.

    Args:
        quantise: round to `lsb` and report integer counts.
        lsb: m/s^2 per count (ADXL345 full resolution: 3.9 mg).
        saturate: clip at +/- `range_g`.
        range_g: full-scale range in g.
        count_bits: width of the two's-complement output (13 at +/-16 g).
        noise: add white noise.
        noise_density_ug: (x, y, z) chip-axis noise density, ug/sqrt(Hz).
        odr_hz: the chip's output data rate; ``None`` = the host's sampling
            rate (no sample and hold).  The noise bandwidth is ``odr_hz / 2``.
        bias: explicit constant bias per element (m/s^2), or ``None``.
        bias_std: std of a random constant bias per element (m/s^2).
        scale_factor: explicit scale-factor error per element (fraction), or ``None``.
        scale_factor_std: std of a random scale-factor error (fraction).
        misalignment_std_rad: std of each sensing axis's tilt (rad, per
            perpendicular direction).
        mount_position_std_m: std of each chip's position error (m, per axis).
        mount_angle_std_rad: std of each chip's orientation error (rad, per axis).
    """

    quantise: bool = True
    lsb: float = ADXL345_LSB
    saturate: bool = True
    range_g: float = 16.0
    count_bits: int = 13
    noise: bool = True
    noise_density_ug: tuple[float, float, float] = (290.0, 290.0, 430.0)
    odr_hz: float | None = 100.0
    bias: tuple[float, ...] | None = None
    bias_std: float = 0.0
    scale_factor: tuple[float, ...] | None = None
    scale_factor_std: float = 0.0
    misalignment_std_rad: float = 0.0
    mount_position_std_m: float = 0.0
    mount_angle_std_rad: float = 0.0

    @classmethod
    def adxl345(cls, **changes) -> SensorModel:
        """The ADXL345 at full resolution, +/-16 g, 100 Hz, datasheet noise.

        Bias, scale factor, misalignment and mounting errors are zero unless
        given (they depend on calibration and machining, not on the chip).
        """
        return cls(**changes)

    @classmethod
    def mimu4444(cls, **changes) -> SensorModel:
        """The MIMU4444's accelerometers: +/-16 g at 2048 LSB/g (16-bit), 790 ug/sqrt(Hz), no hold.

        As :meth:`adxl345`, the unit's errors are zero unless given.  (The
        handheld scenario has its own output stages with gyros:
        :class:`gfopt.simulate.AccelerometerModel`, :class:`gfopt.simulate.GyroModel`.)
        """
        base = {
            "lsb": g_to_mps2(1.0) / 2048.0,
            "range_g": 16.0,
            "count_bits": 16,
            "noise_density_ug": (790.0, 790.0, 790.0),
            "odr_hz": None,
        }
        return cls(**(base | changes))

    @classmethod
    def named(cls, name: str, **changes) -> SensorModel:
        """The model called `name` (one of :data:`SENSOR_NAMES`) with `changes`."""
        if name not in SENSOR_NAMES:
            raise GfoptError(
                f"unknown sensor {name!r} (known: {', '.join(SENSOR_NAMES)})", where="sensor"
            )
        return getattr(cls, name)(**changes)

    @classmethod
    def from_options(
        cls,
        *,
        ideal: bool = False,
        noise: bool = True,
        quantise: bool = True,
        odr: float = 100.0,
        bias_mg: float = 0.0,
        scale_ppm: float = 0.0,
        misalign_mrad: float = 0.0,
        mount_mm: float = 0.0,
        mount_mrad: float = 0.0,
        sensor: str = "adxl345",
    ) -> SensorModel:
        """The model from options in datasheet units, checked (what ``gfopt simulate`` takes).

        Args:
            ideal: no error of any kind (:meth:`ideal`); the others are still checked.
            noise: white noise.  quantise: 3.9 mg/LSB counts and +/-16 g saturation.
            odr: the chip's output data rate, Hz (> 0).
            bias_mg, scale_ppm, misalign_mrad: std of each element's random bias
                (mg), scale-factor error (ppm) and axis misalignment (mrad).
            mount_mm, mount_mrad: std of each chip's position (mm) and
                orientation (mrad) error.
            sensor: the chip (:data:`SENSOR_NAMES`): ``adxl345`` (default) or
                ``mimu4444`` (its `odr` is ignored: that chip is read at the host's rate).

        Raises:
            GfoptError: a non-positive `odr` or a negative or non-finite std,
                naming the keyword.
        """
        odr = check_positive(odr, "odr")
        if sensor not in SENSOR_NAMES:
            raise GfoptError(
                f"unknown sensor {sensor!r} (known: {', '.join(SENSOR_NAMES)})", where="sensor"
            )
        stds = {
            name: check_nonnegative(value, name)
            for name, value in (
                ("bias_mg", bias_mg),
                ("scale_ppm", scale_ppm),
                ("misalign_mrad", misalign_mrad),
                ("mount_mm", mount_mm),
                ("mount_mrad", mount_mrad),
            )
        }
        if ideal:
            return cls.ideal()
        return cls.named(
            sensor,
            noise=noise,
            quantise=quantise,
            saturate=quantise,
            odr_hz=odr if sensor == "adxl345" else None,
            bias_std=mg_to_mps2(stds["bias_mg"]),
            scale_factor_std=ppm_to_fraction(stds["scale_ppm"]),
            misalignment_std_rad=mrad_to_rad(stds["misalign_mrad"]),
            mount_position_std_m=mm_to_m(stds["mount_mm"]),
            mount_angle_std_rad=mrad_to_rad(stds["mount_mrad"]),
        )

    @classmethod
    def ideal(cls) -> SensorModel:
        """No error of any kind: the readings are the exact specific force."""
        return cls(quantise=False, saturate=False, noise=False, odr_hz=None)

    @property
    def is_ideal(self) -> bool:
        """True when the model changes nothing."""
        return self == SensorModel.ideal()

    def replace(self, **changes) -> SensorModel:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def noise_std(self, layout: Layout, rate_hz: float) -> np.ndarray:
        """Per-element white-noise std (m/s^2) at the model's bandwidth (0 when off)."""
        if not self.noise:
            return np.zeros(layout.n_sensors)
        odr = rate_hz if self.odr_hz is None else self.odr_hz
        density = ug_to_mps2(np.asarray(self.noise_density_ug)[chip_axis_index(layout)])
        return density * math.sqrt(odr / 2.0)

    # -- the true geometry ------------------------------------------------------
    def true_geometry(
        self, layout: Layout, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Positions and directions of the elements as built (mounting and misalignment)."""
        positions = np.array(layout.positions, dtype=np.float64)
        directions = np.array(layout.directions, dtype=np.float64)
        groups = [list(layout.chip_members(c)) for c in layout.chip_ids]
        groups += [[i] for i, c in enumerate(layout.chips) if c is None]
        shift = rng.normal(0.0, 1.0, (len(groups), 3)) * self.mount_position_std_m
        turn = _small_rotation(rng.normal(0.0, 1.0, (len(groups), 3)) * self.mount_angle_std_rad)
        for g, members in enumerate(groups):
            positions[members] += shift[g]
            directions[members] = directions[members] @ turn[g].T
        tilt = rng.normal(0.0, 1.0, (layout.n_sensors, 2)) * self.misalignment_std_rad
        if self.misalignment_std_rad > 0:
            # Two unit vectors perpendicular to each direction.
            helper = np.where(np.abs(directions[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
            u = np.cross(directions, helper)
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            v = np.cross(directions, u)
            directions = directions + tilt[:, :1] * u + tilt[:, 1:] * v
            directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        return positions, directions

    def errors(self, layout: Layout, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(bias, scale factor) per element, explicit values plus random draws."""
        n = layout.n_sensors
        bias = rng.normal(0.0, 1.0, n) * self.bias_std
        if self.bias is not None:
            bias = bias + np.broadcast_to(np.asarray(self.bias, dtype=np.float64), (n,))
        scale = rng.normal(0.0, 1.0, n) * self.scale_factor_std
        if self.scale_factor is not None:
            scale = scale + np.broadcast_to(np.asarray(self.scale_factor, dtype=np.float64), (n,))
        return bias, scale

    def hold_times(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(times at which the chip produced each host sample, output-sample index)."""
        if self.odr_hz is None:
            return t, np.arange(len(t))
        tick = np.floor((t - t[0]) * self.odr_hz + 1e-9).astype(np.int64)
        return t[0] + tick / self.odr_hz, tick

    def finish(
        self, exact: np.ndarray, bias, scale, noise_std, tick, rng
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Scale, bias, noise, saturation and quantisation of exact readings ``(T, N)``."""
        a = exact * (1.0 + scale) + bias
        if self.noise:
            n_ticks = int(tick[-1]) + 1
            draws = rng.standard_normal((n_ticks, exact.shape[1])) * noise_std
            a = a + draws[tick]
        if self.saturate:
            limit = g_to_mps2(self.range_g)
            a = np.clip(a, -limit, limit)
        if not self.quantise:
            return a, None
        counts = np.rint(a / self.lsb)
        if self.saturate:
            full = 2 ** (self.count_bits - 1)
            counts = np.clip(counts, -full, full - 1)
        counts = counts.astype(np.int32)
        return counts * self.lsb, counts
