"""Polishing a local solution: Newton steps on the KKT system.

After the augmented Lagrangian has brought a design close to a constrained
minimiser ``x`` with multipliers ``lam``, Newton (SQP) steps on

    grad f(x) + A(x)^T lam = 0,    c(x) = 0,       A = dc/dx,

converge quadratically and drive the decoupling residual to rounding level.
The multiplier estimate is the least-squares one, the Hessian is that of the
Lagrangian, and the KKT matrix (rank-deficient: the 36 coupling entries are
not independent) is solved by least squares.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gfopt.search._model import DesignSpace
from gfopt.search._problem import SearchProblem

__all__ = ["Score", "kkt_refine", "scorer"]


class Score(NamedTuple):
    """The figures of one design: objective, largest coupling entry asked to vanish, GDOP, kappa."""

    objective: jax.Array
    violation: jax.Array
    gdop: jax.Array
    kappa: jax.Array


@functools.cache
def _scorer(problem: SearchProblem):
    space = DesignSpace(problem)
    lo, hi = problem.coupling_rows

    def score(x, slots, axes, weight):
        f, c = space.objective(x, slots, axes, weight)
        g, k = space.figures(x, slots, axes)
        viol = jnp.max(jnp.abs(c)) if hi > lo else jnp.zeros((), x.dtype)
        return Score(f, viol, g, k)

    return jax.jit(score)


def scorer(problem: SearchProblem):
    """A jitted ``(x, slots, axes, weight) -> Score`` for one design."""
    return _scorer(dataclasses.replace(problem, weight=0.0))


@functools.cache
def _kkt_step(problem: SearchProblem):
    space = DesignSpace(problem)
    constrained = problem.coupling_rows[1] > problem.coupling_rows[0]

    def objective(x, slots, axes, weight):
        return space.objective(x, slots, axes, weight)[0] + space.gauge(x)

    def constraint(x, slots, axes, weight):
        return space.objective(x, slots, axes, weight)[1]

    def step(x, slots, axes, weight):
        g = jax.grad(objective)(x, slots, axes, weight)
        if not constrained:
            H = jax.hessian(objective)(x, slots, axes, weight)
            return x + jnp.linalg.lstsq(H, -g)[0]
        c = constraint(x, slots, axes, weight)
        A = jax.jacfwd(constraint)(x, slots, axes, weight)
        lam = jnp.linalg.lstsq(A.T, -g)[0]

        def lagrangian(y):
            return objective(y, slots, axes, weight) + jnp.dot(lam, constraint(y, slots, axes, weight))

        H = jax.hessian(lagrangian)(x)
        n, m = x.shape[0], c.shape[0]
        kkt = jnp.block([[H, A.T], [A, jnp.zeros((m, m), x.dtype)]])
        return x + jnp.linalg.lstsq(kkt, -jnp.concatenate([g, c]))[0][:n]

    return jax.jit(step)


def kkt_refine(problem: SearchProblem, x, slots, axes, weight=None, *, steps: int = 10):
    """Newton-refine one design; return the best iterate (``x`` if none is better).

    Iterates are ranked by residual (floored at 1e-14), then objective; one
    whose objective rose by more than 1e-3 (relative) is rejected.
    """
    space = DesignSpace(problem)
    if space.n_params == 0:
        return np.asarray(x)
    weight = jnp.asarray(problem.weight if weight is None else weight, jnp.float64)
    step = _kkt_step(dataclasses.replace(problem, weight=0.0))
    fn = scorer(problem)

    def score(y):
        s = fn(y, slots, axes, weight)
        return float(s.objective), float(s.violation)

    f0, v0 = score(x)
    best = (x, f0, v0)
    y = jnp.asarray(x)
    for _ in range(steps):
        y = step(y, slots, axes, weight)
        if not bool(jnp.all(jnp.isfinite(y))):
            break
        f, v = score(y)
        if f > f0 + 1e-3 * abs(f0) + 1e-9:
            continue
        if (max(v, 1e-14), f) < (max(best[2], 1e-14), best[1]):
            best = (y, f, v)
    return np.asarray(best[0])
