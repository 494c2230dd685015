"""Estimators: from accelerometer readings to angular acceleration, angular rate and p.

With ``S = (J^T J)^-1 J^T`` and ``C = S K`` (both from :mod:`gfopt.geometry`,
which is their one home: this module never forms them itself), least
squares gives ``[wdot; p] = S a - C q(w)`` (eq 22).  ``S_w, C_w`` are rows
0-2 (angular), ``S_p, C_p`` rows 3-5 (linear).

``linear``
    The paper's non-recursive estimator: ``wdot = S_w a``, ``p = S_p a`` and
    ``w`` by the trapezoidal rule from ``w0``.  Exact only where the layout is
    decoupled (``C = 0`` in the rows used), so it refuses a coupled layout
    unless asked to ignore the coupling.

``recursive`` (:func:`recursive_rk4`; the definition the firmware shares)
    ``w_0 = w0``.  When sample ``k >= 1`` arrives, ``w_{k-1} -> w_k`` is ONE
    classical RK4 step of ``dw/dt = S_w a(t) - C_w q(w)`` over ``h = 1/rate``
    with ``a(t)`` linear between ``a_{k-1}`` and ``a_k`` (both midpoint stages
    use ``(a_{k-1} + a_k)/2``).  Then ``wdot_k = S_w a_k - C_w q(w_k)`` and
    ``p_k = S_p a_k - C_p q(w_k)``.  Sample 0 outputs ``w_0`` and ``wdot_0``,
    ``p_0`` from ``a_0``.  For ``C_w = 0`` this is the trapezoidal rule.

``augmented`` (:func:`augmented_filter`)
    Uses the centripetal terms to observe ``w`` itself, in the spirit of
    Skog, Nilsson, Handel & Nehorai (IEEE TSP 2016): the readings' component
    outside the range of ``J``, ``z = U^T a`` (``U``: orthonormal basis of
    the left null space of ``J``), depends on ``w`` alone,
    ``z = U^T K q(w) + noise``.  Each step predicts ``w`` by the RK4 step
    above, with variance grown by the noise of ``S_w a``, then runs
    Gauss-Newton on ``|z - U^T K q(w)|^2_{R^-1} + |w - w_pred|^2_{P^-1}``
    (an iterated extended Kalman update).  ``q(w) = q(-w)``, so the
    measurement alone fixes ``w`` only up to sign, and it carries no
    information at ``w = 0``; the prediction supplies both.  The layout must
    have ``N >= 9`` elements and ``U^T K dq/dw`` of rank 3 at a generic ``w``.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from gfopt.errors import GfoptError
from gfopt.geometry import (
    LayoutMetrics,
    analyse,
    centripetal_matrix,
    estimator_matrix,
    omega_products,
    regression_matrix,
)
from gfopt.layout import Layout
from gfopt.simulate import _HOMES
from gfopt.simulate._options import ESTIMATORS, check_estimator, check_positive

__all__ = ["ESTIMATORS", *_HOMES[__name__]]

#: Samples per iteration of the compiled sequential loops (measured: unrolling slows them down).
UNROLL = 1


@dataclasses.dataclass(frozen=True)
class Estimate:
    """Estimated motion at each sample (NumPy float64, SI units).

    Attributes:
        t: ``(T,)`` s.  wdot: ``(T, 3)`` rad/s^2.  w: ``(T, 3)`` rad/s.
        p: ``(T, 3)`` m/s^2, specific force at the body origin, body frame.
        estimator: the estimator that produced it (``auto`` resolved).
        w_cov: ``(T, 3, 3)`` the augmented filter's own covariance of ``w``
            (rad^2/s^2) after each update; ``None`` for the other estimators.
    """

    t: np.ndarray
    wdot: np.ndarray
    w: np.ndarray
    p: np.ndarray
    estimator: str
    w_cov: np.ndarray | None = None


def _matrices(layout: Layout) -> tuple[np.ndarray, np.ndarray, np.ndarray, LayoutMetrics]:
    """(J, K, S, metrics) from :mod:`gfopt.geometry`; `metrics` holds C and the coupling.

    :func:`gfopt.analyse` refuses a rank-deficient J (a one-line error naming
    what is not observed) before S is formed.
    """
    metrics = analyse(layout)
    positions = np.asarray(layout.positions, dtype=np.float64)
    directions = np.asarray(layout.directions, dtype=np.float64)
    J = regression_matrix(positions, directions)  # NumPy in, NumPy out: no compilation
    K = centripetal_matrix(positions, directions)
    return J, K, np.asarray(estimator_matrix(J)), metrics


def layout_matrices(layout: Layout) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(J, K, S, C) of `layout` as float64 NumPy arrays, from :mod:`gfopt.geometry`.

    Raises:
        RankDeficientError: J has rank below 6.
    """
    J, K, S, metrics = _matrices(layout)
    return J, K, S, np.asarray(metrics.coupling)


def estimator_matrices(layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """(S, C) of `layout` as float64 NumPy arrays ``(6, N)`` and ``(6, 6)``."""
    _, _, S, C = layout_matrices(layout)
    return S, C


def coupled_parts(layout: Layout) -> tuple[bool, bool]:
    """(angular coupled, linear coupled): whether rows 0-2 / 3-5 of C hold w terms.

    The decision of :func:`gfopt.analyse` (its tolerance, its label).
    """
    metrics = analyse(layout)
    return not metrics.decoupled_angular, not metrics.decoupled_linear


def _rk4_step(Sw_a0, Sw_am, Sw_a1, Cw, w, h):
    # C_w q(w) as a fused multiply-add: no BLAS call per step inside the scan.
    f = lambda u, w: u - jnp.sum(Cw * omega_products(w)[None, :], axis=1)
    k1 = f(Sw_a0, w)
    k2 = f(Sw_am, w + 0.5 * h * k1)
    k3 = f(Sw_am, w + 0.5 * h * k2)
    k4 = f(Sw_a1, w + h * k3)
    return w + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@jax.jit
def recursive_rk4(S, C, a, h, w0):
    """The shared recursive estimator (module docstring, ``recursive``).

    Args:
        S: ``(6, N)`` estimator matrix.  C: ``(6, 6)`` coupling matrix.
        a: ``(T, N)`` readings (m/s^2).  h: sampling period (s).
        w0: ``(3,)`` angular rate at sample 0.

    Returns:
        ``(wdot, w, p)``, each ``(T, 3)``.
    """
    a = jnp.asarray(a)
    u = a @ S.T  # (T, 6): S a at each sample
    uw = u[:, :3]
    Cw = C[:3]

    def step(w, k):
        w = _rk4_step(uw[k - 1], 0.5 * (uw[k - 1] + uw[k]), uw[k], Cw, w, h)
        return w, w

    w0 = jnp.asarray(w0, dtype=u.dtype)
    _, ws = jax.lax.scan(step, w0, jnp.arange(1, a.shape[0]), unroll=UNROLL)
    w = jnp.concatenate([w0[None], ws], axis=0)
    x = u - omega_products(w) @ C.T
    return x[:, :3], w, x[:, 3:]


def trapezoid_rate(wdot, h, w0):
    """``w_k = w0 + h * sum_j (wdot_{j-1} + wdot_j) / 2`` (cumulative trapezoidal rule, NumPy)."""
    wdot = np.asarray(wdot)
    w0 = np.asarray(w0, dtype=np.float64)
    inc = 0.5 * h * (wdot[1:] + wdot[:-1])
    return np.concatenate([w0[None], w0 + np.cumsum(inc, axis=0)], axis=0)


def _dq_dw(w):
    x, y, z = w[0], w[1], w[2]
    zero = jnp.zeros_like(x)
    return jnp.stack(
        [
            jnp.stack([2 * x, zero, zero]),
            jnp.stack([zero, 2 * y, zero]),
            jnp.stack([zero, zero, 2 * z]),
            jnp.stack([y, x, zero]),
            jnp.stack([z, zero, x]),
            jnp.stack([zero, z, y]),
        ]
    )


def _inv3(A):
    """Inverse of a 3 x 3 matrix by cofactors (no LAPACK call inside the scan)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    c10 = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    c11 = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    c12 = A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]
    c20 = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    c21 = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    c22 = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    adj = jnp.stack(
        [jnp.stack([c00, c10, c20]), jnp.stack([c01, c11, c21]), jnp.stack([c02, c12, c22])]
    )
    return adj / det


@partial(jax.jit, static_argnames=("iterations", "return_covariance"))
def augmented_filter(S, C, UK, U, R_inv, Q, a, h, w0, P0, iterations=3, return_covariance=False):
    """The augmented estimator (module docstring, ``augmented``).

    Args:
        S, C: estimator and coupling matrices.  UK: ``U^T K`` ``(N-6, 6)``.
        U: ``(N, N-6)`` orthonormal basis of the left null space of J.
        R_inv: ``(N-6, N-6)`` inverse noise covariance of ``U^T a``.
        Q: ``(3, 3)`` variance added to ``w`` per step by the noise of ``S_w a``.
        a: ``(T, N)`` readings.  h: period.  w0, P0: initial rate and its variance.
        return_covariance: also return the filter's covariance of ``w``.

    Returns:
        ``(wdot, w, p)``, each ``(T, 3)``, and with `return_covariance`
        ``P`` ``(T, 3, 3)``: ``P0`` at sample 0, then the covariance after each
        update (the inverse of the Gauss-Newton normal matrix at the estimate).
    """
    a = jnp.asarray(a)
    u = a @ S.T
    uw = u[:, :3]
    # Whiten once: R^-1 = W^T W, so the measurement is W z = W U^T K q(w) + unit noise.
    W = jnp.linalg.cholesky(R_inv).T
    UKw = W @ UK
    zw = (a @ U) @ W.T
    Cw = C[:3]

    def mm(A, B):  # small matrix products as fused multiply-adds (no BLAS call per step)
        return jnp.sum(A[:, :, None] * B[None, :, :], axis=1)

    def mv(A, x):
        return jnp.sum(A * x[None, :], axis=1)

    def step(carry, k):
        w, P = carry
        w_pred = _rk4_step(uw[k - 1], 0.5 * (uw[k - 1] + uw[k]), uw[k], Cw, w, h)
        P_inv = _inv3(P + Q)
        wi = w_pred
        for _ in range(iterations):  # Gauss-Newton on the MAP cost
            H = mm(UKw, _dq_dw(wi))
            r = zw[k] - mv(UKw, omega_products(wi))
            A = mm(H.T, H) + P_inv
            g = mv(H.T, r) - mv(P_inv, wi - w_pred)
            wi = wi + mv(_inv3(A), g)
        H = mm(UKw, _dq_dw(wi))
        P_new = _inv3(mm(H.T, H) + P_inv)
        P_new = 0.5 * (P_new + P_new.T)
        return (wi, P_new), (wi, P_new) if return_covariance else wi

    w0 = jnp.asarray(w0, dtype=u.dtype)
    P0 = jnp.asarray(P0)
    _, out = jax.lax.scan(step, (w0, P0), jnp.arange(1, a.shape[0]), unroll=UNROLL)
    ws = out[0] if return_covariance else out
    w = jnp.concatenate([w0[None], ws], axis=0)
    x = u - omega_products(w) @ C.T
    if return_covariance:
        return x[:, :3], w, x[:, 3:], jnp.concatenate([P0[None], out[1]], axis=0)
    return x[:, :3], w, x[:, 3:]


def augmented_observability(layout: Layout, seed: int = 0) -> tuple[bool, str]:
    """Whether the augmented estimator applies to `layout`, and why (or why not).

    It needs ``N >= 9`` (the readings outside the range of J, ``N - 6`` of
    them, must fix the three components of ``w``) and ``U^T K dq/dw`` of full
    column rank 3 at a generic ``w``.  ``rank [J K] = 12`` (N >= 12) means
    moreover that all six products q(w) are observed linearly.
    """
    J, K, _, _ = layout_matrices(layout)
    n = layout.n_sensors
    rank_jk = int(np.linalg.matrix_rank(np.hstack([J, K]), tol=1e-9 * np.abs(J).max()))
    if n < 9:
        return False, (
            f"{n} elements leave {n - 6} readings outside the range of J; "
            f"3 are needed to observe w (rank [J K] = {rank_jk})"
        )
    U = _left_null(J)
    w = np.random.default_rng(seed).normal(size=3)
    H = U.T @ K @ np.asarray(_dq_dw(jnp.asarray(w)))
    s = np.linalg.svd(H, compute_uv=False)
    # Relative to the size of the centripetal terms themselves, not to H: a
    # layout whose centripetal terms all lie in the range of J has H = rounding noise.
    tol = 1e-9 * np.linalg.norm(K @ np.asarray(_dq_dw(jnp.asarray(w))), 2)
    if s[-1] <= tol:
        return False, (
            f"the centripetal terms outside the range of J (U^T K dq/dw) have rank "
            f"{int(np.sum(s > tol))} < 3: w enters the readings only through C q(w)"
        )
    extra = "all of q(w) linearly" if rank_jk == 12 else f"{rank_jk - 6} combinations of q(w)"
    return True, f"rank [J K] = {rank_jk}: the centripetal terms observe {extra}"


def recursion_growth_rate(layout: Layout, w) -> np.ndarray:
    """Largest real part of the eigenvalues of ``A(w) = -C_w dq/dw`` at each rate ``(T, 3)``.

    A rate error ``e`` of the recursive estimator obeys ``e' = A(w) e`` to
    first order, so a positive value means errors grow (about ``exp(rate t)``)
    while the body turns at ``w``.  A decoupled angular part has ``A = 0``.
    For ``C_w q = (w_y w_z, w_x w_z, w_x w_y)`` (hm2017-a2), ``A`` is
    symmetric with zero trace, so it has a positive eigenvalue at every
    ``w != 0``: that recursion is unstable by structure.
    """
    _, _, _, C = layout_matrices(layout)
    w = np.atleast_2d(np.asarray(w, dtype=np.float64))
    dq = np.asarray(jax.vmap(_dq_dw)(jnp.asarray(w)))  # (T, 6, 3)
    A = -np.einsum("ij,tjk->tik", C[:3], dq)
    return np.max(np.linalg.eigvals(A).real, axis=1)


def _left_null(J: np.ndarray) -> np.ndarray:
    u, _, _ = np.linalg.svd(J, full_matrices=True)
    return u[:, J.shape[1] :]


def _default_noise_std(layout: Layout, rate_hz: float) -> np.ndarray:
    from gfopt.simulate._sensor import SensorModel

    return SensorModel.adxl345(odr_hz=rate_hz).noise_std(layout, rate_hz)


def _check_layout_in_metres(layout: Layout) -> None:
    if layout.length_unit != "m":
        raise GfoptError(
            f"layout is in {layout.length_unit!r} units; simulate in metres "
            "(layout.scaled_to(edge_m, 'm'))",
            where=f"layout {layout.name}",
        )


def _check_gyro_free(layout: Layout) -> None:
    """Refuse a layout with gyro elements (the table scenarios and these estimators have none)."""
    gyros = sum(k == "gyro" for k in getattr(layout, "kinds", ()))
    if gyros:
        raise GfoptError(
            f"has {gyros} gyro elements; the table scenarios and gfopt.simulate.estimate treat "
            "every element as an accelerometer: simulate it with the handheld scenario "
            "(simulate_handheld) and estimate with gfopt.estimate",
            where=f"layout {layout.name}",
        )


def _checked_readings(layout: Layout, readings) -> np.ndarray:
    """`readings` as a ``(T, N)`` finite float64 array, after checking its shape."""
    a = np.asarray(readings, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != layout.n_sensors or a.shape[0] < 1:
        raise GfoptError(
            f"readings have shape {a.shape}, expected (T, {layout.n_sensors})", where="readings"
        )
    if not np.all(np.isfinite(a)):
        raise GfoptError("readings contain non-finite values", where="readings")
    return a


def _augmented_inputs(layout: Layout, J, K, S, rate_hz: float, noise_std) -> dict:
    """The matrices :func:`augmented_filter` takes, for `layout` and the noise it weights by.

    Raises:
        GfoptError: the layout's centripetal terms cannot observe w.
    """
    ok, why = augmented_observability(layout)
    if not ok:
        raise GfoptError(
            f"cannot observe w from the centripetal terms: {why}",
            where=f"estimator augmented, layout {layout.name}",
        )
    h = 1.0 / rate_hz
    U = _left_null(J)
    sigma = (
        _default_noise_std(layout, rate_hz)
        if noise_std is None
        else np.broadcast_to(np.asarray(noise_std, dtype=np.float64), (layout.n_sensors,))
    )
    sigma = np.maximum(sigma, 1e-6)
    Sigma = np.diag(sigma**2)
    Q = h * h * (S[:3] @ Sigma @ S[:3].T)
    return {
        "UK": jnp.asarray(U.T @ K),
        "U": jnp.asarray(U),
        "R_inv": jnp.asarray(np.linalg.inv(U.T @ Sigma @ U)),
        "Q": jnp.asarray(Q),
        "P0": jnp.asarray(Q.copy()),
    }


def estimate(
    layout: Layout,
    readings,
    rate_hz: float,
    *,
    estimator: str = "auto",
    w0=(0.0, 0.0, 0.0),
    noise_std=None,
    ignore_coupling: bool = False,
    iterations: int = 3,
    calibration=None,
) -> Estimate:
    """Estimate ``wdot``, ``w`` and ``p`` from readings ``(T, N)`` in m/s^2.

    Args:
        layout: the nominal layout, in metres.
        readings: ``(T, N)`` accelerometer outputs in m/s^2, columns in
            layout order.
        rate_hz: sampling rate.
        estimator: one of :data:`ESTIMATORS`; ``auto`` is ``linear`` for a
            fully decoupled layout and ``recursive`` otherwise.
        w0: angular rate at the first sample (the paper starts at rest).
        noise_std: per-element noise std the augmented estimator weights by
            (default: ADXL345 datasheet noise at bandwidth ``rate_hz/2``).
        ignore_coupling: let ``linear`` run on a coupled layout (it then
            drops ``C q(w)``; used to show what that costs).
        iterations: Gauss-Newton iterations per sample (augmented).
        calibration: a :class:`gfopt.calibrate.Calibration` of the unit: the
            readings are corrected and the estimators use the as-built layout
            (``None``: the nominal layout, uncorrected readings).

    Returns:
        An :class:`Estimate`; for ``augmented`` its ``w_cov`` is the filter's
        own covariance of ``w`` at each sample.

    Raises:
        GfoptError: unknown estimator, bad rate or readings, a rank-deficient
            layout, a coupled layout for ``linear``, or a layout that cannot
            observe ``w`` for ``augmented``.
    """
    _check_layout_in_metres(layout)
    _check_gyro_free(layout)
    check_estimator(estimator)
    check_positive(rate_hz, "rate")
    if calibration is not None:
        if noise_std is None:  # the datasheet noise follows the nominal chip axes
            noise_std = _default_noise_std(layout, rate_hz)
        layout, readings = calibration.apply(layout, readings)
    a = _checked_readings(layout, readings)
    h = 1.0 / rate_hz
    w0 = jnp.asarray(np.broadcast_to(np.asarray(w0, dtype=np.float64), (3,)))
    J, K, S, metrics = _matrices(layout)
    C, label = np.asarray(metrics.coupling), metrics.coupling_label
    if estimator == "auto":
        estimator = "linear" if label == "none" else "recursive"
    t, w_cov = np.arange(a.shape[0]) * h, None
    if estimator == "linear":
        if label != "none" and not ignore_coupling:
            raise GfoptError(
                f"layout {layout.name} is coupled ({label} part holds w terms); "
                "the non-recursive estimator S a does not apply: use recursive",
                where="estimator linear",
            )
        x = a @ S.T
        wdot, w, p = x[:, :3], trapezoid_rate(x[:, :3], h, np.asarray(w0)), x[:, 3:]
    elif estimator == "recursive":
        wdot, w, p = recursive_rk4(jnp.asarray(S), jnp.asarray(C), a, h, w0)
    else:
        inputs = _augmented_inputs(layout, J, K, S, rate_hz, noise_std)
        wdot, w, p, w_cov = augmented_filter(
            jnp.asarray(S), jnp.asarray(C), inputs["UK"], inputs["U"], inputs["R_inv"],
            inputs["Q"], a, h, w0, inputs["P0"], iterations=iterations, return_covariance=True,
        )  # fmt: skip
        w_cov = np.asarray(w_cov)
    wdot, w, p = (np.asarray(v) for v in (wdot, w, p))
    return Estimate(t=t, wdot=wdot, w=w, p=p, estimator=estimator, w_cov=w_cov)
