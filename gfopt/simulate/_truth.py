"""Rigid-body truth: angular rate, angular acceleration, attitude, position and specific force.

Frames: the navigation frame ``n`` has ``z`` up, gravity ``g_n = (0, 0, -g)``;
the body frame ``b`` is the frame of the layout.  ``attitude`` is the rotation
matrix ``R`` that maps body vectors to navigation vectors.  ``w`` and ``wdot``
are the body's angular rate and angular acceleration in the body frame, and
``p = R^T (r'' - g_n)`` is the specific force at the body origin in the body
frame (the paper's ``p``, gravity included: ``(0, 0, +g)`` at rest, level).

Each scenario is a function of the sample times that returns a
:class:`Trajectory`; time-varying rotation that has no closed form is
integrated with classical RK4 on the quaternion over several sub-steps per
sample, from the analytic angular rate.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Callable
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from gfopt._csv import parse_row, read_text
from gfopt.errors import FormatError, GfoptError
from gfopt.rotations import matrix_to_quaternion, quaternion_to_matrix
from gfopt.simulate import _HOMES
from gfopt.simulate._options import SCENARIO_NAMES, check_positive, check_scenario
from gfopt.units import G0

__all__ = [
    *_HOMES[__name__],
    "CALIBRATION_AXES",
    "calibration",
    "calibration_duration",
    "calibration_schedule",
    "calibration_up_directions",
    "from_csv",
    "rotating_table",
    "static",
    "tumble",
]

#: Standard gravity (m/s^2); also the ADXL345's "g" (:data:`gfopt.units.G0`).
GRAVITY = G0


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """Truth at the sample times (all arrays float64 NumPy, SI units).

    Attributes:
        t: ``(T,)`` seconds.
        w, wdot: ``(T, 3)`` body angular rate (rad/s) and acceleration (rad/s^2).
        p: ``(T, 3)`` specific force at the body origin, body frame (m/s^2).
        attitude: ``(T, 3, 3)`` body-to-navigation rotation matrices.
        position, velocity: ``(T, 3)`` body origin in the navigation frame (m, m/s).
        reference: extra named ``(T,)`` signals (e.g. the table's tachometer).
    """

    t: np.ndarray
    w: np.ndarray
    wdot: np.ndarray
    p: np.ndarray
    attitude: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    reference: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)


# -- small rotation helpers -----------------------------------------------------
def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z_batch(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1] = c, -s
    out[..., 1, 0], out[..., 1, 1] = s, c
    out[..., 2, 2] = 1.0
    return out


def tilt_matrix(tilt_rad: float, azimuth_rad: float = 0.0) -> np.ndarray:
    """Rotation that tilts the ``z`` axis by `tilt_rad` towards azimuth `azimuth_rad`."""
    rz = _rot_z_batch(np.asarray(azimuth_rad))
    return rz @ _rot_y(tilt_rad) @ rz.T


def _quat_rate(q, w):
    # dq/dt = 1/2 q (x) (0, w): body-frame rate.
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    wx, wy, wz = w[0], w[1], w[2]
    return 0.5 * jnp.stack(
        [
            -qx * wx - qy * wy - qz * wz,
            qw * wx + qy * wz - qz * wy,
            qw * wy - qx * wz + qz * wx,
            qw * wz + qx * wy - qy * wx,
        ]
    )


def integrate_attitude(
    w_fn: Callable, t: np.ndarray, R0: np.ndarray, params=(), substeps: int = 8
) -> np.ndarray:
    """Attitude at the times `t` from an analytic body rate ``w_fn(t, params) -> (3,)``.

    Classical RK4 on the unit quaternion with `substeps` steps per interval,
    renormalised each interval.  `w_fn` should be a module-level function
    (it is a static argument of the compiled loop, so the loop compiles once
    per function, not once per call).
    """
    qs = _integrate_quaternion(
        w_fn,
        jnp.asarray(t, dtype=jnp.float64),
        jnp.asarray(matrix_to_quaternion(R0)),
        jax.tree_util.tree_map(jnp.asarray, params),
        substeps,
    )
    return np.asarray(quaternion_to_matrix(qs, normalise=False))


@partial(jax.jit, static_argnums=(0, 4))
def _integrate_quaternion(w_fn, t, q0, params, substeps):
    def interval(q, bounds):
        t0, t1 = bounds
        h = (t1 - t0) / substeps

        def sub(i, q):
            s = t0 + i * h
            k1 = _quat_rate(q, w_fn(s, params))
            k2 = _quat_rate(q + 0.5 * h * k1, w_fn(s + 0.5 * h, params))
            k3 = _quat_rate(q + 0.5 * h * k2, w_fn(s + 0.5 * h, params))
            k4 = _quat_rate(q + h * k3, w_fn(s + h, params))
            return q + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

        q = jax.lax.fori_loop(0, substeps, sub, q)
        q = q / jnp.linalg.norm(q)
        return q, q

    _, qs = jax.lax.scan(interval, q0, (t[:-1], t[1:]))
    return jnp.concatenate([q0[None], qs], axis=0)


def _sine_rate(s, params):
    amplitude, omega, t0 = params
    return amplitude * jnp.sin(omega * (s - t0))


def _spline_rate(s, params):
    c, x = params
    i = jnp.clip(jnp.searchsorted(x, s, side="right") - 1, 0, x.shape[0] - 2)
    d = s - x[i]
    return ((c[0, i] * d + c[1, i]) * d + c[2, i]) * d + c[3, i]


def _finish(t, w, wdot, R, pos, vel, acc, reference=None) -> Trajectory:
    g_n = np.array([0.0, 0.0, -GRAVITY])
    p = np.einsum("tji,tj->ti", R, acc - g_n)  # R^T (r'' - g_n)
    return Trajectory(
        t=np.asarray(t, dtype=np.float64),
        w=np.asarray(w, dtype=np.float64),
        wdot=np.asarray(wdot, dtype=np.float64),
        p=p,
        attitude=np.asarray(R, dtype=np.float64),
        position=np.asarray(pos, dtype=np.float64),
        velocity=np.asarray(vel, dtype=np.float64),
        reference=dict(reference or {}),
    )


# -- scenarios ------------------------------------------------------------------
def static(t: np.ndarray, *, roll_deg: float = 0.0, pitch_deg: float = 0.0) -> Trajectory:
    """The block at rest, tilted by `roll_deg` about x then `pitch_deg` about y."""
    T = len(t)
    R0 = _rot_y(math.radians(pitch_deg)) @ _rot_x(math.radians(roll_deg))
    zeros = np.zeros((T, 3))
    R = np.broadcast_to(R0, (T, 3, 3)).copy()
    return _finish(t, zeros, zeros, R, zeros, zeros, zeros)


def _smooth_step(t, t0, ramp):
    """(H, dH/dt, integral of H from -inf) of a cosine step from 0 to 1 over [t0, t0+ramp]."""
    s = np.clip((t - t0) / ramp, 0.0, 1.0)
    h = 0.5 * (1 - np.cos(np.pi * s))
    dh = np.where((t > t0) & (t < t0 + ramp), 0.5 * np.pi / ramp * np.sin(np.pi * s), 0.0)
    tau = np.clip(t - t0, 0.0, ramp)
    integral = 0.5 * (tau - ramp / np.pi * np.sin(np.pi * tau / ramp)) + np.maximum(
        t - t0 - ramp, 0.0
    )
    return h, dh, integral


def table_schedule(duration: float, rate_dps: float, ramp_s: float) -> list[tuple[float, float]]:
    """The table command as (switch time, new rate in rad/s): spin up, hold, reverse, stop.

    The table rests for the first 10 % of the run, turns at ``+rate`` until
    45 %, reverses to ``-rate`` until 80 % and then stops.
    """
    rate = math.radians(rate_dps)
    return [(0.10 * duration, rate), (0.45 * duration, -rate), (0.80 * duration, 0.0)]


def rotating_table(
    t: np.ndarray,
    *,
    rate_dps: float = 60.0,
    ramp_s: float = 1.0,
    tilt_deg: float = 1.0,
    tilt_azimuth_deg: float = 0.0,
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    tach_noise_dps: float = 0.0,
    seed: int = 0,
) -> Trajectory:
    """The paper's laboratory rotating table (section 5).

    The block sits on the table with its ``z`` axis along the table's axis,
    which is tilted from the vertical by `tilt_deg` (so gravity leaks into x
    and y as the table turns).  The commanded rate steps through
    :func:`table_schedule`; the table follows each step with a cosine ramp of
    `ramp_s` seconds (continuous angular acceleration).  The body origin sits
    at `offset_m` (table frame) from the axis.  ``reference`` holds
    ``command`` and ``tachometer`` (the table rate plus optional white noise of
    `tach_noise_dps`, seeded), both in rad/s about the table axis.
    """
    t = np.asarray(t, dtype=np.float64)
    duration = float(t[-1] - t[0]) if len(t) > 1 else 1.0
    if not ramp_s > 0:
        raise GfoptError(f"must be positive, got {ramp_s}", where="ramp_s")
    rate = np.zeros_like(t)
    rdot = np.zeros_like(t)
    angle = np.zeros_like(t)
    command = np.zeros_like(t)
    previous = 0.0
    for t_switch, new in table_schedule(duration, rate_dps, ramp_s):
        h, dh, integral = _smooth_step(t, t[0] + t_switch, ramp_s)
        rate += (new - previous) * h
        rdot += (new - previous) * dh
        angle += (new - previous) * integral
        command = np.where(t >= t[0] + t_switch, new, command)
        previous = new
    R_tilt = tilt_matrix(math.radians(tilt_deg), math.radians(tilt_azimuth_deg))
    R = R_tilt @ _rot_z_batch(angle)
    T = len(t)
    w = np.zeros((T, 3))
    w[:, 2] = rate
    wdot = np.zeros((T, 3))
    wdot[:, 2] = rdot
    # A point fixed on the table at o (table frame): r = R o, r' = R [w x] o, r'' = R ([wdot x] + [w x]^2) o.
    o = np.asarray(offset_m, dtype=np.float64)
    wo = np.cross(w, o)
    pos = np.einsum("tij,j->ti", R, o)
    vel = np.einsum("tij,tj->ti", R, wo)
    acc = np.einsum("tij,tj->ti", R, np.cross(wdot, o) + np.cross(w, wo))
    tach = rate.copy()
    if tach_noise_dps > 0:
        tach += np.random.default_rng(seed).normal(0.0, math.radians(tach_noise_dps), T)
    return _finish(t, w, wdot, R, pos, vel, acc, {"command": command, "tachometer": tach})


def tumble(
    t: np.ndarray,
    *,
    amplitude_dps: tuple[float, float, float] = (60.0, 45.0, 75.0),
    frequency_hz: tuple[float, float, float] = (0.31, 0.47, 0.23),
    translation_m: tuple[float, float, float] = (0.2, 0.1, 0.05),
    translation_hz: float = 0.2,
) -> Trajectory:
    """3-D motion with every rate excited, starting at rest.

    ``w_i(t) = A_i sin(2 pi f_i t)`` about each body axis (all three products
    of q(w) are non-zero most of the time) and the origin moves as
    ``r_i(t) = B_i (1 - cos(2 pi f t))`` in the navigation frame.
    """
    t = np.asarray(t, dtype=np.float64)
    A = np.radians(np.asarray(amplitude_dps, dtype=np.float64))
    f = 2 * np.pi * np.asarray(frequency_hz, dtype=np.float64)
    B = np.asarray(translation_m, dtype=np.float64)
    ft = 2 * np.pi * translation_hz
    tt = t[:, None] - t[0]
    w = A * np.sin(f * tt)
    wdot = A * f * np.cos(f * tt)
    R = integrate_attitude(_sine_rate, t, np.eye(3), (A, f, np.float64(t[0])))
    pos = B * (1 - np.cos(ft * tt))
    vel = B * ft * np.sin(ft * tt)
    acc = B * ft * ft * np.cos(ft * tt)
    return _finish(t, w, wdot, R, pos, vel, acc)


#: Columns of a trajectory CSV file.  Required: ``t`` (s, strictly
#: increasing), ``w_x, w_y, w_z`` (body rate, rad/s) and ``p_x, p_y, p_z``
#: (specific force at the body origin in the body frame, m/s^2, gravity
#: included).  Optional: ``wdot_x, wdot_y, wdot_z`` (rad/s^2; otherwise the
#: derivative of a cubic spline through ``w``).
TRAJECTORY_COLUMNS = ("t", "w_x", "w_y", "w_z", "p_x", "p_y", "p_z")
_OPTIONAL_COLUMNS = ("wdot_x", "wdot_y", "wdot_z")


def read_trajectory_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read and check a trajectory CSV file (see :data:`TRAJECTORY_COLUMNS`).

    Lines starting with ``#`` are comments.  Raises :class:`FormatError`
    naming the file, line and column of the first problem.
    """
    path = Path(path)
    where = str(path)
    text = read_text(
        path, missing="no such trajectory file", unreadable="cannot read trajectory file"
    )
    lines = [(i + 1, line) for i, line in enumerate(text.splitlines())]
    lines = [(n, line) for n, line in lines if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise FormatError("empty trajectory file (no header)", where=where)
    header_line, header = lines[0]
    names = [h.strip() for h in next(csv.reader([header]))]
    for col in TRAJECTORY_COLUMNS:
        if col not in names:
            raise FormatError(
                f"missing column {col!r} (need {', '.join(TRAJECTORY_COLUMNS)})",
                where=f"{where}:{header_line}",
            )
    unknown = [n for n in names if n not in TRAJECTORY_COLUMNS + _OPTIONAL_COLUMNS]
    if unknown:
        raise FormatError(f"unknown column {unknown[0]!r}", where=f"{where}:{header_line}")
    if len(set(names)) != len(names):
        raise FormatError("duplicate column name", where=f"{where}:{header_line}")
    partial = [c for c in _OPTIONAL_COLUMNS if c in names]
    if partial and len(partial) != 3:
        raise FormatError(
            "give all of wdot_x, wdot_y, wdot_z or none", where=f"{where}:{header_line}"
        )
    rows = []
    for n, line in lines[1:]:
        row = parse_row(next(csv.reader([line])), names, f"{where}:{n}", finite=True)
        if rows and row[names.index("t")] <= rows[-1][1][names.index("t")]:
            raise FormatError("column t: times must increase strictly", where=f"{where}:{n}")
        rows.append((n, row))
    if len(rows) < 4:
        raise FormatError(f"needs at least 4 samples, has {len(rows)}", where=where)
    data = np.array([r for _, r in rows])
    return {name: data[:, i] for i, name in enumerate(names)}


def from_csv(t: np.ndarray, *, path: str | Path) -> Trajectory:
    """A user trajectory (see :func:`read_trajectory_csv`) resampled at the times `t`.

    Cubic splines interpolate the file; the attitude starts level (identity)
    and follows ``w``; velocity and position start at zero and follow
    ``R p + g_n`` (trapezoidal rule on a grid 8 times finer than `t`).
    """
    from scipy.interpolate import CubicSpline

    data = read_trajectory_csv(path)
    tf = data["t"]
    t = np.asarray(t, dtype=np.float64) + tf[0]
    if t[-1] > tf[-1] + 1e-9:
        raise GfoptError(
            f"trajectory covers {tf[-1] - tf[0]:g} s, shorter than the {t[-1] - tf[0]:g} s asked",
            where=f"{path}",
        )
    w_s = CubicSpline(tf, np.stack([data[c] for c in ("w_x", "w_y", "w_z")], -1))
    p_s = CubicSpline(tf, np.stack([data[c] for c in ("p_x", "p_y", "p_z")], -1))
    if "wdot_x" in data:
        wdot_s = CubicSpline(tf, np.stack([data[c] for c in _OPTIONAL_COLUMNS], -1))
    else:
        wdot_s = w_s.derivative()
    fine = np.linspace(t[0], t[-1], 8 * (len(t) - 1) + 1)
    R_fine = integrate_attitude(_spline_rate, fine, np.eye(3), (w_s.c, w_s.x), substeps=2)
    g_n = np.array([0.0, 0.0, -GRAVITY])
    acc_fine = np.einsum("tij,tj->ti", R_fine, p_s(fine)) + g_n
    dt = np.diff(fine)[:, None]
    vel_fine = np.concatenate(
        [np.zeros((1, 3)), np.cumsum(0.5 * dt * (acc_fine[1:] + acc_fine[:-1]), 0)]
    )
    pos_fine = np.concatenate(
        [np.zeros((1, 3)), np.cumsum(0.5 * dt * (vel_fine[1:] + vel_fine[:-1]), 0)]
    )
    R = R_fine[::8]
    acc = acc_fine[::8]
    traj = _finish(t - tf[0], w_s(t), wdot_s(t), R, pos_fine[::8], vel_fine[::8], acc)
    # Keep the file's specific force exactly (not recomputed through R).
    return dataclasses.replace(traj, p=p_s(t))


# -- the calibration recording --------------------------------------------------
#: Body axes the calibration recording spins about: the three axes, three face
#: diagonals (their w w^T span the symmetric matrices, so every element's whole
#: position is observed, whatever its sensing direction) and the four cube
#: diagonals (without them a layout of lone corner elements such as the search's
#: best-n12 leaves some spin axes and positions nearly confounded).
CALIBRATION_AXES = (
    (1, 0, 0),
    (0, 1, 0),
    (0, 0, 1),
    (1, 1, 0),
    (1, 0, 1),
    (0, 1, 1),
    (1, 1, 1),
    (1, -1, 1),
    (1, 1, -1),
    (-1, 1, 1),
)


def _rodrigues(axis: np.ndarray, angle) -> np.ndarray:
    """``exp(angle [axis x])`` for one unit axis and an angle or a batch of angles."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    a = np.asarray(angle, dtype=np.float64)[..., None, None]
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k)


def _axis_angle(R: np.ndarray) -> tuple[np.ndarray, float]:
    """(unit axis, angle in [0, pi]) of a rotation matrix."""
    q = matrix_to_quaternion(R)
    v = np.linalg.norm(q[1:])
    if v < 1e-15:
        return np.array([0.0, 0.0, 1.0]), 0.0
    return q[1:] / v * np.sign(q[0] or 1.0), 2 * math.atan2(v, abs(q[0]))


def _aligning(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector `u` to unit vector `v`."""
    axis = np.cross(u, v)
    s, c = float(np.linalg.norm(axis)), float(np.dot(u, v))
    if s < 1e-12 and c < 0:
        axis, s = np.cross(u, [1.0, 0, 0] if abs(u[0]) < 0.9 else [0, 1.0, 0]), 0.0
    if float(np.linalg.norm(axis)) < 1e-15:
        return np.eye(3)
    return _rodrigues(axis / np.linalg.norm(axis), math.atan2(s, c))


def calibration_up_directions(poses: int = 24, wedge_deg: float = 30.0) -> np.ndarray:
    """Body-frame 'up' directions of the static poses, ``(poses, 3)``.

    A cube jig rests on each of its 6 faces in 4 turns 90 degrees apart on a
    wedge of `wedge_deg`, so 24 poses see gravity from 24 directions, each
    `wedge_deg` from a face normal.  Fewer poses take the first of that list
    (all six faces at one turn, then the next turn).
    """
    if isinstance(poses, bool) or not isinstance(poses, int) or not 1 <= poses <= 24:
        raise GfoptError(f"must be an integer from 1 to 24, got {poses!r}", where="poses")
    w = math.radians(wedge_deg)
    out = []
    for turn in range(4):
        phi = 0.5 * np.pi * turn + 0.25 * np.pi
        for face in np.vstack([np.eye(3), -np.eye(3)]):
            e1 = np.roll(np.abs(face), 1)
            e2 = np.cross(face, e1)
            out.append(math.cos(w) * face + math.sin(w) * (math.cos(phi) * e1 + math.sin(phi) * e2))
    return np.array(out[:poses])


def calibration_schedule(
    *,
    poses: int = 24,
    hold_s: float = 8.0,
    move_s: float = 2.0,
    rates_dps: tuple[float, ...] = (360.0, 240.0),
    spin_s: float = 10.0,
    ramp_s: float = 1.0,
    wedge_deg: float = 30.0,
    tilt_deg: float = 0.5,
    placement_deg: float = 1.0,
    seed: int = 0,
) -> list[tuple]:
    """The calibration recording as pieces ``(kind, R0, axis, angle, duration, rate)``.

    ``kind`` is ``hold`` (a static pose of `hold_s`), ``move`` (a turn by
    `angle` about the body axis between two attitudes in `move_s`, cosine
    velocity profile) or ``spin`` (the rate table at `rate` rad/s about the body
    axis, cosine ramps of `ramp_s` around `spin_s` at constant rate).  ``R0`` is
    the attitude at the start.  There is one spin about each of
    :data:`CALIBRATION_AXES`, at the rates of `rates_dps` in turn (none when
    `rates_dps` is empty); the table axis is `tilt_deg` off the vertical.
    """
    for name, value in (
        ("hold_s", hold_s),
        ("move_s", move_s),
        ("spin_s", spin_s),
        ("ramp_s", ramp_s),
    ):
        check_positive(value, name)
    rng = np.random.default_rng(seed)
    up = np.array([0.0, 0.0, 1.0])
    table = tilt_matrix(math.radians(tilt_deg)) @ up
    targets = []
    for u in calibration_up_directions(poses, wedge_deg):
        turn = rng.normal(0.0, math.radians(placement_deg), 3)  # the hand's placement error
        angle = float(np.linalg.norm(turn))
        placed = _rodrigues(turn / angle, angle) if angle > 0 else np.eye(3)
        targets.append(("hold", placed @ _aligning(u, up), up, 0.0))
    for k, axis in enumerate(CALIBRATION_AXES if len(rates_dps) else ()):
        n = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
        rate = math.radians(rates_dps[k % len(rates_dps)])
        targets.append(("spin", _aligning(n, table), n, rate))
    pieces = []
    current = targets[0][1]
    for kind, R, n, rate in targets:
        axis, angle = _axis_angle(current.T @ R)
        if angle > 1e-12:
            pieces.append(("move", current, axis, angle, move_s, 0.0))
        if kind == "hold":
            pieces.append(("hold", R, n, 0.0, hold_s, 0.0))
            current = R
        else:
            pieces.append(("spin", R, n, rate * (ramp_s + spin_s), 2 * ramp_s + spin_s, rate))
            current = R @ _rodrigues(n, rate * (ramp_s + spin_s))
    return pieces


def calibration_duration(**options) -> float:
    """Length (s) of the calibration recording with these options (:func:`calibration_schedule`)."""
    return float(sum(piece[4] for piece in calibration_schedule(**options)))


def calibration(t: np.ndarray, *, ramp_s: float = 1.0, **options) -> Trajectory:
    """A calibration recording: static poses on a cube jig, then rate-table spins.

    See :func:`calibration_schedule` for the options.  ``reference`` holds
    ``segment`` (the number of the static pose or spin a sample belongs to,
    counting poses first; ``-1`` while the block is moved or the table ramps)
    and ``command`` (the table's commanded rate, rad/s; 0 when it is off).  The
    body origin stays on the table axis; after the last piece the block rests.
    """
    t = np.asarray(t, dtype=np.float64)
    pieces = calibration_schedule(ramp_s=ramp_s, **options)
    T = len(t)
    w, wdot = np.zeros((T, 3)), np.zeros((T, 3))
    R = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
    segment = np.full(T, -1.0)
    command = np.zeros(T)
    start, label = float(t[0]), 0
    for kind, R0, n, angle, length, rate in pieces:
        inside = (t >= start) & (t < start + length)
        tau = t[inside] - start
        if kind == "move":
            c = 2 * np.pi / length
            theta = angle * (tau / length - np.sin(c * tau) / (2 * np.pi))
            rate_t = angle / length * (1 - np.cos(c * tau))
            accel = angle / length * c * np.sin(c * tau)
        elif kind == "hold":
            theta = rate_t = accel = np.zeros_like(tau)
            segment[inside] = label
            label += 1
        else:
            up, dup, iup = _smooth_step(tau, 0.0, ramp_s)
            down, ddown, idown = _smooth_step(tau, length - ramp_s, ramp_s)
            theta, rate_t, accel = rate * (iup - idown), rate * (up - down), rate * (dup - ddown)
            steady = (tau >= ramp_s) & (tau <= length - ramp_s)
            segment[np.flatnonzero(inside)[steady]] = label
            command[inside] = rate
            label += 1
        w[inside] = rate_t[:, None] * n
        wdot[inside] = accel[:, None] * n
        R[inside] = R0 @ _rodrigues(n, theta)
        start += length
    after = t >= start
    if after.any():
        kind, R0, n, angle, _, _ = pieces[-1]
        R[after] = R0 @ _rodrigues(n, angle)
    zeros = np.zeros((T, 3))
    return _finish(t, w, wdot, R, zeros, zeros, zeros, {"segment": segment, "command": command})


#: Scenario name (:data:`gfopt.simulate.SCENARIO_NAMES`) -> truth generator ``fn(t, **options)``.
SCENARIOS: dict[str, Callable[..., Trajectory]] = dict(
    zip(SCENARIO_NAMES, (static, rotating_table, tumble, from_csv, calibration), strict=True)
)


def make_trajectory(scenario: str, t: np.ndarray, **options) -> Trajectory:
    """Truth for `scenario` at the times `t` (see :data:`SCENARIOS`)."""
    check_scenario(scenario)
    if scenario == "csv" and "path" not in options:
        raise GfoptError(
            "the csv scenario needs a trajectory file (path=...)", where="scenario csv"
        )
    try:
        return SCENARIOS[scenario](t, **options)
    except TypeError as exc:
        raise GfoptError(f"bad option: {exc}", where=f"scenario {scenario}") from None
