"""Maximum-likelihood fusion of gyros and accelerometers, one sample at a time.

After Skog, Nilsson, Handel & Nehorai, "Inertial sensor arrays, maximum
likelihood, and Cramer-Rao bound", IEEE TSP 64(16), 2016.  Unknowns of sample
``k``: ``w``, ``wdot``, ``p``.  Gyro element ``g`` reads ``theta_g^T w``;
accelerometer element ``e`` reads ``J_e [wdot; p] + K_e q(w)``; the noise is
Gaussian, independent, of std ``sigma`` per reading.  The negative
log-likelihood, with ``p`` eliminated exactly (:mod:`gfopt.estimate._normal`),

    L(w, wdot) = c - 2 beta^T v + v^T Gamma v + sum_g (theta_g^T w - y_g)^2 / sigma_g^2,
    v = [wdot; q(w)],

is minimised by Gauss-Newton from ``w`` = the least-squares gyro rate (every
gyro, clipped ones too: a clipped gyro still gives the sign) and ``wdot = 0``.
A clipped gyro reading carries weight 0, so where a gyro axis clips its rate
comes from the centripetal terms alone (sign from the clipped reading, which
is the start point).  The covariance is the inverse of the Gauss-Newton
normal matrix at the optimum (the Cramer-Rao bound of the sample, evaluated
at the estimate).  Everything is vectorised over samples (NumPy).
"""

from __future__ import annotations

import numpy as np

from gfopt.estimate._normal import ReducedNormal

__all__ = ["fuse"]


def _dq_dw(w: np.ndarray) -> np.ndarray:
    """``dq/dw`` ``(T, 6, 3)``."""
    x, y, z = w[:, 0], w[:, 1], w[:, 2]
    o = np.zeros_like(x)
    return np.stack(
        [
            np.stack([2 * x, o, o], -1),
            np.stack([o, 2 * y, o], -1),
            np.stack([o, o, 2 * z], -1),
            np.stack([y, x, o], -1),
            np.stack([z, o, x], -1),
            np.stack([o, z, y], -1),
        ],
        axis=1,
    )


def q_of(w: np.ndarray) -> np.ndarray:
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    return np.stack([x * x, y * y, z * z, x * y, x * z, y * z], axis=-1)


def v_and_D(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``v = [wdot; q(w)]`` ``(T, 9)`` and ``dv/dx`` ``(T, 9, 6)`` for states ``(T, 6)``."""
    T = x.shape[0]
    v = np.concatenate([x[:, 3:], q_of(x[:, :3])], axis=1)
    D = np.zeros((T, 9, 6))
    D[:, 0, 3] = D[:, 1, 4] = D[:, 2, 5] = 1.0
    D[:, 3:, :3] = _dq_dw(x[:, :3])
    return v, D


def fuse(
    normal: ReducedNormal, gyro_directions, gyro_readings, gyro_weights, *, iterations: int = 8
):
    """Per-sample ML estimate of ``x = [w; wdot]`` and its covariance.

    Args:
        normal: the accelerometers' reduced normal equations (T samples).
        gyro_directions: ``(Ng, 3)`` as-built gyro directions.
        gyro_readings: ``(T, Ng)`` corrected gyro readings, rad/s.
        gyro_weights: ``(T, Ng)`` ``1 / sigma^2``, 0 for a clipped reading.
        iterations: Gauss-Newton iterations.

    Returns:
        ``(x, cov, cost)``: ``(T, 6)``, ``(T, 6, 6)``, ``(T,)`` the minimised
        negative log-likelihood (twice it, without constants).
    """
    th = np.asarray(gyro_directions, dtype=np.float64)
    y = np.asarray(gyro_readings, dtype=np.float64)
    wg = np.asarray(gyro_weights, dtype=np.float64)
    Hg = np.einsum("tn,ni,nj->tij", wg, th, th, optimize=True)
    hg = (wg * y) @ th
    # Start: least squares over every gyro, clipped ones included (they give the sign).
    ones = np.ones_like(wg)
    H1 = np.einsum("tn,ni,nj->tij", ones, th, th, optimize=True)
    w0 = np.linalg.solve(H1, (y @ th)[..., None])[..., 0]
    T = y.shape[0]
    x = np.concatenate([w0, np.zeros((T, 3))], axis=1)
    G, b = normal.gamma, normal.beta
    for _ in range(iterations):
        v, D = v_and_D(x)
        A = np.einsum("tki,tkl,tlj->tij", D, G, D, optimize=True)
        A[:, :3, :3] += Hg
        g = np.einsum("tki,tk->ti", D, b - np.einsum("tij,tj->ti", G, v))
        g[:, :3] -= np.einsum("tij,tj->ti", Hg, x[:, :3]) - hg
        x = x + np.linalg.solve(A, g[..., None])[..., 0]
    v, D = v_and_D(x)
    A = np.einsum("tki,tkl,tlj->tij", D, G, D, optimize=True)
    A[:, :3, :3] += Hg
    cov = np.linalg.inv(A)
    r = y @ th  # unused weight-free term kept out; cost from the weighted parts only
    del r
    res_g = np.einsum("ni,ti->tn", th, x[:, :3]) - y
    cost = (
        normal.c
        - 2 * np.einsum("ti,ti->t", b, v)
        + np.einsum("ti,tij,tj->t", v, G, v)
        + np.sum(wg * res_g**2, axis=1)
    )
    return x, 0.5 * (cov + np.swapaxes(cov, 1, 2)), cost
