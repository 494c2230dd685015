"""Strapdown navigation and the paper's eq (27) error prediction.

Attitude: ``R_k = R_{k-1} exp([phi_k x])`` with the two-sample rotation
vector ``phi_k = h (w_{k-1} + w_k)/2 + h^2/12 (w_{k-1} x w_k)`` (coning
correction).  Velocity and position: trapezoidal rule on the navigation-frame
acceleration ``R_k p_k + g_n``, ``g_n = (0, 0, -g)`` (z up).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from gfopt.simulate import _HOMES
from gfopt.simulate._truth import GRAVITY

__all__ = list(_HOMES[__name__])


@dataclasses.dataclass(frozen=True)
class Navigation:
    """Strapdown output: ``attitude (T,3,3)`` body-to-nav, ``velocity``, ``position`` ``(T,3)``."""

    attitude: np.ndarray
    velocity: np.ndarray
    position: np.ndarray


def _expm_skew(phi):
    theta2 = jnp.sum(phi * phi)
    theta = jnp.sqrt(theta2 + 1e-300)
    small = theta2 < 1e-12
    a = jnp.where(small, 1.0 - theta2 / 6.0, jnp.sin(theta) / theta)
    b = jnp.where(small, 0.5 - theta2 / 24.0, (1.0 - jnp.cos(theta)) / (theta2 + 1e-300))
    k = jnp.array(
        [[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]], dtype=phi.dtype
    )
    return jnp.eye(3, dtype=phi.dtype) + a * k + b * (k @ k)


@jax.jit
def _attitude(w, h, R0):
    def step(R, ws):
        w0, w1 = ws
        phi = 0.5 * h * (w0 + w1) + (h * h / 12.0) * jnp.cross(w0, w1)
        R = R @ _expm_skew(phi)
        return R, R

    _, Rs = jax.lax.scan(step, R0, (w[:-1], w[1:]))
    return jnp.concatenate([R0[None], Rs], axis=0)


def strapdown(
    w,
    p,
    rate_hz: float,
    *,
    attitude0=None,
    velocity0=(0.0, 0.0, 0.0),
    position0=(0.0, 0.0, 0.0),
    gravity: float = GRAVITY,
) -> Navigation:
    """Integrate body rate `w` and specific force `p` (``(T, 3)`` each) to attitude, velocity, position."""
    h = 1.0 / rate_hz
    w = jnp.asarray(w, dtype=jnp.float64)
    p = jnp.asarray(p, dtype=jnp.float64)
    R0 = jnp.eye(3) if attitude0 is None else jnp.asarray(attitude0, dtype=jnp.float64)
    R = _attitude(w, h, R0)
    acc = jnp.einsum("tij,tj->ti", R, p) + jnp.array([0.0, 0.0, -gravity])
    v0 = jnp.asarray(velocity0, dtype=jnp.float64)
    r0 = jnp.asarray(position0, dtype=jnp.float64)
    v = jnp.concatenate([v0[None], v0 + jnp.cumsum(0.5 * h * (acc[1:] + acc[:-1]), 0)], 0)
    r = jnp.concatenate([r0[None], r0 + jnp.cumsum(0.5 * h * (v[1:] + v[:-1]), 0)], 0)
    return Navigation(np.asarray(R), np.asarray(v), np.asarray(r))


def rotation_angle(R_est, R_true) -> np.ndarray:
    """Angle (rad) of the rotation ``R_true^T R_est`` at each sample."""
    D = np.einsum("tji,tjk->tik", np.asarray(R_true), np.asarray(R_est))
    c = np.clip((np.trace(D, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return np.arccos(c)


def predict_position_error(
    t,
    accel_bias=(0.0, 0.0, 0.0),
    rate_drift=(0.0, 0.0, 0.0),
    rate_drift_rate=(0.0, 0.0, 0.0),
    specific_force=(0.0, 0.0, GRAVITY),
) -> np.ndarray:
    """Position error ``(T, 3)`` of a stationary, level unit (eq 27, extended).

    ``dr = b t^2/2 + (d x f) t^3/6 + (beta x f) t^4/24`` with accelerometer
    bias `b` (m/s^2), angular-rate drift `d` (rad/s), an angular-acceleration
    bias `beta` (rad/s^2, the gyro-free unit's own error: its rate error grows
    as ``beta t``), and `f` the navigation-frame specific force at rest.  The
    paper writes ``[d x] [0, 0, -g]^T``: the same term in a z-down frame; here
    z is up and ``f = (0, 0, +g)``.  Small-angle, constant-attitude model.
    """
    t = np.asarray(t, dtype=np.float64)[:, None]
    b = np.asarray(accel_bias, dtype=np.float64)
    d = np.asarray(rate_drift, dtype=np.float64)
    beta = np.asarray(rate_drift_rate, dtype=np.float64)
    f = np.asarray(specific_force, dtype=np.float64)
    return 0.5 * b * t**2 + np.cross(d, f) * t**3 / 6.0 + np.cross(beta, f) * t**4 / 24.0
