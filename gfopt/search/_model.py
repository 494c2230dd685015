"""Differentiable parameterisation of a design and its objective (JAX).

A *design* is a flat parameter vector ``x`` plus two integer arrays that stay
fixed during one local solve: ``slots`` (the mount slot of each unit) and
``axes`` (for ``--aligned``: the body axis of each element, or the index of
each chip's axis-aligned rotation).  Positions follow the mount's slot map
(:mod:`gfopt.search._mounts`); a free direction is ``v / |v|`` for ``v`` in
R^3; a chip's rotation is the unit quaternion ``q / |q|``.  The scale of
``v`` and ``q`` is a gauge freedom; a small penalty on ``(|v|^2 - 1)^2``
keeps it near 1 without moving any minimiser.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from gfopt.geometry import coupling_matrix, information_matrix, regression_matrix
from gfopt.rotations import matrix_to_quaternion, quaternion_to_matrix
from gfopt.search._mounts import AXES, MOUNTS, proper_axis_rotations
from gfopt.search._problem import SearchProblem

__all__ = ["DesignSpace"]

#: Weight of the gauge penalty on |v| and |q|.
GAUGE_WEIGHT = 1e-2
#: Ridge added to J^T J inside objectives so that a degenerate start yields a
#: large finite value rather than NaN; far below any reported digit.
RIDGE = 1e-12


@dataclasses.dataclass(frozen=True)
class DesignSpace:
    """Maps parameters to geometry and scores it, for one :class:`SearchProblem`."""

    problem: SearchProblem

    # -- shapes -----------------------------------------------------------------
    @property
    def n_free(self) -> int:
        return MOUNTS[self.problem.mount].n_free

    @property
    def n_direction_params(self) -> int:
        if self.problem.aligned:
            return 0
        return 4 if self.problem.triaxial else 3

    @property
    def n_params(self) -> int:
        return self.problem.n_units * (self.n_free + self.n_direction_params)

    # -- geometry ---------------------------------------------------------------
    def geometry(self, x, slots, axes):
        """``(positions (N,3), directions (N,3))`` of a design."""
        p = self.problem
        m = MOUNTS[p.mount]
        n, t = p.n_units, self.n_free
        base = jnp.asarray(m.base)[slots]
        centres = base
        if t:
            u = x[: n * t].reshape(n, t)
            tangents = jnp.asarray(m.tangents)[slots]
            centres = base + jnp.einsum("nk,nkd->nd", jnp.sin(u), tangents)
        rest = x[n * t :]
        if p.triaxial:
            if p.aligned:
                rot = jnp.asarray(proper_axis_rotations())[axes]
            else:
                rot = quaternion_to_matrix(rest.reshape(n, 4))
            positions = jnp.repeat(centres, 3, axis=0)
            directions = rot.reshape(3 * n, 3)
        else:
            positions = centres
            if p.aligned:
                directions = jnp.asarray(AXES)[axes]
            else:
                v = rest.reshape(n, 3)
                directions = v / jnp.linalg.norm(v, axis=-1, keepdims=True)
        return positions, directions

    def gauge(self, x):
        """The gauge penalty on the scale of the direction / quaternion parameters."""
        k = self.n_direction_params
        if not k:
            return jnp.zeros((), x.dtype)
        n, t = self.problem.n_units, self.n_free
        v = x[n * t :].reshape(n, k)
        return GAUGE_WEIGHT * jnp.sum((jnp.sum(v * v, axis=-1) - 1.0) ** 2)

    # -- scores -----------------------------------------------------------------
    def objective(self, x, slots, axes, weight=None):
        """``(objective, constraint residual)``: the differentiable part.

        `weight` (a traced scalar, default ``problem.weight``) is the weight of
        kappa in the ``weighted`` objective; passing it as data lets one
        compiled solver serve a whole Pareto sweep.  The residual is the rows
        of ``C = (J^T J)^-1 J^T K`` that must vanish (a single 0 without
        decoupling).
        """
        p = self.problem
        positions, directions = self.geometry(x, slots, axes)
        J = regression_matrix(positions, directions)
        info = information_matrix(J) + RIDGE * jnp.eye(6, dtype=J.dtype)
        if p.objective == "gdop":
            f = jnp.trace(jnp.linalg.inv(info))
        else:
            eig = jnp.linalg.eigvalsh(info)
            kappa = jnp.sqrt(eig[-1] / eig[0])
            if p.objective == "kappa":
                f = kappa
            else:
                gdop = jnp.sqrt(jnp.trace(jnp.linalg.inv(info)))
                f = gdop + (p.weight if weight is None else weight) * kappa
        lo, hi = p.coupling_rows
        if hi > lo:
            c = coupling_matrix(positions, directions)[lo:hi].ravel()
        else:
            c = jnp.zeros((1,), J.dtype)
        return f, c

    def figures(self, x, slots, axes):
        """``(gdop, kappa)`` of a design (not differentiated)."""
        positions, directions = self.geometry(x, slots, axes)
        eig = jnp.linalg.eigvalsh(information_matrix(regression_matrix(positions, directions)))
        return jnp.sqrt(jnp.sum(1.0 / eig)), jnp.sqrt(eig[-1] / eig[0])

    @property
    def n_constraints(self) -> int:
        lo, hi = self.problem.coupling_rows
        return max(1, 6 * (hi - lo))

    # -- starts -----------------------------------------------------------------
    def random_starts(self, key, count: int):
        """``count`` random designs: ``(x (B,P), slots (B,n), axes (B,n_axes))``."""
        p = self.problem
        m = MOUNTS[p.mount]
        n, t = p.n_units, self.n_free
        k_slot, k_u, k_dir, k_ax = jax.random.split(key, 4)
        if m.discrete:
            # Respect the capacity of points: a chip per point, three elements per point.
            cap = 1 if p.triaxial else 3
            pool = jnp.repeat(jnp.arange(m.n_slots), cap)
            keys = jax.random.split(k_slot, count)
            slots = jax.vmap(lambda k: jax.random.permutation(k, pool)[:n])(keys)
        else:
            slots = jax.random.randint(k_slot, (count, n), 0, m.n_slots)
        u = jax.random.uniform(k_u, (count, n * t), minval=-np.pi / 2, maxval=np.pi / 2)
        k = self.n_direction_params
        d = jax.random.normal(k_dir, (count, n * k))
        if k:
            d = d.reshape(count, n, k)
            d = (d / jnp.linalg.norm(d, axis=-1, keepdims=True)).reshape(count, n * k)
        x = jnp.concatenate([u, d], axis=1)
        n_axes_choices = 24 if p.triaxial else 3
        axes = jax.random.randint(k_ax, (count, n), 0, n_axes_choices)
        return x, slots.astype(jnp.int32), axes.astype(jnp.int32)

    def encode(self, positions: np.ndarray, directions: np.ndarray):
        """Parameters ``(x, slots, axes)`` for given element geometry (one unit per element).

        Each position is assigned to the slot whose set contains it (nearest
        base point among slots it lies in); ``u = arcsin`` of its tangent
        coordinates.  For chips, pass chip centres and ``(M, 3, 3)`` axes.
        """
        p = self.problem
        m = MOUNTS[p.mount]
        positions = np.asarray(positions, float)
        slots, us = [], []
        for r in positions:
            best, best_err, best_u = 0, np.inf, np.zeros(m.n_free)
            for s in range(m.n_slots):
                tan = m.tangents[s]
                coef = tan @ (r - m.base[s]) if m.n_free else np.zeros(0)
                coef_c = np.clip(coef, -1.0, 1.0)
                err = np.linalg.norm(m.base[s] + coef_c @ tan - r)
                if err < best_err - 1e-12:
                    best, best_err, best_u = s, err, np.arcsin(coef_c)
            slots.append(best)
            us.append(best_u)
        u = np.concatenate(us) if m.n_free else np.zeros(0)
        if p.aligned:
            d = np.zeros(0)
            if p.triaxial:
                rots = proper_axis_rotations()
                axes = [int(np.argmin([np.abs(R - a).sum() for R in rots])) for a in directions]
            else:
                axes = [int(np.argmax(np.abs(a))) for a in directions]
        else:
            axes = [0] * p.n_units
            if p.triaxial:
                d = np.concatenate([matrix_to_quaternion(a) for a in directions])
            else:
                d = np.asarray(directions, float).ravel()
        return (
            np.concatenate([u, d]).astype(np.float64),
            np.asarray(slots, np.int32),
            np.asarray(axes, np.int32),
        )
