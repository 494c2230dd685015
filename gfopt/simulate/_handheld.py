"""The ``handheld`` scenario: a board with gyros, calibrated by hand, recorded as a real board is.

What it imitates: a board of IMUs (each an accelerometer triad and a gyro
triad, such as the MIMU4444) switched on, put down in about 20 static poses of
unknown orientation, moved by hand between them, then turned fast by hand so
that the gyros clip, with no rate table and no reference.  The result is a
:class:`gfopt.recording.Recording` (what a reader of the board's log gives)
and the truth behind it (:class:`HandheldTruth`).

Random draws, each from its own generator so that changing one option leaves
the others' draws as they were:

* the **unit** (``unit_seed``, default `seed`): per element a turn-on bias, a
  sensitivity vector (scale factor and misalignment), per IMU a position error;
  the local gravity when not given (the unit's lab);
* the **motion** (`seed`): pose orientations, hold and move times, the hand's
  translation, the dynamic phase;
* the **drift** (`seed`): per element a linear drift rate and a random walk;
* the **noise** (`seed`): white noise per sample;
* the **turn-on** (`seed`): each recording's offset of every bias from the unit's.

The reading of element ``i`` at sample ``k`` before noise, clipping and
quantisation is (board axes, SI)::

    accelerometer:  s_i . (p + wdot x r_i + w x (w x r_i)) + b_i(t_k)
    gyro:           s_i . w + b_i(t_k)

with ``s_i`` the element's true sensitivity vector (gain times true sensing
direction), ``r_i`` its true position, ``b_i(t) = b0_i + drift * (d_i t +
walk_i(t))`` and ``walk_i`` a random walk on knots ``drift_knot_s`` apart,
linearly interpolated (so the bias at any time is known exactly from the
knots).  Then white noise, saturation at the rails ``+/- (2^15 - 1) LSB``
(symmetric) and rounding to the LSB.  A sample whose value would round to a
rail or beyond is at the rail and flagged ``clipped``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from gfopt._atomic import write_text_atomic
from gfopt.errors import GfoptError
from gfopt.layout import Layout
from gfopt.simulate import _HOMES
from gfopt.simulate._options import check_nonnegative, check_positive
from gfopt.units import G0, deg_to_rad, mg_to_mps2, mm_to_m, mrad_to_rad

__all__ = [*_HOMES[__name__], "Unit"]

#: The drift level of a default run: 1 = the :class:`DriftSpec` stds as given.
DRIFT_LEVEL = 1.0


# -- the sensor models of a board with gyros ----------------------------------------------
@dataclasses.dataclass(frozen=True)
class GyroModel:
    """A single-axis gyro's output stage (defaults: the MIMU4444's chips at +/-2000 deg/s).

    Args:
        lsb: rad/s per count (16.4 LSB per deg/s).
        count_bits: two's-complement width; the rails are ``+/-(2^(bits-1) - 1)``.
        noise_density: rad/s/sqrt(Hz) (0.036 deg/s/sqrt(Hz): 0.20 deg/s rms at
            62.5 Hz, what the MIMU4444's gyros show at rest in its recordings).
        bandwidth_hz: noise bandwidth; ``None``: half the sampling rate.
        noise, saturate, quantise: switch each stage.
    """

    lsb: float = math.radians(1.0 / 16.4)
    count_bits: int = 16
    noise_density: float = math.radians(0.036)
    bandwidth_hz: float | None = None
    noise: bool = True
    saturate: bool = True
    quantise: bool = True

    @property
    def full_scale(self) -> float:
        """The clip level (rad/s): ``(2^(bits-1) - 1) * lsb``, 1998 deg/s by default."""
        return (2 ** (self.count_bits - 1) - 1) * self.lsb

    def noise_std(self, rate_hz: float) -> float:
        """White-noise std per sample (rad/s), 0 when off."""
        if not self.noise:
            return 0.0
        bw = rate_hz / 2.0 if self.bandwidth_hz is None else self.bandwidth_hz
        return self.noise_density * math.sqrt(bw)


@dataclasses.dataclass(frozen=True)
class AccelerometerModel:
    """A single-axis accelerometer's output stage (defaults: the MIMU4444's, +/-16 g).

    Args:
        lsb: m/s^2 per count (2048 LSB per g, g = 9.80665).
        count_bits: two's-complement width; the rails are ``+/-(2^(bits-1) - 1)``.
        noise_density: m/s^2/sqrt(Hz) (790 ug/sqrt(Hz): 4.4 mg rms at 62.5 Hz,
            what the MIMU4444's accelerometers show at rest in its recordings).
        bandwidth_hz: noise bandwidth; ``None``: half the sampling rate.
        noise, saturate, quantise: switch each stage.
    """

    lsb: float = G0 / 2048.0
    count_bits: int = 16
    noise_density: float = 790e-6 * G0
    bandwidth_hz: float | None = None
    noise: bool = True
    saturate: bool = True
    quantise: bool = True

    full_scale = GyroModel.full_scale
    noise_std = GyroModel.noise_std


def accelerometer_model_mimu4444(**changes) -> AccelerometerModel:
    """The MIMU4444's accelerometers: +/-16 g, 2048 LSB/g, 16-bit, 790 ug/sqrt(Hz)."""
    return AccelerometerModel(**changes)


# -- the unit --------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class UnitSpec:
    """Distributions of a unit's constant errors (normal, zero mean, these stds; SI).

    The defaults are the size of the MIMU4444's: turn-on accelerometer biases
    of 25 mg std (the largest of 24 is typically 50-65 mg), scale errors of
    0.4 % std (largest about 1 %), gyro scale errors of 2 % std (a few %).

    Attributes:
        accel_bias_std: m/s^2.  accel_scale_std: fraction.
        accel_misalignment_std: rad, each sensing axis's tilt per perpendicular direction.
        position_std: m, each IMU's position error per axis (its accelerometers share it).
        gyro_bias_std: rad/s.  gyro_scale_std: fraction.  gyro_misalignment_std: rad.
        gravity_range: local gravity drawn uniform in this interval (m/s^2) when not given.
    """

    accel_bias_std: float = mg_to_mps2(25.0)
    accel_scale_std: float = 0.004
    accel_misalignment_std: float = mrad_to_rad(3.0)
    position_std: float = mm_to_m(0.2)
    gyro_bias_std: float = deg_to_rad(1.0)
    gyro_scale_std: float = 0.02
    gyro_misalignment_std: float = mrad_to_rad(5.0)
    gravity_range: tuple[float, float] = (9.780, 9.832)


@dataclasses.dataclass(frozen=True)
class Unit:
    """One unit as built (board axes, SI): what :func:`draw_unit` returns.

    Attributes:
        bias0: ``(N,)`` turn-on bias of each element (m/s^2 or rad/s).
        sensitivity: ``(N, 3)`` true sensitivity vector ``s_i`` (gain times
            true unit direction) of each element.
        positions: ``(N, 3)`` true positions (m); a gyro's is its IMU's.
        gravity: local gravity magnitude (m/s^2).
    """

    bias0: np.ndarray
    sensitivity: np.ndarray
    positions: np.ndarray
    gravity: float

    @property
    def gain(self) -> np.ndarray:
        """``(N,)`` ``|s_i|`` (1 + scale error)."""
        return np.linalg.norm(self.sensitivity, axis=1)

    @property
    def directions(self) -> np.ndarray:
        """``(N, 3)`` true unit sensing directions."""
        return self.sensitivity / self.gain[:, None]


def _kinds(layout: Layout) -> tuple[str, ...]:
    return tuple(getattr(layout, "kinds", ()) or ("accelerometer",) * layout.n_sensors)


def _tilted(directions: np.ndarray, tilt: np.ndarray) -> np.ndarray:
    """Each unit direction tilted by ``tilt[:, 0]``, ``tilt[:, 1]`` rad towards two normals."""
    helper = np.where(np.abs(directions[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    u = np.cross(directions, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(directions, u)
    out = directions + tilt[:, :1] * u + tilt[:, 1:] * v
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def draw_unit(
    layout: Layout, unit_seed: int, spec: UnitSpec | None = None, gravity: float | None = None
) -> Unit:
    """The unit of `unit_seed`: its constant errors drawn from `spec` (see :class:`UnitSpec`).

    Draw order (one ``numpy.random.default_rng([unit_seed, 0])``): for every
    element, bias, scale, two tilt angles (normals, scaled by the kind's std);
    for every IMU (chip; a chipless element alone) a position shift; gravity
    (uniform in ``spec.gravity_range``, drawn even when `gravity` is given).
    """
    spec = UnitSpec() if spec is None else spec
    rng = np.random.default_rng([int(unit_seed), 0])
    n = layout.n_sensors
    gyro = np.array([k == "gyro" for k in _kinds(layout)])
    z = rng.standard_normal((n, 4))
    bias = z[:, 0] * np.where(gyro, spec.gyro_bias_std, spec.accel_bias_std)
    scale = z[:, 1] * np.where(gyro, spec.gyro_scale_std, spec.accel_scale_std)
    tilt = (
        z[:, 2:] * np.where(gyro, spec.gyro_misalignment_std, spec.accel_misalignment_std)[:, None]
    )
    directions = _tilted(np.array(layout.directions, dtype=np.float64), tilt)
    groups = [list(layout.chip_members(c)) for c in layout.chip_ids]
    groups += [[i] for i, c in enumerate(layout.chips) if c is None]
    shift = rng.standard_normal((len(groups), 3)) * spec.position_std
    positions = np.array(layout.positions, dtype=np.float64)
    for g, members in enumerate(groups):
        positions[members] += shift[g]
    drawn = float(rng.uniform(*spec.gravity_range))
    g = drawn if gravity is None else check_positive(gravity, "gravity")
    return Unit(
        bias0=bias, sensitivity=directions * (1.0 + scale)[:, None], positions=positions, gravity=g
    )


# -- drift ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class DriftSpec:
    """Bias drift during a recording at level 1 (normal, zero mean; SI).

    ``b_i(t) = b0_i + level * (d_i t + walk_i(t))``: ``d_i`` a linear drift
    rate (std `*_rate_std`, per second) and ``walk_i`` a random walk of
    `*_walk_std` per sqrt(s) on knots `knot_s` apart, linearly interpolated.
    At level 1 over 600 s: accelerometers 1 mg linear and 0.3 mg walk (std),
    gyros 0.1 deg/s linear and 0.05 deg/s walk: the warm-up of MEMS parts
    after turn-on, small beside their turn-on biases.

    Besides, each recording turns the unit on afresh: ``b0_i`` is the unit's
    bias (:func:`draw_unit`) plus a turn-on offset of std `*_turn_on_std`
    (not scaled by the level; 0 makes every recording of a unit start
    alike).  The gyros' 0.07 deg/s is what the MIMU4444's recordings show
    (first-pose gyro biases of exp_2..4 differ from exp_1's by 0.06-0.09 deg/s
    rms); the accelerometers' 1 mg is assumed.
    """

    accel_rate_std: float = mg_to_mps2(1.0) / 600.0
    accel_walk_std: float = mg_to_mps2(0.3) / math.sqrt(600.0)
    gyro_rate_std: float = deg_to_rad(0.1) / 600.0
    gyro_walk_std: float = deg_to_rad(0.05) / math.sqrt(600.0)
    knot_s: float = 1.0
    accel_turn_on_std: float = mg_to_mps2(1.0)
    gyro_turn_on_std: float = deg_to_rad(0.07)


# -- the motion -----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class HandheldMotion:
    """The hand's motion (all times in s).

    Attributes:
        poses: static poses (uniformly random orientations; the first from t = 0).
        hold_s: mean hold per pose (each drawn uniform in 0.75..1.25 times it).
        move_s: mean move between poses (the same spread); a turn with a
            cosine rate profile and a lift of up to `lift_m` and back.
        lift_m: std of the hand's displacement during a move, per axis (m).
        rate_rms_dps: per-axis RMS body rate of the dynamic phase (deg/s);
            1000 deg/s per axis reaches beyond 2000 deg/s on some axis in
            about 10 % of its samples.
        band_hz: the dynamic phase's frequencies, drawn uniform in this band.
        tones: sinusoids per axis of the dynamic rate and of the translation.
        shake_m: per-axis RMS of the hand's translation in the dynamic phase (m).
        ramp_s: quintic ramps at the start and end of the dynamic phase.
    """

    poses: int = 20
    hold_s: float = 22.0
    move_s: float = 2.5
    lift_m: float = 0.05
    rate_rms_dps: float = 1000.0
    band_hz: tuple[float, float] = (0.2, 2.0)
    tones: int = 6
    shake_m: float = 0.03
    ramp_s: float = 3.0

    def check(self) -> None:
        if (
            isinstance(self.poses, bool)
            or not isinstance(self.poses, (int, np.integer))
            or self.poses < 1
        ):
            raise GfoptError(f"must be a positive integer, got {self.poses!r}", where="poses")
        for name in ("hold_s", "move_s", "ramp_s"):
            check_positive(getattr(self, name), name)
        for name in ("lift_m", "rate_rms_dps", "shake_m"):
            check_nonnegative(getattr(self, name), name)
        lo, hi = self.band_hz
        if not (0 < lo <= hi):
            raise GfoptError(f"must be 0 < low <= high, got {self.band_hz}", where="band_hz")
        if (
            isinstance(self.tones, bool)
            or not isinstance(self.tones, (int, np.integer))
            or self.tones < 1
        ):
            raise GfoptError(f"must be a positive integer, got {self.tones!r}", where="tones")


def _smoothstep(x):
    """Quintic step 0 -> 1 on [0, 1] and its first two derivatives (value, d/dx, d2/dx2)."""
    x = np.clip(x, 0.0, 1.0)
    return (
        x**3 * (10 - 15 * x + 6 * x * x),
        30 * x * x * (1 - x) ** 2,
        60 * x * (1 - x) * (1 - 2 * x),
    )


def _envelope(tau, length, ramp):
    """(e, e', e'') of the dynamic phase's envelope: up over `ramp`, down over the last `ramp`."""
    u, du, ddu = _smoothstep(tau / ramp)
    d, dd, ddd = _smoothstep((length - tau) / ramp)
    return (
        u * d,
        du / ramp * d - u * dd / ramp,
        ddu / ramp**2 * d - 2 * du * dd / ramp**2 + u * ddd / ramp**2,
    )


def _dynamic_rate(s, params):
    """Body rate of the dynamic phase at phase time `s` (JAX; for the attitude integration)."""
    amp, omega, phase, length, ramp = params
    x = jnp.clip(s / ramp, 0.0, 1.0)
    y = jnp.clip((length - s) / ramp, 0.0, 1.0)
    e = x**3 * (10 - 15 * x + 6 * x * x) * (y**3 * (10 - 15 * y + 6 * y * y))
    return e * jnp.sum(amp * jnp.sin(omega * s + phase), axis=-1)


def _rodrigues(axis: np.ndarray, angle) -> np.ndarray:
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    a = np.asarray(angle, dtype=np.float64)[..., None, None]
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    from gfopt.rotations import quaternion_to_matrix

    q = rng.standard_normal(4)
    return np.asarray(quaternion_to_matrix(q / np.linalg.norm(q), normalise=False))


def _tones(rng, count, rms, band, shape):
    """Amplitudes, angular frequencies, phases ``shape + (count,)``: sum of sines of RMS `rms`."""
    weights = rng.uniform(0.5, 1.5, shape + (count,))
    amp = weights * rms * np.sqrt(2.0 / np.sum(weights**2, axis=-1, keepdims=True))
    omega = 2 * np.pi * rng.uniform(band[0], band[1], shape + (count,))
    phase = rng.uniform(0.0, 2 * np.pi, shape + (count,))
    return amp, omega, phase


def _motion(
    t: np.ndarray, motion: HandheldMotion, gravity: float, rng: np.random.Generator
) -> dict:
    """The truth of the motion at the times `t` (see :class:`HandheldTruth`)."""
    from gfopt.simulate._truth import _axis_angle, integrate_attitude

    T = len(t)
    w, wdot = np.zeros((T, 3)), np.zeros((T, 3))
    pos, vel, acc = np.zeros((T, 3)), np.zeros((T, 3)), np.zeros((T, 3))
    R = np.zeros((T, 3, 3))
    pose = np.full(T, -1, dtype=np.int64)
    attitudes = [_random_rotation(rng) for _ in range(motion.poses)]
    holds = motion.hold_s * rng.uniform(0.75, 1.25, motion.poses)
    moves = motion.move_s * rng.uniform(0.75, 1.25, max(motion.poses - 1, 0))
    lifts = rng.standard_normal((max(motion.poses - 1, 0), 3)) * motion.lift_m
    intervals = []
    start = float(t[0])
    for k in range(motion.poses):
        inside = (t >= start) & (t < start + holds[k])
        R[inside] = attitudes[k]
        pose[inside] = k
        intervals.append((start, start + float(holds[k])))
        start += float(holds[k])
        if k + 1 == motion.poses:
            break
        length = float(moves[k])
        inside = (t >= start) & (t < start + length)
        tau = t[inside] - start
        axis, angle = _axis_angle(attitudes[k].T @ attitudes[k + 1])
        c = 2 * np.pi / length
        theta = angle * (tau / length - np.sin(c * tau) / (2 * np.pi))
        w[inside] = (angle / length * (1 - np.cos(c * tau)))[:, None] * axis
        wdot[inside] = (angle / length * c * np.sin(c * tau))[:, None] * axis
        R[inside] = attitudes[k] @ _rodrigues(axis, theta)
        sn, cs, h = np.sin(np.pi * tau / length), np.cos(np.pi * tau / length), np.pi / length
        pos[inside] = (sn**4)[:, None] * lifts[k]
        vel[inside] = (4 * sn**3 * cs * h)[:, None] * lifts[k]
        acc[inside] = ((12 * sn**2 * cs**2 - 4 * sn**4) * h * h)[:, None] * lifts[k]
        start += length
    static_end = start
    length = float(t[-1]) - static_end
    if length < 2 * motion.ramp_s:
        raise GfoptError(
            f"the {motion.poses} poses take {static_end - t[0]:.1f} s, leaving "
            f"{max(length, 0):.1f} s for the dynamic phase (needs more than 2 x ramp_s = "
            f"{2 * motion.ramp_s:g} s): give a longer duration or fewer poses",
            where="duration",
        )
    amp, omega, phase = _tones(
        rng, motion.tones, math.radians(motion.rate_rms_dps), motion.band_hz, (3,)
    )
    tamp, tomega, tphase = _tones(rng, motion.tones, motion.shake_m, motion.band_hz, (3,))
    dyn = t >= static_end
    tau = t[dyn] - static_end
    e, de, dde = _envelope(tau, length, motion.ramp_s)
    arg = omega[None] * tau[:, None, None] + phase[None]
    s_w = np.sum(amp * np.sin(arg), -1)
    ds_w = np.sum(amp * omega * np.cos(arg), -1)
    w[dyn] = e[:, None] * s_w
    wdot[dyn] = de[:, None] * s_w + e[:, None] * ds_w
    targ = tomega[None] * tau[:, None, None]
    s_r = np.sum(tamp * np.sin(targ + tphase) - tamp * np.sin(tphase), -1)
    ds_r = np.sum(tamp * tomega * np.cos(targ + tphase), -1)
    dds_r = -np.sum(tamp * tomega**2 * np.sin(targ + tphase), -1)
    pos[dyn] = e[:, None] * s_r
    vel[dyn] = de[:, None] * s_r + e[:, None] * ds_r
    acc[dyn] = dde[:, None] * s_r + 2 * de[:, None] * ds_r + e[:, None] * dds_r
    R_last = attitudes[-1]
    times = np.concatenate([[0.0], tau]) if tau[0] > 0 else tau
    R_dyn = integrate_attitude(
        _dynamic_rate,
        times,
        R_last,
        (amp, omega, phase, np.float64(length), np.float64(motion.ramp_s)),
        substeps=16,
    )
    R[dyn] = R_dyn[len(times) - len(tau) :]
    g_n = np.array([0.0, 0.0, -gravity])
    p = np.einsum("tji,tj->ti", R, acc - g_n)
    return {
        "w": w,
        "wdot": wdot,
        "p": p,
        "attitude": R,
        "position": pos,
        "velocity": vel,
        "pose": pose,
        "pose_intervals": intervals,
        "dynamic_interval": (static_end, float(t[-1])),
    }


# -- truth and run ---------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class HandheldTruth:
    """What was true while a handheld recording was made (board axes, SI, NumPy float64).

    Attributes:
        ids, kinds: ``(N,)`` element ids and kinds, in the recording's column order.
        t: ``(T,)`` s.
        w, wdot: ``(T, 3)`` body rate (rad/s) and angular acceleration (rad/s^2), board axes.
        p: ``(T, 3)`` specific force at the board origin, board axes, gravity included.
        attitude: ``(T, 3, 3)`` board-to-navigation rotations (navigation z up).
        position, velocity: ``(T, 3)`` board origin, navigation frame.
        gravity: local gravity magnitude used (m/s^2), never silently 9.80665.
        pose: ``(T,)`` int: the static pose of each sample, ``-1`` while moving.
        pose_intervals: ``[(start, end), ...]`` s of each static pose (end excluded).
        dynamic_interval: ``(start, end)`` s of the hand-turned phase.
        bias0: ``(N,)`` each element's bias at t = 0 (turn-on bias of this recording).
        turn_on_offset: ``(N,)`` ``bias0`` minus the unit's bias (this turn-on's share).
        drift_rate: ``(N,)`` the linear drift (per s) times the drift level.
        bias_knot_t, bias_knots: ``(K,)`` s and ``(K, N)`` the bias on the knots
            (bias0 + drift); the bias at any time is the linear interpolation.
        drift_level: the drift level (0: constant biases).
        sensitivity: ``(N, 3)`` true sensitivity vectors (gain times direction).
        gain: ``(N,)`` ``|sensitivity|``; directions: ``(N, 3)`` true unit directions.
        positions: ``(N, 3)`` true positions (m).
        noise_std: ``(N,)`` white-noise std per sample.  lsb, full_scale: ``(N,)``.
        seed, unit_seed: the seeds.  spec: the distributions and options used.
    """

    ids: tuple[str, ...]
    kinds: tuple[str, ...]
    t: np.ndarray
    w: np.ndarray
    wdot: np.ndarray
    p: np.ndarray
    attitude: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    gravity: float
    pose: np.ndarray
    pose_intervals: tuple[tuple[float, float], ...]
    dynamic_interval: tuple[float, float]
    bias0: np.ndarray
    turn_on_offset: np.ndarray
    drift_rate: np.ndarray
    bias_knot_t: np.ndarray
    bias_knots: np.ndarray
    drift_level: float
    sensitivity: np.ndarray
    positions: np.ndarray
    noise_std: np.ndarray
    lsb: np.ndarray
    full_scale: np.ndarray
    seed: int
    unit_seed: int
    spec: dict

    @property
    def gain(self) -> np.ndarray:
        return np.linalg.norm(self.sensitivity, axis=1)

    @property
    def directions(self) -> np.ndarray:
        return self.sensitivity / self.gain[:, None]

    def bias(self, t=None) -> np.ndarray:
        """``(T, N)`` each element's bias at the times `t` (default: the samples)."""
        t = self.t if t is None else np.asarray(t, dtype=np.float64)
        k = self.bias_knot_t
        return np.stack([np.interp(t, k, self.bias_knots[:, i]) for i in range(len(self.ids))], -1)

    def model(self) -> np.ndarray:
        """``(T, N)`` the noise-free, unclipped, unquantised readings this truth implies."""
        return (
            _model_readings(self.kinds, self.sensitivity, self.positions, self.w, self.wdot, self.p)
            + self.bias()
        )

    def triad(self, chip: str, layout: Layout, kind: str = "accelerometer") -> dict:
        """One IMU's `kind` triad: ``{"gain": (3, 3) rows = sensitivity vectors, "bias0": (3,),
        "position": (3,)}`` in the chip's element order."""
        kinds = self.kinds
        members = [i for i in layout.chip_members(chip) if kinds[i] == kind]
        return {
            "gain": self.sensitivity[members],
            "bias0": self.bias0[members],
            "position": self.positions[members].mean(axis=0),
        }

    def to_dict(self) -> dict:
        """JSON-ready: everything above but attitude, position and velocity (lists, SI)."""

        def lists(a):
            return np.asarray(a).tolist()

        return {
            "format": "gfopt-handheld-truth",
            "version": 1,
            "units": {
                "t": "s",
                "w": "rad/s",
                "wdot": "rad/s^2",
                "p": "m/s^2",
                "bias": "m/s^2 (accelerometer), rad/s (gyro)",
                "positions": "m",
                "gravity": "m/s^2",
            },
            "frame": "board axes of the nominal layout",
            "seed": self.seed,
            "unit_seed": self.unit_seed,
            "gravity": self.gravity,
            "drift_level": self.drift_level,
            "spec": self.spec,
            "ids": list(self.ids),
            "kinds": list(self.kinds),
            "pose_intervals": [list(iv) for iv in self.pose_intervals],
            "dynamic_interval": list(self.dynamic_interval),
            "elements": {
                "bias0": lists(self.bias0),
                "turn_on_offset": lists(self.turn_on_offset),
                "drift_rate": lists(self.drift_rate),
                "gain": lists(self.gain),
                "direction": lists(self.directions),
                "sensitivity": lists(self.sensitivity),
                "position": lists(self.positions),
                "noise_std": lists(self.noise_std),
                "lsb": lists(self.lsb),
                "full_scale": lists(self.full_scale),
            },
            "bias_knots": {"t": lists(self.bias_knot_t), "bias": lists(self.bias_knots)},
            "t": lists(self.t),
            "w": lists(self.w),
            "wdot": lists(self.wdot),
            "p": lists(self.p),
            "pose": lists(self.pose),
        }


def write_truth_json(truth: HandheldTruth, path: str | Path) -> None:
    """Write :meth:`HandheldTruth.to_dict` to `path` as JSON (atomically)."""
    write_text_atomic(path, json.dumps(truth.to_dict()) + "\n")


@dataclasses.dataclass(frozen=True)
class HandheldRun:
    """A simulated handheld recording and its truth.

    Attributes:
        recording: the :class:`gfopt.recording.Recording` a reader of the
            board's log would give (no segment marks: the poses are unknown).
        truth: :class:`HandheldTruth`.
        exact: ``(T, N)`` the readings before noise, clipping and
            quantisation (``truth.model()``).
        counts: ``(T, N)`` int32 counts, or ``None`` when some kind is not quantised.
        layout: the nominal layout.
        kept: ``(R,)`` the truth's sample index of each recording row (all of
            them unless packets were dropped: ``recording.readings[j]`` is
            sample ``kept[j]`` of `truth` and `exact`).
    """

    recording: Any
    truth: HandheldTruth
    exact: np.ndarray
    counts: np.ndarray | None
    layout: Layout
    kept: np.ndarray | None = None

    def exact_calibration(self, *, drift: bool = False):
        """The unit's true turn-on state as a :class:`gfopt.calibrate.Calibration` (the oracle).

        Biases at t = 0, scale factors ``|s_i| - 1``, true directions and
        positions, the lab gravity, ``label == "exact"``.  With `drift`, the
        true linear drift rates too (the random walk cannot be given).
        """
        from gfopt.calibrate import Calibration

        truth = self.truth
        return Calibration(
            layout_hash=self.layout.content_hash(),
            layout_name=self.layout.name,
            ids=tuple(truth.ids),
            bias=truth.bias0.copy(),
            scale_factor=truth.gain - 1.0,
            directions=truth.directions,
            positions=truth.positions.copy(),
            label="exact",
            kinds=tuple(truth.kinds),
            bias_drift=truth.drift_rate.copy() if drift else np.zeros(len(truth.ids)),
            t_ref=float(truth.t[0]),
            gravity=truth.gravity,
        )


def _model_readings(kinds, sensitivity, positions, w, wdot, p) -> np.ndarray:
    """``(T, N)``: ``s.(p + wdot x r + w x (w x r))`` for accelerometers, ``s.w`` for gyros."""
    s, r = np.asarray(sensitivity), np.asarray(positions)
    accel = s.T.copy()
    centripetal = (w @ r.T) * (w @ s.T) - np.sum(w * w, axis=1)[:, None] * np.sum(r * s, axis=1)
    out = p @ accel + wdot @ np.cross(r, s).T + centripetal
    gyro = np.array([k == "gyro" for k in kinds])
    out[:, gyro] = w @ s[gyro].T
    return out


def _finish(values: np.ndarray, lsb, rails, saturate, quantise):
    """(readings, clipped, counts or None) of noisy values ``(T, N)``; rails ``+/-rails * lsb``."""
    full = rails * lsb
    if quantise:
        raw = np.rint(values / lsb)
        clipped = (np.abs(raw) >= rails) & saturate
        counts = np.where(saturate, np.clip(raw, -rails, rails), raw)
        return counts * lsb, clipped, counts.astype(np.int64)
    clipped = (np.abs(values) >= full) & saturate
    return np.where(saturate, np.clip(values, -full, full), values), clipped, None


def simulate_handheld(
    layout: Layout,
    *,
    seed: int = 0,
    unit_seed: int | None = None,
    duration: float = 600.0,
    rate_hz: float = 62.5,
    drift: float = DRIFT_LEVEL,
    gravity: float | None = None,
    motion: HandheldMotion | None = None,
    unit_spec: UnitSpec | None = None,
    drift_spec: DriftSpec | None = None,
    accelerometer: AccelerometerModel | None = None,
    gyro: GyroModel | None = None,
    drop_fraction: float = 0.0,
) -> HandheldRun:
    """A handheld recording of `layout` (in metres; gyros optional) and the truth behind it.

    Args:
        layout: the nominal layout, ``length_unit == "m"`` (e.g. ``mimu4444-corners``).
        seed: the recording (motion, drift, noise).  unit_seed: the unit's
            constant errors and lab gravity (default `seed`).
        duration, rate_hz: the samples are ``k / rate_hz``, both ends included.
        drift: bias drift level (multiplies :class:`DriftSpec`); 0: constant biases.
        gravity: local gravity (m/s^2); default drawn (:class:`UnitSpec`).
        motion, unit_spec, drift_spec: see those classes (defaults as documented there).
        accelerometer, gyro: output stages (default the MIMU4444's: +/-16 g at
            2048 LSB/g, +/-2000 deg/s at 16.4 LSB/(deg/s), 16-bit).
        drop_fraction: probability that the board fails to deliver a sample
            (first and last always arrive; drawn from ``[seed, 5]``): the
            recording lacks those rows and counts them in ``dropped`` at the
            next row that arrived, as a reader of a real log does (`kept`).

    Returns:
        :class:`HandheldRun`.  ``run.recording`` differs from any model fitted
        to it in stated ways: the biases drift, the gyros clip (flagged), every
        reading is rounded to its LSB, the board translates during moves and
        the dynamic phase, the noise is white at the stated density.

    Raises:
        GfoptError: a layout not in metres, bad seeds, a non-positive
            duration, rate or gravity, a negative drift, a duration too short
            for the poses.
    """
    from gfopt.recording import Recording
    from gfopt.simulate._estimate import _check_layout_in_metres
    from gfopt.simulate._run import _check_seeds, sample_times

    _check_layout_in_metres(layout)
    _check_seeds(seed, unit_seed)
    unit_seed = seed if unit_seed is None else int(unit_seed)
    drift = check_nonnegative(drift, "drift")
    drop_fraction = check_nonnegative(drop_fraction, "drop_fraction")
    if drop_fraction >= 1:
        raise GfoptError(f"must be below 1, got {drop_fraction}", where="drop_fraction")
    motion = HandheldMotion() if motion is None else motion
    motion.check()
    unit_spec = UnitSpec() if unit_spec is None else unit_spec
    drift_spec = DriftSpec() if drift_spec is None else drift_spec
    check_positive(drift_spec.knot_s, "knot_s")
    acc_model = AccelerometerModel() if accelerometer is None else accelerometer
    gyro_model = GyroModel() if gyro is None else gyro
    t = sample_times(duration, rate_hz)
    kinds = _kinds(layout)
    is_gyro = np.array([k == "gyro" for k in kinds])
    n = layout.n_sensors

    unit = draw_unit(layout, unit_seed, unit_spec, gravity)
    truth_motion = _motion(t, motion, unit.gravity, np.random.default_rng([int(seed), 1]))

    drift_rng = np.random.default_rng([int(seed), 2])
    rate_std = np.where(is_gyro, drift_spec.gyro_rate_std, drift_spec.accel_rate_std)
    walk_std = np.where(is_gyro, drift_spec.gyro_walk_std, drift_spec.accel_walk_std)
    drift_rate = drift_rng.standard_normal(n) * rate_std * drift
    knot_t = (
        np.arange(math.ceil((t[-1] - t[0]) / drift_spec.knot_s + 1e-9) + 1) * drift_spec.knot_s
        + t[0]
    )
    steps = (
        drift_rng.standard_normal((len(knot_t) - 1, n)) * walk_std * math.sqrt(drift_spec.knot_s)
    )
    walk = np.concatenate([np.zeros((1, n)), np.cumsum(steps, axis=0)]) * drift
    turn_on_std = np.where(is_gyro, drift_spec.gyro_turn_on_std, drift_spec.accel_turn_on_std)
    turn_on = np.random.default_rng([int(seed), 4]).standard_normal(n) * turn_on_std
    bias0 = unit.bias0 + turn_on
    knots = bias0 + drift_rate * (knot_t - t[0])[:, None] + walk

    lsb = np.where(is_gyro, gyro_model.lsb, acc_model.lsb)
    rails = np.where(
        is_gyro, 2 ** (gyro_model.count_bits - 1) - 1, 2 ** (acc_model.count_bits - 1) - 1
    )
    noise_std = np.where(is_gyro, gyro_model.noise_std(rate_hz), acc_model.noise_std(rate_hz))
    saturate = np.where(is_gyro, gyro_model.saturate, acc_model.saturate)
    full_scale = np.where(saturate, rails * lsb, np.inf)

    truth = HandheldTruth(
        ids=tuple(layout.ids),
        kinds=kinds,
        t=t,
        w=truth_motion["w"],
        wdot=truth_motion["wdot"],
        p=truth_motion["p"],
        attitude=truth_motion["attitude"],
        position=truth_motion["position"],
        velocity=truth_motion["velocity"],
        gravity=unit.gravity,
        pose=truth_motion["pose"],
        pose_intervals=tuple(truth_motion["pose_intervals"]),
        dynamic_interval=truth_motion["dynamic_interval"],
        bias0=bias0,
        turn_on_offset=turn_on,
        drift_rate=drift_rate,
        bias_knot_t=knot_t,
        bias_knots=knots,
        drift_level=drift,
        sensitivity=unit.sensitivity,
        positions=unit.positions,
        noise_std=noise_std,
        lsb=lsb,
        full_scale=full_scale,
        seed=int(seed),
        unit_seed=unit_seed,
        spec={
            "unit": dataclasses.asdict(unit_spec),
            "drift": dataclasses.asdict(drift_spec),
            "motion": dataclasses.asdict(motion),
            "accelerometer": dataclasses.asdict(acc_model),
            "gyro": dataclasses.asdict(gyro_model),
            "duration": float(duration),
            "rate_hz": float(rate_hz),
            "gravity_given": gravity is not None,
        },
    )
    exact = truth.model()
    noise_rng = np.random.default_rng([int(seed), 3])
    values = exact + noise_rng.standard_normal(exact.shape) * noise_std
    quantise = np.where(is_gyro, gyro_model.quantise, acc_model.quantise)
    readings, clipped, counts = np.empty_like(values), np.zeros(values.shape, bool), None
    if np.all(quantise) or not np.any(quantise):
        readings, clipped, counts = _finish(values, lsb, rails, saturate, bool(quantise.all()))
    else:
        for mask in (quantise, ~quantise):
            r, c, _ = _finish(
                values[:, mask], lsb[mask], rails[mask], saturate[mask], bool(quantise[mask][0])
            )
            readings[:, mask], clipped[:, mask] = r, c
    arrived = np.ones(len(t), dtype=bool)
    if drop_fraction > 0:
        arrived[1:-1] = np.random.default_rng([int(seed), 5]).random(len(t) - 2) >= drop_fraction
    kept = np.flatnonzero(arrived)
    dropped = np.diff(np.concatenate([[-1], kept])) - 1
    recording = Recording(
        t=t[kept],
        ids=tuple(layout.ids),
        kinds=kinds,
        readings=readings[kept],
        clipped=clipped[kept],
        dropped=dropped,
        full_scale=full_scale,
        source="simulation",
        format="simulation",
        meta={
            "scenario": "handheld",
            "layout": layout.name,
            "seed": int(seed),
            "unit_seed": unit_seed,
            "drift": drift,
            "gravity": unit.gravity,
            "rate_hz": float(rate_hz),
            "dropped_samples": int(dropped.sum()),
        },
    )
    return HandheldRun(
        recording=recording, truth=truth, exact=exact, counts=counts, layout=layout, kept=kept
    )


def handheld_summary(run: HandheldRun) -> dict:
    """What a handheld run holds, JSON-ready (SI unless the key says otherwise)."""
    truth, rec = run.truth, run.recording
    gyro = np.array([k == "gyro" for k in truth.kinds])
    drift = truth.bias_knots - truth.bias0
    span = np.max(np.abs(drift), axis=0) if len(drift) else np.zeros(len(truth.ids))
    return {
        "scenario": "handheld",
        "layout": run.layout.name,
        "seed": truth.seed,
        "unit_seed": truth.unit_seed,
        "duration_s": float(truth.t[-1] - truth.t[0]),
        "rate_hz": float(truth.spec["rate_hz"]),
        "samples": len(rec.t),
        "dropped_samples": int(rec.dropped.sum()),
        "elements": len(truth.ids),
        "gyros": int(gyro.sum()),
        "poses": len(truth.pose_intervals),
        "pose_intervals_s": [list(iv) for iv in truth.pose_intervals],
        "dynamic_start_s": float(truth.dynamic_interval[0]),
        "max_rate_dps": float(np.degrees(np.max(np.linalg.norm(truth.w, axis=1)))),
        "clipped_samples": int(rec.clipped.any(axis=1).sum()),
        "clipped_gyro_samples": int(rec.clipped[:, gyro].any(axis=1).sum()) if gyro.any() else 0,
        "clipped_per_element": {i: int(c) for i, c in zip(truth.ids, rec.clipped.sum(axis=0)) if c},
        "gravity": truth.gravity,
        "drift_level": truth.drift_level,
        "max_accel_drift_mg": float(np.max(span[~gyro]) / G0 * 1e3) if (~gyro).any() else 0.0,
        "max_gyro_drift_dps": float(np.degrees(np.max(span[gyro]))) if gyro.any() else 0.0,
    }
