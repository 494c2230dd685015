"""``estimate_recording``: angular rate, angular acceleration and specific force from a recording.

Two estimators (``docs/estimate.md`` has the models and the tuning):

``fusion``
    Maximum-likelihood fusion of gyros and accelerometers per sample
    (:mod:`gfopt.estimate._fusion`); clipped gyro readings are dropped, so the
    rate stays measured beyond the gyros' range.  Needs gyros.
``filter``
    Gyro-free: an iterated extended Kalman filter and RTS smoother over time
    (:mod:`gfopt.estimate._filter`) on the accelerometers alone; it reads no
    gyro column of the recording at all.

``auto`` is ``fusion`` when the layout has gyros and they are used, ``filter``
otherwise.  Noise: per-element white noise ``sigma_e`` (the calibration's
static noise, or a robust estimate from the recording's own sample-to-sample
differences, which the static phase dominates) plus a model-error floor
proportional to the specific force (``relative_noise`` x |f|): gains,
positions and timing are known to about that fraction during fast motion.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from gfopt.errors import GfoptError
from gfopt.layout import Layout

__all__ = [
    "DEFAULT_Q_JERK",
    "DEFAULT_RELATIVE_NOISE",
    "ESTIMATORS",
    "Estimates",
    "at_rest",
    "estimate_recording",
    "robust_noise",
]

#: Estimator names for :func:`estimate_recording` and ``gfopt estimate --estimator``.
ESTIMATORS = ("auto", "fusion", "filter")
#: Angular-jerk PSD of the filter's process model, rad^2/s^5 (docs/estimate.md: how it was chosen).
DEFAULT_Q_JERK = 1.0e6
#: Time constants (s) of the filter's pull of w and wdot towards rest (docs/estimate.md).
DEFAULT_TAU_W = 2.0
DEFAULT_TAU_WDOT = 0.5
#: Std (rad/s) of the zero-rate pseudo-reading at rest, and the rest test's window and threshold.
REST_STD = 0.002
REST_WINDOW = 31
REST_THRESHOLD = 3.0
#: Samples over which the accelerometers' own model error is averaged.
MODEL_ERROR_WINDOW = 9
#: Model-error floor of every reading, as a fraction of the specific force (or of |w| for gyros).
DEFAULT_RELATIVE_NOISE = 0.01
#: The filter's initial state: at rest, with this std of w (rad/s) and wdot (rad/s^2).
INITIAL_STD = (0.01, 0.1)


@dataclasses.dataclass(frozen=True)
class Estimates:
    """Estimated motion at each kept sample, board axes, SI units (NumPy float64).

    Attributes:
        sample: ``(K,)`` index of each kept sample in the recording (0-based, file order).
        t: ``(K,)`` s.  w: ``(K, 3)`` rad/s.  wdot: ``(K, 3)`` rad/s^2.
        p: ``(K, 3)`` m/s^2, specific force at the board origin.
        w_sigma, wdot_sigma, p_sigma: ``(K, 3)`` the estimator's own standard
            deviations (the square roots of its covariance's diagonal).
        estimator: ``fusion`` or ``filter``.
        use_gyros: whether any gyro reading was used.
        info: what the run used and found (noise, tuning, log-likelihood,
            clipped readings, calibration); JSON-serialisable.
    """

    sample: np.ndarray
    t: np.ndarray
    w: np.ndarray
    wdot: np.ndarray
    p: np.ndarray
    w_sigma: np.ndarray
    wdot_sigma: np.ndarray
    p_sigma: np.ndarray
    estimator: str
    use_gyros: bool
    info: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def n_kept(self) -> int:
        """Number of samples estimated."""
        return len(self.sample)


def robust_noise(x: np.ndarray, *, window: int = 32, quiet_fraction: float = 0.2) -> np.ndarray:
    """Per-column white-noise std from the quietest stretches of the recording.

    The recording is cut into windows of `window` samples; the `quiet_fraction`
    of windows with the least sample-to-sample change (summed over all columns,
    each scaled by its median) are taken as quiet, and each column's std is
    the RMS of ``(x_{k+1} - x_k) / sqrt(2)`` over them (quantisation included).
    The static poses of a recording are such stretches; where there are none,
    this is an upper bound.
    """
    x = np.asarray(x, dtype=np.float64)
    d = np.abs(np.diff(x, axis=0))
    n = d.shape[0] // window
    if n == 0:
        return np.full(x.shape[1], 1e-3)
    blocks = d[: n * window].reshape(n, window, -1)
    scale = np.maximum(np.median(d, axis=0), 1e-12)
    activity = np.sum(np.median(blocks, axis=1) / scale, axis=1)
    quiet = blocks[np.argsort(activity)[: max(1, int(np.ceil(quiet_fraction * n)))]].reshape(
        -1, x.shape[1]
    )
    return np.maximum(np.sqrt(np.mean(quiet**2, axis=0) / 2.0), 1e-9)


def at_rest(
    a: np.ndarray,
    noise: np.ndarray,
    clipped: np.ndarray | None = None,
    *,
    window: int = REST_WINDOW,
    threshold: float = REST_THRESHOLD,
) -> np.ndarray:
    """``(T,)`` bool: the accelerometers show the board at rest around each sample.

    At rest when, over the `window` samples centred on it, every accelerometer
    reading's std is below `threshold` times its white-noise std and none is
    clipped.  Accelerometers alone: gyros play no part.
    """
    from numpy.lib.stride_tricks import sliding_window_view

    a = np.asarray(a, dtype=np.float64)
    T = a.shape[0]
    if T < window:
        return np.zeros(T, dtype=bool)
    half = window // 2
    padded = np.pad(a, ((half, window - 1 - half), (0, 0)), mode="edge")
    c1 = np.cumsum(np.vstack([np.zeros((1, a.shape[1])), padded]), axis=0)
    c2 = np.cumsum(np.vstack([np.zeros((1, a.shape[1])), padded**2]), axis=0)
    m = (c1[window:] - c1[:-window]) / window
    var = np.maximum((c2[window:] - c2[:-window]) / window - m * m, 0.0)
    still = np.all(var < (threshold * noise) ** 2, axis=1)
    if clipped is not None and np.any(clipped):
        still &= ~np.any(
            sliding_window_view(
                np.pad(clipped, ((half, window - 1 - half), (0, 0))), window, axis=0
            ).any(axis=2),
            axis=1,
        )
    return still


def _model_error(normal, wa: np.ndarray, window: int) -> np.ndarray | None:
    """Per-sample model-error std (m/s^2) beyond the noise, from the accelerometers alone.

    The most general per-sample fit (``wdot`` and all six products ``q(w)`` free,
    ``p`` eliminated) leaves the weighted misfit ``c - beta^T Gamma^-1 beta``
    with ``dof - 9`` degrees of freedom.  What exceeds 1 per degree of freedom,
    averaged over `window` samples, is taken as extra white error of every
    reading, in units of the sample's median reading std.  ``None`` when the
    layout has too few accelerometers (fewer than 13) to show it.
    """
    dof = normal.dof - 9
    if np.median(dof) < 1:
        return None
    eye = np.eye(9)
    g = normal.gamma + 1e-12 * np.trace(normal.gamma, axis1=1, axis2=2)[:, None, None] * eye
    fit = np.einsum("ti,ti->t", normal.beta, np.linalg.solve(g, normal.beta[..., None])[..., 0])
    chi = np.maximum(normal.c - fit, 0.0) / np.maximum(dof, 1)
    half = window // 2
    padded = np.pad(chi, (half, window - 1 - half), mode="edge")
    chi = np.convolve(padded, np.ones(window) / window, mode="valid")
    typical = np.median(np.where(wa > 0, 1.0 / np.where(wa > 0, wa, 1.0), np.nan), axis=1)
    typical = np.where(np.isfinite(typical), typical, 0.0)
    return np.sqrt(np.maximum(chi - 1.0, 0.0) * typical)


def _columns(layout: Layout, recording) -> np.ndarray:
    """Column of the recording for each layout element, after checking ids and kinds."""
    where = f"recording {recording.source}"
    rec_ids = tuple(recording.ids)
    missing = [i for i in layout.ids if i not in rec_ids]
    extra = [i for i in rec_ids if i not in layout.ids]
    if missing or extra:
        parts = []
        if missing:
            parts.append(
                f"lacks {len(missing)} element(s) of layout {layout.name} ({', '.join(missing[:4])})"
            )
        if extra:
            parts.append(
                f"has {len(extra)} element(s) the layout does not ({', '.join(extra[:4])})"
            )
        raise GfoptError("; ".join(parts), where=where)
    cols = np.array([rec_ids.index(i) for i in layout.ids])
    for i, c in zip(layout.ids, cols):
        kind = layout.kinds[layout.index(i)]
        if recording.kinds[c] != kind:
            raise GfoptError(
                f"element {i} is a {recording.kinds[c]} here, a {kind} in the layout", where=where
            )
    return cols


def _calibration_noise(calibration, n: int) -> np.ndarray | None:
    record = getattr(calibration, "record", None) or {}
    noise = (record.get("fit") or {}).get("noise_std")
    if noise is not None and len(noise) == n:
        return np.asarray(noise, dtype=np.float64)
    return None


def estimate_recording(
    layout: Layout,
    recording,
    *,
    calibration=None,
    use_gyros: bool = True,
    estimator: str = "auto",
    q_jerk: float = DEFAULT_Q_JERK,
    relative_noise: float = DEFAULT_RELATIVE_NOISE,
    tau_w: float = DEFAULT_TAU_W,
    tau_wdot: float = DEFAULT_TAU_WDOT,
    remove_drift: bool = False,
    model_error: bool = False,
) -> Estimates:
    """Estimate ``w``, ``wdot`` and ``p`` at every sample of `recording`.

    Args:
        layout: the nominal layout in metres (accelerometers, and gyros if any),
            its ids those of the recording's columns.
        recording: a :class:`gfopt.recording.Recording`.
        calibration: a :class:`gfopt.calibrate.Calibration` of this unit; readings
            are corrected with it and the as-built positions and directions are
            used.  ``None``: raw readings, nominal layout.  One marked failed is refused.
        use_gyros: ``False``: no gyro reading is read at all (the estimate is then
            the same whatever the gyro columns hold).
        estimator: one of :data:`ESTIMATORS`.
        q_jerk: the filter's angular-jerk PSD, rad^2/s^5.
        tau_w, tau_wdot: the filter's pull of w and wdot towards rest, s (``inf``: none).
        relative_noise: model-error floor as a fraction of |f| (and of |w| for gyros).
        remove_drift: remove the calibration's fitted bias drift (only right for
            the recording the calibration was made from).
        model_error: add to every accelerometer reading's variance the model
            error the sample's own readings show (:func:`_model_error`), so that
            the weights and the reported sigma follow what the rigid-body model
            does not explain.

    Returns:
        :class:`Estimates` (every sample is kept: the filter predicts through
        samples with no usable reading; the fusion needs none dropped).

    Raises:
        GfoptError: the recording does not fit the layout, a failed or foreign
            calibration, an unknown estimator, fusion without gyros, too few
            accelerometers.
    """
    from gfopt.estimate._normal import recover_p, reduced_normal

    if estimator not in ESTIMATORS:
        raise GfoptError(
            f"unknown estimator {estimator!r} (expected one of {', '.join(ESTIMATORS)})",
            where="estimator",
        )
    if layout.length_unit != "m":
        raise GfoptError(
            f"layout is in {layout.length_unit!r} units; give it in metres",
            where=f"layout {layout.name}",
        )
    if not (q_jerk > 0 and np.isfinite(q_jerk)):
        raise GfoptError(f"process noise must be a positive number, got {q_jerk}", where="q_jerk")
    if not (tau_w > 0 and tau_wdot > 0):
        raise GfoptError(f"time constants must be > 0, got {tau_w}, {tau_wdot}", where="tau")
    if not (relative_noise >= 0 and np.isfinite(relative_noise)):
        raise GfoptError(
            f"relative noise must be >= 0, got {relative_noise}", where="relative_noise"
        )
    cols = _columns(layout, recording)
    ai = np.asarray(layout.accelerometer_indices)
    gi = np.asarray(layout.gyro_indices) if (use_gyros and layout.has_gyros) else np.zeros(0, int)
    if estimator == "auto":
        estimator = "fusion" if len(gi) else "filter"
    if estimator == "fusion" and not len(gi):
        why = "--no-gyro was asked" if layout.has_gyros else f"layout {layout.name} has no gyros"
        raise GfoptError(
            f"the fusion estimator needs gyros ({why}); use the filter", where="estimator fusion"
        )
    t = np.asarray(recording.t, dtype=np.float64)
    T = len(t)
    if T < 2:
        raise GfoptError(
            "a recording of one sample cannot be estimated", where=f"recording {recording.source}"
        )
    # Only the columns that are used are read: without gyros, not one gyro value is touched.
    used = np.concatenate([ai, gi])
    raw = np.zeros((T, layout.n_sensors))
    raw[:, used] = np.asarray(recording.readings)[:, cols[used]]
    clipped = np.zeros((T, layout.n_sensors), dtype=bool)
    clipped[:, used] = np.asarray(recording.clipped)[:, cols[used]]
    info: dict[str, Any] = {"calibration": None}
    if calibration is not None:
        calibration.check_usable()
        built, corrected = calibration.apply(layout, raw, t if remove_drift else None)
        positions, directions = np.asarray(built.positions), np.asarray(built.directions)
        info["calibration"] = {
            "layout": calibration.layout_name,
            "status": calibration.status,
            "drift_removed": bool(remove_drift),
        }
        noise = _calibration_noise(calibration, layout.n_sensors)
    else:
        corrected, positions, directions = (
            raw,
            np.asarray(layout.positions),
            np.asarray(layout.directions),
        )
        noise = None
    if noise is None:
        noise = np.zeros(layout.n_sensors)
        noise[used] = robust_noise(corrected[:, used])
        info["noise_source"] = "recording (median absolute sample difference)"
    else:
        info["noise_source"] = "calibration (static noise)"

    a = corrected[:, ai]
    ca = clipped[:, ai]
    scale = np.sqrt(3.0 * np.mean(np.where(ca, 0.0, a) ** 2, axis=1))  # ~ |f| of a triad
    wa = np.where(ca, 0.0, 1.0 / (noise[ai] ** 2 + (relative_noise * scale[:, None]) ** 2))
    normal = reduced_normal(positions[ai], directions[ai], a, wa)
    if model_error:
        extra = _model_error(normal, wa, MODEL_ERROR_WINDOW)
        if extra is not None:
            var = np.where(wa > 0, 1.0 / np.where(wa > 0, wa, 1.0), 0.0) + extra[:, None] ** 2
            wa = np.where(ca | (var <= 0), 0.0, 1.0 / np.where(var > 0, var, 1.0))
            normal = reduced_normal(positions[ai], directions[ai], a, wa)
            info["model_error_median_mps2"] = float(np.median(extra))
            info["model_error_p90_mps2"] = float(np.percentile(extra, 90))

    if estimator == "fusion":
        from gfopt.estimate._fusion import fuse

        y, cg = corrected[:, gi], clipped[:, gi]
        wmag = np.linalg.norm(np.linalg.lstsq(directions[gi], y.T, rcond=None)[0].T, axis=1)
        wgt = np.where(cg, 0.0, 1.0 / (noise[gi] ** 2 + (relative_noise * wmag[:, None]) ** 2))
        try:
            x, cov, _ = fuse(normal, directions[gi], y, wgt)
        except np.linalg.LinAlgError:
            raise GfoptError(
                "the readings of some sample do not determine w, wdot (singular normal matrix: "
                "too many clipped readings?)",
                where=f"estimator fusion, recording {recording.source}",
            ) from None
        info["gyro_readings_clipped"] = int(cg.sum())
        info["samples_with_clipped_gyro"] = int(cg.any(axis=1).sum())
    else:
        import jax.numpy as jnp

        from gfopt.estimate._filter import rate_filter

        dt = np.concatenate([[0.0], np.diff(t)])
        rest = at_rest(a, noise[ai], ca)
        info["samples_at_rest"] = int(rest.sum())
        P0 = np.diag([INITIAL_STD[0] ** 2] * 3 + [INITIAL_STD[1] ** 2] * 3)
        xs, Ps, _, ll = rate_filter(
            jnp.asarray(normal.gamma), jnp.asarray(normal.beta), jnp.asarray(normal.c),
            jnp.asarray(dt), float(q_jerk), float(tau_w), float(tau_wdot),
            jnp.asarray(rest / REST_STD**2), jnp.zeros(6), jnp.asarray(P0),
        )  # fmt: skip
        x, cov = np.asarray(xs), np.asarray(Ps)
        info["log_likelihood"] = float(ll)
        info["q_jerk"] = float(q_jerk)
        info["tau_w_s"], info["tau_wdot_s"] = float(tau_w), float(tau_wdot)
    bad = ~np.all(np.isfinite(x), axis=1) | ~np.all(np.isfinite(cov.reshape(len(x), -1)), axis=1)
    if bad.any():
        raise GfoptError(
            f"the {estimator} gave non-finite values from sample {int(np.argmax(bad))} on "
            f"({int(bad.sum())} samples); nothing written",
            where=f"estimator {estimator}, recording {recording.source}",
        )
    v = np.concatenate([x[:, 3:], _q(x[:, :3])], axis=1)
    p = recover_p(normal, v)
    from gfopt.estimate._fusion import v_and_D

    _, D = v_and_D(x)
    L = np.einsum("tij,tjk->tik", normal.gpp_inv, normal.gpv)
    LD = np.einsum("tij,tjk->tik", L, D)
    cov_p = normal.gpp_inv + np.einsum("tij,tjk,tlk->til", LD, cov, LD)
    sd = np.sqrt(np.maximum(np.diagonal(cov, axis1=1, axis2=2), 0.0))
    info.update({
        "samples": T,
        "accelerometer_readings_clipped": int(ca.sum()),
        "relative_noise": float(relative_noise),
        "noise_std": {layout.ids[i]: float(noise[i]) for i in used},
    })  # fmt: skip
    return Estimates(
        sample=np.arange(T), t=t, w=x[:, :3], wdot=x[:, 3:], p=p,
        w_sigma=sd[:, :3], wdot_sigma=sd[:, 3:],
        p_sigma=np.sqrt(np.maximum(np.diagonal(cov_p, axis1=1, axis2=2), 0.0)),
        estimator=estimator, use_gyros=bool(len(gi)), info=info,
    )  # fmt: skip


def _q(w):
    x, y, z = w[:, 0], w[:, 1], w[:, 2]
    return np.stack([x * x, y * y, z * z, x * y, x * z, y * z], axis=1)
