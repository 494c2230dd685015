"""Batched multistart local search: augmented Lagrangian around optimistix BFGS.

For one design ``(x, slots, axes)`` the decoupling rows ``c(x)`` of the
coupling matrix must vanish.  The augmented Lagrangian

    L(x; lam, mu) = f(x) + lam . c(x) + (mu / 2) |c(x)|^2 + gauge(x)

is minimised by BFGS (:func:`optimistix.minimise`) for a fixed number of
outer rounds, with the first-order multiplier update ``lam += mu c`` and
``mu`` grown geometrically (capped).  One compiled function solves a whole
batch of starts (``jax.vmap``); it is built once per problem shape, settings
and batch size and cached.  There are no host callbacks inside, so the same
code runs on an accelerator.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from gfopt.search._cache import PersistentJit
from gfopt.search._model import DesignSpace
from gfopt.search._problem import SearchProblem

__all__ = [
    "EXPLORE",
    "MU0",
    "POLISH",
    "Settings",
    "Solved",
    "batch_solver",
    "random_starts",
]


class Settings(NamedTuple):
    """Augmented-Lagrangian settings: outer rounds, BFGS steps per round, growth of mu, BFGS tolerance."""

    rounds: int
    steps: int
    growth: float
    tol: float


#: Exploration is cheap and rough; the polish, run on a few designs, is long
#: and tight and leaves the KKT Newton steps (:mod:`gfopt.search._polish`)
#: little to do.
EXPLORE = Settings(rounds=6, steps=120, growth=8.0, tol=1e-9)
POLISH = Settings(rounds=10, steps=400, growth=6.0, tol=1e-13)
#: The penalty weight mu every solve starts from, and its cap.
MU0 = 10.0
MU_MAX = 1e9


class Solved(NamedTuple):
    """A batch of local solutions (a JAX pytree; leading axis: the batch).

    ``x`` is (b, p), ``lam`` (b, m), the rest (b,).  ``violation`` is the
    largest absolute entry of the coupling rows that must vanish (0 without
    decoupling); a solve that broke down scores ``inf`` in ``objective`` and
    ``violation``.  A NamedTuple rather than an equinox Module: a run whose
    solvers come from the cache (:class:`gfopt.search._cache.PersistentJit`)
    then imports neither equinox nor optimistix, a second of a warm run.
    """

    x: jax.Array
    lam: jax.Array
    mu: jax.Array
    objective: jax.Array
    violation: jax.Array
    gdop: jax.Array
    kappa: jax.Array


def batch_solver(problem: SearchProblem, settings: Settings = EXPLORE):
    """A jitted batched solver.

    ``(x (B,P), slots (B,n), axes (B,n), weight (B,), lam (B,m), mu (B,)) -> Solved``.
    """
    return _batch_solver(dataclasses.replace(problem, weight=0.0), Settings(*settings))


@functools.cache
def _batch_solver(problem: SearchProblem, settings: Settings):
    space = DesignSpace(problem)
    constrained = problem.coupling_rows[1] > problem.coupling_rows[0]
    n_rounds = settings.rounds if constrained else 2

    def merit(x, args):
        slots, axes, weight, lam, mu = args
        f, c = space.objective(x, slots, axes, weight)
        return f + jnp.dot(lam, c) + 0.5 * mu * jnp.dot(c, c) + space.gauge(x)

    def finish(x, slots, axes, weight, lam, mu):
        f, c = space.objective(x, slots, axes, weight)
        g, k = space.figures(x, slots, axes)
        viol = jnp.max(jnp.abs(c)) if constrained else jnp.zeros((), x.dtype)
        bad = ~(jnp.isfinite(f) & jnp.isfinite(viol) & jnp.isfinite(g))
        inf = jnp.asarray(jnp.inf, x.dtype)
        return Solved(x, lam, mu, jnp.where(bad, inf, f), jnp.where(bad, inf, viol), g, k)

    def solve_one(x0, slots, axes, weight, lam0, mu0):
        import optimistix as optx  # only while tracing: a cached solver needs no optimistix

        solver = optx.BFGS(rtol=settings.tol, atol=settings.tol)

        def round_(carry, _):
            x, lam, mu = carry
            args = (slots, axes, weight, lam, mu)
            sol = optx.minimise(merit, solver, x, args, max_steps=settings.steps, throw=False)
            x = jnp.where(jnp.all(jnp.isfinite(sol.value)), sol.value, x)
            if constrained:
                _, c = space.objective(x, slots, axes, weight)
                lam = lam + mu * c
                mu = jnp.minimum(mu * settings.growth, MU_MAX)
            return (x, lam, mu), None

        (x, lam, mu), _ = jax.lax.scan(round_, (x0, lam0, mu0), None, length=n_rounds)
        return finish(x, slots, axes, weight, lam, mu)

    key = (problem, settings)
    if space.n_params == 0:
        return PersistentJit("finish", jax.vmap(finish), key, Solved)
    return PersistentJit("solve", jax.vmap(solve_one), key, Solved)


@functools.cache
def _starts_fn(problem: SearchProblem, count: int):
    space = DesignSpace(problem)
    return jax.jit(lambda key: space.random_starts(key, count))


def random_starts(problem: SearchProblem, key, count: int):
    """``count`` random designs (jitted once per problem shape and count)."""
    return _starts_fn(dataclasses.replace(problem, weight=0.0), count)(key)
