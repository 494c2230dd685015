"""The accelerometer part of the rigid-body model as per-sample normal equations.

An accelerometer element ``e`` at position ``r_e`` with sensing direction
``theta_e`` reads ``a_e = J_e [wdot; p] + K_e q(w) + noise`` with ``J`` and
``K`` from :mod:`gfopt.geometry`.  With ``u = [wdot; p; q]`` (12 numbers) and
row ``x_e = [J_e, K_e]``, the weighted misfit of sample ``k`` (weights
``1/sigma_e^2``, 0 for a clipped or missing reading) is

    c_k - 2 b_k^T u + u^T G_k u,   G_k = sum_e x_e x_e^T / sigma_e^2,
                                   b_k = sum_e x_e a_ek / sigma_e^2.

``p`` enters linearly and has no prior, so it is eliminated exactly (Schur
complement of its 3 x 3 block): what remains is a quadratic form in
``v = [wdot; q(w)]`` (9 numbers), ``Gamma_k``, ``beta_k``, ``c_k``.  These are
formed once, vectorised over all samples, so a filter step only handles 9 x 9
matrices whatever the number of elements.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gfopt.geometry import centripetal_matrix, regression_matrix

__all__ = ["ReducedNormal", "recover_p", "reduced_normal"]

_P = slice(3, 6)
_V = np.r_[0:3, 6:12]


@dataclasses.dataclass(frozen=True)
class ReducedNormal:
    """Normal equations of every sample with ``p`` eliminated.

    Attributes:
        gamma: ``(T, 9, 9)``.  beta: ``(T, 9)``.  c: ``(T,)`` misfit at ``v = 0``.
        gpp_inv: ``(T, 3, 3)`` inverse of the p block.  gpv: ``(T, 3, 9)``.
        bp: ``(T, 3)``: ``p = gpp_inv (bp - gpv v)`` at a given ``v``.
        dof: ``(T,)`` number of readings used minus 3 (those that fix p).
    """

    gamma: np.ndarray
    beta: np.ndarray
    c: np.ndarray
    gpp_inv: np.ndarray
    gpv: np.ndarray
    bp: np.ndarray
    dof: np.ndarray


def reduced_normal(positions, directions, readings, weights) -> ReducedNormal:
    """:class:`ReducedNormal` for accelerometer readings ``(T, Na)`` and weights ``(T, Na)``.

    Args:
        positions, directions: ``(Na, 3)`` as-built element positions (m) and unit directions.
        readings: ``(T, Na)`` corrected readings, m/s^2 (anything where the weight is 0).
        weights: ``(T, Na)`` ``1 / sigma^2`` per reading, 0 where it is not used.
    """
    X = np.concatenate(
        [regression_matrix(positions, directions), centripetal_matrix(positions, directions)],
        axis=1,
    )  # (Na, 12): [wdot | p | q]

    wts = np.asarray(weights, dtype=np.float64)
    a = np.where(wts > 0, np.asarray(readings, dtype=np.float64), 0.0)
    G = np.einsum("tn,ni,nj->tij", wts, X, X, optimize=True)
    b = (wts * a) @ X
    c = np.sum(wts * a * a, axis=1)
    gpp = G[:, _P, _P]
    # A sample whose readings cannot fix p (fewer than 3 independent directions) gets
    # a tiny regularisation; its p then carries no information (gamma stays ~0 there).
    scale = np.maximum(np.trace(gpp, axis1=1, axis2=2), 1.0)
    gpp_inv = np.linalg.inv(gpp + 1e-12 * scale[:, None, None] * np.eye(3))
    gpv = G[:, _P][:, :, _V]
    gvv = G[:, _V][:, :, _V]
    gamma = gvv - np.einsum("tki,tkl,tlj->tij", gpv, gpp_inv, gpv, optimize=True)
    gamma = 0.5 * (gamma + np.swapaxes(gamma, 1, 2))
    bp = b[:, _P]
    beta = b[:, _V] - np.einsum("tki,tkl,tl->ti", gpv, gpp_inv, bp, optimize=True)
    c = c - np.einsum("tk,tkl,tl->t", bp, gpp_inv, bp, optimize=True)
    dof = np.sum(wts > 0, axis=1) - 3
    return ReducedNormal(gamma, beta, c, gpp_inv, gpv, bp, dof)


def recover_p(normal: ReducedNormal, v) -> np.ndarray:
    """``p`` ``(T, 3)`` that minimises the misfit at ``v = [wdot; q]`` ``(T, 9)``."""
    return np.einsum(
        "tij,tj->ti", normal.gpp_inv, normal.bp - np.einsum("tij,tj->ti", normal.gpv, v)
    )
