"""Gyro-free rate filter: an iterated extended Kalman filter and RTS smoother over time.

State ``x_k = [w_k; wdot_k]`` (rad/s, rad/s^2), board axes.  Process: constant
angular acceleration driven by white angular jerk of power spectral density
``q_jerk`` (rad^2/s^5),

    x_{k+1} = F x_k + noise,  F = [[e^(-dt/tau_w) I, dt I], [0, e^(-dt/tau_wdot) I]],
    Q = q_jerk [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]],

with ``dt`` the actual time between samples (a dropped packet widens it).
The decays (time constants ``tau_w``, ``tau_wdot``, seconds) are a weak pull
towards rest: at ``w = 0`` the readings carry no information on ``w`` (the
centripetal terms are quadratic), and without it the rate would random-walk
through a static pose.
Measurement: all accelerometer readings of the sample with ``p`` eliminated
(:mod:`gfopt.estimate._normal`): misfit ``c - 2 beta^T v + v^T Gamma v`` with
``v = [wdot; q(w)]``.  Each update is a Gauss-Newton minimisation of that
misfit plus the prior ``|x - x_pred|^2_{P_pred^-1}`` (an iterated EKF), in
information form, so a step costs a few 6 x 6 and 9 x 9 products whatever
the number of elements.  A Rauch-Tung-Striebel pass then smooths it.

Where the accelerometers show the board at rest (every reading within a few
noise stds of its mean over a short window), a zero-rate pseudo-reading
``w = 0`` is added (a zero-rate update): without it the rate, which the
readings do not see near ``w = 0``, would wander through every static pose.

The readings see ``w`` only through ``q(w)``, which is even in ``w``; the
sign comes from ``wdot``, which they see linearly, integrated from the first
sample, where the board is taken to be at rest (``w_0 = 0``), and from the
continuity the process model imposes.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

__all__ = ["rate_filter"]


def _dq_dw(w):
    x, y, z = w[0], w[1], w[2]
    o = jnp.zeros_like(x)
    return jnp.stack(
        [
            jnp.stack([2 * x, o, o]),
            jnp.stack([o, 2 * y, o]),
            jnp.stack([o, o, 2 * z]),
            jnp.stack([y, x, o]),
            jnp.stack([z, o, x]),
            jnp.stack([o, z, y]),
        ]
    )


def _q(w):
    x, y, z = w[0], w[1], w[2]
    return jnp.stack([x * x, y * y, z * z, x * y, x * z, y * z])


def _v_and_D(x):
    """``v = [wdot; q(w)]`` and ``dv/dx`` (9 x 6) at state ``x = [w; wdot]``."""
    w, wd = x[:3], x[3:]
    v = jnp.concatenate([wd, _q(w)])
    D = jnp.zeros((9, 6), dtype=x.dtype)
    D = D.at[:3, 3:].set(jnp.eye(3, dtype=x.dtype))
    D = D.at[3:, :3].set(_dq_dw(w))
    return v, D


def _transition(dt, q_jerk, tau_w, tau_wdot):
    eye = jnp.eye(3, dtype=dt.dtype)
    F = jnp.block(
        [
            [jnp.exp(-dt / tau_w) * eye, dt * eye],
            [jnp.zeros_like(eye), jnp.exp(-dt / tau_wdot) * eye],
        ]
    )
    Q = q_jerk * jnp.block([[dt**3 / 3 * eye, dt**2 / 2 * eye], [dt**2 / 2 * eye, dt * eye]])
    return F, Q


@partial(jax.jit, static_argnames=("iterations",))
def rate_filter(gamma, beta, c, dt, q_jerk, tau_w, tau_wdot, rest, x0, P0, iterations=4):
    """Filter and smooth; see the module docstring.

    Args:
        gamma, beta, c: ``(T, 9, 9)``, ``(T, 9)``, ``(T,)`` reduced normal equations.
        dt: ``(T,)`` time since the previous sample (``dt[0]`` unused).
        q_jerk: angular-jerk PSD, rad^2/s^5.
        rest: ``(T,)`` weight ``1 / sigma^2`` (s^2/rad^2) of a zero-rate
            pseudo-reading ``w = 0`` at samples the accelerometers show at rest
            (0 elsewhere).
        tau_w, tau_wdot: time constants (s) of the weak pull of ``w`` and ``wdot``
            towards zero (``inf``: none).
        x0, P0: ``(6,)`` and ``(6, 6)``: state and covariance at sample 0, before its reading.
        iterations: Gauss-Newton iterations per update.

    Returns:
        ``(x_s, P_s, x_f, loglik)``: smoothed states ``(T, 6)`` and covariances
        ``(T, 6, 6)``, filtered states ``(T, 6)``, and the Laplace approximation of
        the log-likelihood of the readings under the model (the sum over samples
        of ``log p(a_k | a_0..a_{k-1})`` up to a constant), by which ``q_jerk``
        is chosen without any reference.
    """
    eye6 = jnp.eye(6, dtype=gamma.dtype)

    def update(x_pred, P_pred, G, b, ck, r):
        Lam = jnp.linalg.inv(P_pred)
        Lam = 0.5 * (Lam + Lam.T)
        Z = jnp.zeros((6, 6), dtype=G.dtype).at[:3, :3].set(r * jnp.eye(3, dtype=G.dtype))

        def gn(xi, _):
            v, D = _v_and_D(xi)
            A = D.T @ G @ D + Lam + Z
            g = D.T @ (b - G @ v) - Lam @ (xi - x_pred) - Z @ xi
            return xi + jnp.linalg.solve(A, g), None

        xi, _ = jax.lax.scan(gn, x_pred, None, length=iterations)
        v, D = _v_and_D(xi)
        A = D.T @ G @ D + Lam + Z
        P = jnp.linalg.inv(A)
        P = 0.5 * (P + P.T)
        d = xi - x_pred
        misfit = ck - 2.0 * b @ v + v @ G @ v + xi @ Z @ xi
        _, logdet_A = jnp.linalg.slogdet(A)
        _, logdet_L = jnp.linalg.slogdet(Lam)
        ll = -0.5 * (misfit + d @ Lam @ d) + 0.5 * (logdet_L - logdet_A)
        return xi, P, ll

    x_first, P_first, ll0 = update(x0, P0, gamma[0], beta[0], c[0], rest[0])

    def forward(carry, k):
        x, P = carry
        F, Q = _transition(dt[k], q_jerk, tau_w, tau_wdot)
        x_pred = F @ x
        P_pred = F @ P @ F.T + Q
        P_pred = 0.5 * (P_pred + P_pred.T)
        xn, Pn, ll = update(x_pred, P_pred, gamma[k], beta[k], c[k], rest[k])
        return (xn, Pn), (x_pred, P_pred, xn, Pn, ll)

    T = gamma.shape[0]
    _, (xp, Pp, xf, Pf, ll) = jax.lax.scan(forward, (x_first, P_first), jnp.arange(1, T))
    xf = jnp.concatenate([x_first[None], xf])
    Pf = jnp.concatenate([P_first[None], Pf])

    def backward(carry, k):
        xs_next, Ps_next = carry
        F, _ = _transition(dt[k + 1], q_jerk, tau_w, tau_wdot)
        Gk = Pf[k] @ F.T @ jnp.linalg.inv(Pp[k])  # Pp[k] is the prediction for sample k + 1
        xs = xf[k] + Gk @ (xs_next - xp[k])
        Ps = Pf[k] + Gk @ (Ps_next - Pp[k]) @ Gk.T
        Ps = 0.5 * (Ps + Ps.T)
        return (xs, Ps), (xs, Ps)

    _, (xs, Ps) = jax.lax.scan(backward, (xf[-1], Pf[-1]), jnp.arange(T - 2, -1, -1))
    xs = jnp.concatenate([xs[::-1], xf[-1:]])
    Ps = jnp.concatenate([Ps[::-1], Pf[-1:]])
    del eye6
    return xs, Ps, xf, ll0 + jnp.sum(ll)
