"""How the rate error grows with bias drift: the same recordings at several drift levels.

:func:`drift_sweep` simulates handheld recordings (:func:`simulate_handheld`)
of one layout for each seed and drift level, runs an estimator on each and
tabulates the rate error against the truth.  The recordings of one seed differ
only in their drift (motion, unit and noise are drawn from their own
generators), so the table shows what the drift alone adds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from gfopt.errors import GfoptError
from gfopt.layout import Layout
from gfopt.simulate import _HOMES

__all__ = [*_HOMES[__name__]]


def turn_on_estimator(run, *, estimator: str = "augmented") -> np.ndarray:
    """The gyro-free rate ``(T, 3)`` with a perfect calibration of the unit at turn-on.

    The accelerometer readings are corrected with the true turn-on biases and
    gains (``(y - b0) / |s|``) and :func:`gfopt.simulate.estimate` runs on the
    as-built geometry (true positions and directions), weighted by the true
    noise; no gyro is used.  What is left is the effect of the drift, the
    noise, the quantisation and the estimator itself: the calibration is
    exact at t = 0 and knows nothing of what the biases do afterwards.
    """
    from gfopt.simulate._estimate import estimate

    truth = run.truth
    if np.any(run.recording.dropped):
        raise GfoptError(
            "needs every sample (its estimators assume a uniform rate); "
            "use recording_estimator for recordings with dropped samples",
            where="turn_on_estimator",
        )
    acc = [i for i, k in enumerate(truth.kinds) if k == "accelerometer"]
    if len(acc) < 6:
        raise GfoptError(
            f"{len(acc)} accelerometers; the gyro-free estimate needs at least 6",
            where=f"layout {run.layout.name}",
        )
    as_built = Layout(
        ids=tuple(truth.ids[i] for i in acc),
        positions=truth.positions[acc],
        directions=truth.directions[acc],
        name=f"{run.layout.name} as built",
        length_unit="m",
    )
    readings = (run.recording.readings[:, acc] - truth.bias0[acc]) / truth.gain[acc]
    rate = 1.0 / float(np.median(np.diff(truth.t)))
    noise = np.maximum(truth.noise_std[acc], truth.lsb[acc] / math.sqrt(12.0))
    return np.asarray(estimate(as_built, readings, rate, estimator=estimator, noise_std=noise).w)


def recording_estimator(*, use_gyros: bool = False, estimator: str = "auto") -> Callable:
    """``fn(run) -> (T, 3)``: :func:`gfopt.estimate.estimate_recording`, exact turn-on calibration.

    The recording is estimated as a user would estimate a real one, with
    :meth:`HandheldRun.exact_calibration` (true turn-on biases, gains,
    directions and positions; no drift) as its calibration.  Raises
    GfoptError when :mod:`gfopt.estimate` is not available.
    """
    try:
        from gfopt.estimate import estimate_recording
    except ImportError:  # pragma: no cover - gfopt.estimate ships with gfopt
        raise GfoptError("gfopt.estimate is not available", where="estimator_fn") from None

    def fn(run):
        est = estimate_recording(
            run.layout,
            run.recording,
            calibration=run.exact_calibration(),
            use_gyros=use_gyros,
            estimator=estimator,
        )
        return np.asarray(est.w)

    fn.__name__ = f"gfopt.estimate {estimator}{'' if use_gyros else ' gyro-free'}"
    return fn


@dataclasses.dataclass(frozen=True)
class DriftRow:
    """One recording of a drift sweep (SI; "rms" over the hand-turned phase).

    Attributes:
        level: drift level (multiplies :class:`gfopt.simulate.DriftSpec`).
        seed: the recording's seed (unit seed the same unless given).
        rms_w_error: RMS ``|w_est - w|`` (rad/s).  rms_w: RMS ``|w|`` (rad/s).
        relative: ``rms_w_error / rms_w``.
        final_w_error: ``|w_est - w|`` at the last sample (rad/s; the board is at rest).
        accel_drift_mg: the largest accelerometer bias change over the recording (mg).
        estimator: the estimator's name.
    """

    level: float
    seed: int
    rms_w_error: float
    rms_w: float
    relative: float
    final_w_error: float
    accel_drift_mg: float
    estimator: str = ""


def drift_sweep(
    layout: Layout,
    levels: Sequence[float] = (0.0, 1.0, 3.0, 10.0),
    estimator_fn: Callable | None = None,
    seeds: Iterable[int] = range(3),
    *,
    unit_seed: int | None = None,
    **handheld_options,
) -> list[DriftRow]:
    """The rate error of `estimator_fn` on handheld recordings at each drift level.

    Args:
        layout: in metres, with at least 6 accelerometers (gyros optional).
        levels: drift levels (0: constant biases; 1: the default realistic level).
        estimator_fn: ``fn(run) -> (R, 3)`` rate estimate (rad/s), a row per recording row, or an
            object with ``.w``; default :func:`turn_on_estimator`.
            :func:`recording_estimator` runs :mod:`gfopt.estimate` instead.
        seeds: recording seeds; each seed's recordings share motion, unit and noise.
        unit_seed: one unit for every seed (default: the unit of each seed).
        handheld_options: passed to :func:`gfopt.simulate.simulate_handheld`
            (``duration``, ``motion``, ``drift_spec``, ...).

    Returns:
        One :class:`DriftRow` per (seed, level), seeds outermost.
        :func:`drift_table` summarises them per level.
    """
    from gfopt.simulate._handheld import simulate_handheld

    fn = turn_on_estimator if estimator_fn is None else estimator_fn
    name = getattr(fn, "__name__", type(fn).__name__)
    levels = [float(v) for v in levels]
    if not levels:
        raise GfoptError("give at least one drift level", where="levels")
    rows = []
    for seed in seeds:
        for level in levels:
            run = simulate_handheld(
                layout, seed=seed, unit_seed=unit_seed, drift=level, **handheld_options
            )
            w_est = fn(run)
            w_est = np.asarray(getattr(w_est, "w", w_est), dtype=np.float64)
            truth = run.truth
            kept = np.arange(len(truth.t)) if run.kept is None else run.kept
            w_true, t = truth.w[kept], truth.t[kept]
            if w_est.shape != w_true.shape:
                raise GfoptError(
                    f"the estimator returned shape {w_est.shape}, expected {w_true.shape}",
                    where="estimator_fn",
                )
            dyn = t >= truth.dynamic_interval[0]
            err = np.linalg.norm(w_est - w_true, axis=1)
            rms_err = float(np.sqrt(np.mean(err[dyn] ** 2)))
            rms_w = float(np.sqrt(np.mean(np.sum(w_true[dyn] ** 2, axis=1))))
            acc = np.array([k == "accelerometer" for k in truth.kinds])
            change = np.abs(truth.bias_knots - truth.bias0)[:, acc]
            rows.append(
                DriftRow(
                    level=level,
                    seed=int(seed),
                    rms_w_error=rms_err,
                    rms_w=rms_w,
                    relative=rms_err / rms_w if rms_w > 0 else math.inf,
                    final_w_error=float(err[-1]),
                    accel_drift_mg=float(np.max(change) / 9.80665 * 1e3) if change.size else 0.0,
                    estimator=name,
                )
            )
    return rows


def drift_table(rows: Sequence[DriftRow]) -> list[dict]:
    """Per level: seeds, mean and largest relative rate error, mean RMS error, mean drift."""
    out = []
    for level in sorted({r.level for r in rows}):
        mine = [r for r in rows if r.level == level]
        out.append(
            {
                "level": level,
                "seeds": len(mine),
                "rms_w_error_mean": float(np.mean([r.rms_w_error for r in mine])),
                "relative_mean": float(np.mean([r.relative for r in mine])),
                "relative_max": float(np.max([r.relative for r in mine])),
                "final_w_error_mean": float(np.mean([r.final_w_error for r in mine])),
                "accel_drift_mg_mean": float(np.mean([r.accel_drift_mg for r in mine])),
            }
        )
    return out


def format_drift_table(rows: Sequence[DriftRow]) -> str:
    """:func:`drift_table` as plain text."""
    header = (
        f"{'drift level':>11} {'seeds':>5} {'accel drift mg':>14} "
        f"{'rms |w err| rad/s':>18} {'relative':>9} {'worst':>9}"
    )
    lines = [header]
    for r in drift_table(rows):
        lines.append(
            f"{r['level']:>11g} {r['seeds']:>5d} {r['accel_drift_mg_mean']:>14.2f} "
            f"{r['rms_w_error_mean']:>18.4g} {r['relative_mean']:>9.2%} {r['relative_max']:>9.2%}"
        )
    return "\n".join(lines)
