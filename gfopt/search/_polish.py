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

from gfopt.search._cache import PersistentJit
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
            return objective(y, slots, axes, weight) + jnp.dot(
                lam, constraint(y, slots, axes, weight)
            )

        H = jax.hessian(lagrangian)(x)
        n, m = x.shape[0], c.shape[0]
        kkt = jnp.block([[H, A.T], [A, jnp.zeros((m, m), x.dtype)]])
        return x + jnp.linalg.lstsq(kkt, -jnp.concatenate([g, c]))[0][:n]

    return jax.jit(step)


def _better(f, v, best_f, best_v):
    """``(max(v, 1e-14), f) < (max(best_v, 1e-14), best_f)``, lexicographically."""
    r, best_r = jnp.maximum(v, 1e-14), jnp.maximum(best_v, 1e-14)
    return (r < best_r) | ((r == best_r) & (f < best_f))


@functools.cache
def _refiner(problem: SearchProblem, steps: int):
    step = _kkt_step(problem)
    score = _scorer(problem)

    def refine(x, slots, axes, weight):
        s0 = score(x, slots, axes, weight)
        f0 = s0.objective
        ceiling = f0 + 1e-3 * jnp.abs(f0) + 1e-9

        def body(carry, _):
            y, alive, best_x, best_f, best_v = carry
            y_new = step(y, slots, axes, weight)
            alive = alive & jnp.all(jnp.isfinite(y_new))
            s = score(y_new, slots, axes, weight)
            take = (
                alive & (s.objective <= ceiling) & _better(s.objective, s.violation, best_f, best_v)
            )
            best = (
                jnp.where(take, y_new, best_x),
                jnp.where(take, s.objective, best_f),
                jnp.where(take, s.violation, best_v),
            )
            return (jnp.where(alive, y_new, y), alive) + best, None

        init = (x, jnp.array(True), x, f0, s0.violation)
        (_, _, best_x, _, _), _ = jax.lax.scan(body, init, None, length=steps)
        return (best_x, *score(best_x, slots, axes, weight))

    # One design per call: under vmap the batched least-squares solves (LAPACK
    # through XLA's thread pool) inside the scan deadlocked on two cores.
    return PersistentJit("refine", refine, (problem, steps))


def kkt_refine(problem: SearchProblem, x, slots, axes, weight=None, *, steps: int = 10):
    """Newton-refine a batch of designs (leading axis); return the best iterates and their Score.

    For each design, iterates are ranked by residual (floored at 1e-14), then
    objective; one whose objective rose by more than 1e-3 (relative) is
    rejected, and the first non-finite iterate ends that design's steps.  The
    design itself is kept where no iterate is better.  One compiled call
    (all the steps and the choice) refines each design.
    """
    space = DesignSpace(problem)
    weight = jnp.asarray(problem.weight if weight is None else weight, jnp.float64)
    base = dataclasses.replace(problem, weight=0.0)
    x, slots, axes = jnp.asarray(x), jnp.asarray(slots), jnp.asarray(axes)
    if space.n_params == 0:
        best, figures = x, jax.vmap(_scorer(base), in_axes=(0, 0, 0, None))(x, slots, axes, weight)
    else:
        refine = _refiner(base, steps)
        outs = [refine(x[i], slots[i], axes[i], weight) for i in range(x.shape[0])]
        best, *figures = (jnp.stack(v) for v in zip(*outs))
    return np.asarray(best), Score(*(np.asarray(v) for v in figures))
