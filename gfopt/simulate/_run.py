"""``simulate``: truth, then the sensor model, for a layout and a scenario."""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np

from gfopt import _display
from gfopt.errors import GfoptError
from gfopt.geometry import specific_force
from gfopt.layout import Layout
from gfopt.simulate import _HOMES
from gfopt.simulate._estimate import Estimate, _check_gyro_free, _check_layout_in_metres
from gfopt.simulate._options import check_positive, check_scenario
from gfopt.simulate._sensor import SensorModel
from gfopt.simulate._truth import Trajectory, calibration_duration, make_trajectory
from gfopt.units import metres_per

__all__ = list(_HOMES[__name__])

#: Physical cube edge (m) used when a normalised catalogue layout is simulated
#: and no edge is given: 5 cm, the size of a small machined block.
DEFAULT_EDGE_M = 0.05
#: Run length (s) when none is given: the paper's 30-s table run.
DEFAULT_DURATION_S = 30.0


#: The paper's eq (20) for every element and sample, compiled once.
_exact_readings = jax.jit(specific_force)


def layout_in_metres(layout: Layout, edge_m: float | None = None) -> Layout:
    """`layout` in metres, ready to simulate.

    A normalised layout is put on a cube of edge `edge_m` (default
    :data:`DEFAULT_EDGE_M`); a layout in physical units is converted to metres,
    and rescaled to `edge_m` when that is given.
    """
    if edge_m is not None:
        edge_m = check_positive(edge_m, "edge")
    if layout.length_unit == "normalised":
        return layout.scaled_to(DEFAULT_EDGE_M if edge_m is None else edge_m, "m")
    factor = metres_per(layout.length_unit)
    if layout.cube_edge is not None:
        edge = layout.cube_edge * factor if edge_m is None else edge_m
        return layout.replace(
            positions=layout.positions * (edge / layout.cube_edge), cube_edge=edge, length_unit="m"
        )
    if edge_m is not None:
        raise GfoptError(
            "layout does not live on a cube; --edge cannot rescale it",
            where=f"layout {layout.name}",
        )
    return layout.replace(positions=layout.in_metres(), length_unit="m")


@dataclasses.dataclass(frozen=True)
class Run:
    """One simulated run (NumPy float64 arrays unless noted, SI units).

    Attributes:
        t: ``(T,)`` sample times, ``k / rate_hz``.
        w_true, wdot_true: ``(T, 3)`` body rate and angular acceleration.
        p_true: ``(T, 3)`` specific force at the body origin, body frame, gravity included.
        attitude_true: ``(T, 3, 3)`` body-to-navigation rotations.
        position_true, velocity_true: ``(T, 3)`` navigation frame (z up).
        exact: ``(T, N)`` exact specific force along each element as built.
        readings: ``(T, N)`` sensor outputs after the model (m/s^2).
        counts: ``(T, N)`` int32 LSB counts (``readings = counts * lsb``), or
            ``None`` when the model does not quantise.
        reference: scenario reference signals (``tachometer``, ``command``).
        true_positions, true_directions: the geometry as built (mounting errors).
        bias, scale_factor: ``(N,)`` the constant errors drawn for this run.
        noise_std: ``(N,)`` white-noise std of each element (m/s^2).
        unit_seed: the seed of the unit's constant errors, or ``None`` when
            `seed` drew them too.
    """

    layout: Layout
    scenario: str
    seed: int
    rate_hz: float
    sensor_model: SensorModel
    t: np.ndarray
    w_true: np.ndarray
    wdot_true: np.ndarray
    p_true: np.ndarray
    attitude_true: np.ndarray
    position_true: np.ndarray
    velocity_true: np.ndarray
    exact: np.ndarray
    readings: np.ndarray
    counts: np.ndarray | None
    reference: dict[str, np.ndarray]
    true_positions: np.ndarray
    true_directions: np.ndarray
    bias: np.ndarray
    scale_factor: np.ndarray
    noise_std: np.ndarray
    unit_seed: int | None = None

    # Display (gfopt/_display.py): an HTML table, and plain text saying the same.
    __repr__ = _display.text_repr
    _repr_html_ = _display.html_repr


def sample_times(duration: float, rate_hz: float) -> np.ndarray:
    """``k / rate_hz`` for ``k = 0 .. floor(duration * rate_hz)`` (both ends included)."""
    check_positive(duration, "duration")
    check_positive(rate_hz, "rate")
    n = math.floor(duration * rate_hz + 1e-9) + 1
    if n < 2:
        raise GfoptError(
            f"{duration} s at {rate_hz} Hz gives fewer than 2 samples", where="duration"
        )
    return np.arange(n) / rate_hz


def simulate(
    layout: Layout,
    scenario: str = "rotating-table",
    duration: float | None = 30.0,
    rate_hz: float = 100.0,
    seed: int = 0,
    sensor_model: SensorModel | None = None,
    *,
    unit_seed: int | None = None,
    **scenario_options,
) -> Run:
    """Simulate `layout` (in metres) through `scenario` with `sensor_model`.

    Args:
        layout: the nominal layout, ``length_unit == "m"``
            (``layout.scaled_to(edge_m, "m")`` for a catalogue entry).
        scenario: one of ``static``, ``rotating-table``, ``tumble``, ``csv``.
        duration: seconds (> 0); ``None``: the calibration scenario's whole
            schedule (:func:`calibration_duration` of its options), else
            :data:`DEFAULT_DURATION_S`.
        rate_hz: host sampling rate (> 0).
        seed: seeds every random term (same seed, same run).
        unit_seed: when given, the unit's constant errors (mounting, misalignment,
            bias, scale factor) come from this seed alone and `seed` draws the
            noise only: the same `unit_seed` is the same physical unit in every
            scenario and run.
        sensor_model: :class:`SensorModel`; default ``SensorModel.adxl345()``.
        scenario_options: passed to the scenario (e.g. ``tilt_deg``, ``path``).

    Raises:
        GfoptError: unknown scenario or option, non-positive duration or rate,
            a normalised layout, a malformed trajectory file.
    """
    _check_layout_in_metres(layout)
    check_scenario(scenario)
    _check_gyro_free(layout)
    _check_seeds(seed, unit_seed)
    model = SensorModel.adxl345() if sensor_model is None else sensor_model
    if duration is None:
        duration = _default_duration(scenario, scenario_options)
    t = sample_times(duration, rate_hz)
    if scenario in ("rotating-table", "calibration"):
        scenario_options.setdefault("seed", seed)
    truth = make_trajectory(scenario, t, **scenario_options)
    rng = np.random.default_rng(seed)
    unit_rng = rng if unit_seed is None else np.random.default_rng(unit_seed)
    positions, directions = model.true_geometry(layout, unit_rng)
    bias, scale = model.errors(layout, unit_rng)
    sampled, tick = _held(truth, t, model, scenario, scenario_options)
    exact = np.asarray(_exact_readings(positions, directions, sampled.w, sampled.wdot, sampled.p))
    noise_std = model.noise_std(layout, rate_hz)
    readings, counts = model.finish(exact, bias, scale, noise_std, tick, rng)
    return Run(
        layout=layout, scenario=scenario, seed=seed, rate_hz=float(rate_hz), sensor_model=model,
        t=t, w_true=truth.w, wdot_true=truth.wdot, p_true=truth.p, attitude_true=truth.attitude,
        position_true=truth.position, velocity_true=truth.velocity, exact=exact,
        readings=readings, counts=counts, reference=truth.reference, true_positions=positions,
        true_directions=directions, bias=bias, scale_factor=scale, noise_std=noise_std,
        unit_seed=unit_seed,
    )  # fmt: skip


def _check_seeds(seed, unit_seed) -> None:
    """Refuse a seed (or unit seed, when given) that is not a non-negative integer."""
    for name, value in [("seed", seed)] + ([] if unit_seed is None else [("unit_seed", unit_seed)]):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise GfoptError(f"must be a non-negative integer, got {value!r}", where=name)


def _default_duration(scenario: str, scenario_options: dict) -> float:
    """The calibration scenario's whole schedule, or :data:`DEFAULT_DURATION_S`."""
    if scenario != "calibration":
        return DEFAULT_DURATION_S
    try:
        return calibration_duration(**scenario_options)
    except TypeError as exc:
        raise GfoptError(f"bad option: {exc}", where="scenario calibration") from None


def _held(
    truth: Trajectory, t: np.ndarray, model: SensorModel, scenario: str, scenario_options: dict
) -> tuple[Trajectory, np.ndarray]:
    """(the motion the chip samples, output-sample index of each host sample).

    With an output data rate the host reads the latest chip output (sample and
    hold): w, wdot and p at the chip's own sample times.
    """
    hold, tick = model.hold_times(t)
    if np.array_equal(hold, t):
        return truth, tick
    ticks, first = np.unique(tick, return_index=True)
    held = make_trajectory(scenario, hold[first], **scenario_options)
    index = np.searchsorted(ticks, tick)
    return dataclasses.replace(truth, w=held.w[index], wdot=held.wdot[index], p=held.p[index]), tick


def error_summary(run: Run, est: Estimate) -> dict[str, dict[str, float]]:
    """RMS and maximum absolute error of each estimated component.

    Keys ``wdot_x`` .. ``p_z``; values ``{"rms": ..., "max": ...}``.
    """
    out: dict[str, dict[str, float]] = {}
    for name, truth, value in (
        ("wdot", run.wdot_true, est.wdot),
        ("w", run.w_true, est.w),
        ("p", run.p_true, est.p),
    ):
        err = np.asarray(value) - np.asarray(truth)
        for j, axis in enumerate("xyz"):
            out[f"{name}_{axis}"] = {
                "rms": float(np.sqrt(np.mean(err[:, j] ** 2))),
                "max": float(np.max(np.abs(err[:, j]))),
            }
    return out
