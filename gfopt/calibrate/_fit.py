"""Maximum-likelihood calibration of a built unit from a recording alone.

Data.  Each segment of the recording is averaged over its samples (less
`trim_s` at each end).  Averaging is exact for the model below: within a
static pose the specific force is constant, and within a spin the rate is
constant, so every term but ``p(t)`` is constant and ``p`` enters linearly.

Model of the mean of element ``i`` in static pose ``k`` and in spin ``j``::

    abar_ki = g_i . (G u_k) + b_i
    abar_ji = g_i . (pbar_j + [w_j x]^2 r_i) + b_i,     w_j = |c_j| n_j

with ``g_i = (1 + s_i) theta_i``, ``theta_i = normalise(theta0_i + alpha_i u_i
+ beta_i v_i)`` (nominal direction tilted), ``r_i = r0_i + dr_{group(i)}``
(a group is a chip, or a lone element), ``u_k`` the unknown unit 'up'
direction of pose ``k`` (``G`` standard gravity), ``n_j`` the unknown body
axis of spin ``j``, ``pbar_j`` its unknown mean specific force (gravity
plus the centripetal force at the origin), and ``c_j`` the table's rate.

Noise.  Per-element white noise, its std estimated from the spread of the
samples within the static poses (pooled); the std of a segment mean is that
over ``sqrt(samples)``.  Residuals are weighted by it, so the cost is the
negative log-likelihood up to a constant.

Gauge.  A rotation of the whole frame (all ``g_i``, ``r_i``, ``u_k``,
``n_j``, ``pbar_j``) and a translation of all positions (absorbed by the
``pbar_j``) leave every mean unchanged.  The fit fixes them by two linear
conditions: ``sum_i theta0_i x theta_i = 0`` to first order (the frame is the
one that best aligns the estimated directions with the nominal ones) and
``sum_groups dr = 0`` (the mean of the group positions is nominal).  The
parameters are written as ``x = x0 + Z y`` with ``Z`` a basis of those
conditions' null space, so the fit is over ``y`` and is unique.

The lengths come from the table rates: only ``|w|^2 r`` is observed, so the
rates cannot be fitted together with the positions (scaling all rates by
``l`` and all positions by ``1/l^2`` changes nothing).  The fit takes the
commanded rates as exact; an error ``d`` in the table's rate scale gives a
position scale error ``2d``.

Solver.  Levenberg-Marquardt (the residual and its Jacobian one compiled
JAX function, the damped normal equations in NumPy) in two stages: the static poses
alone (bias, scale factor, directions, pose directions), then everything,
with each spin's axis started from the best of 600 axes tried on the
corrected means (and its mean specific force from linear least squares).  Covariance: the inverse Gauss-Newton matrix in ``y``,
mapped to the parameters, inflated by the reduced chi-square when it exceeds 1.
A parameter whose row of the map has a component along a null direction of
the Gauss-Newton matrix is reported as undetermined.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from gfopt.calibrate._calibration import (
    CALIBRATION_FORMAT,
    CALIBRATION_VERSION,
    Calibration,
    tilt_basis,
)
from gfopt.calibrate._recording import Recording
from gfopt.errors import FormatError, GfoptError
from gfopt.layout import Layout
from gfopt.units import G0

__all__ = [
    "MIN_POSES",
    "CalibrationFit",
    "SegmentMeans",
    "calibrate",
    "gauge_fixed_truth",
    "segment_means",
]

#: Static poses needed at the least (each element has 4 unknowns that the
#: poses determine; six poses put gravity near each face of the cube).
MIN_POSES = 6

#: Eigenvalues of the Gauss-Newton matrix below this (relative) count as zero:
#: directions the data do not fix at all, within rounding (e.g. the axis of a
#: spin whose centripetal pattern a change of the mean specific force absorbs).
RANK_TOL = 1e-13


@dataclasses.dataclass(frozen=True)
class SegmentMeans:
    """A recording reduced to segment means (static poses and spins).

    Attributes:
        static: ``(K, N)`` means of the static poses; static_count: ``(K,)`` samples.
        spin: ``(S, N)`` means of the spins; spin_count: ``(S,)``; spin_rate: ``(S,)`` rad/s.
        noise_std: ``(N,)`` per-sample noise std estimated from the static poses.
        static_segments, spin_segments: the segment numbers in the recording.
    """

    static: np.ndarray
    static_count: np.ndarray
    spin: np.ndarray
    spin_count: np.ndarray
    spin_rate: np.ndarray
    noise_std: np.ndarray
    static_segments: tuple[int, ...]
    spin_segments: tuple[int, ...]


def segment_means(recording: Recording, *, trim_s: float = 0.1) -> SegmentMeans:
    """Average each segment (less `trim_s` at both ends); estimate the noise.

    Raises:
        FormatError: fewer than :data:`MIN_POSES` static poses, a segment
            whose command changes, a segment of fewer than 3 samples.
    """
    where = recording.source
    static, static_n, spin, spin_n, rates, sids, jids = [], [], [], [], [], [], []
    spread, dof = np.zeros(recording.readings.shape[1]), 0
    for seg in np.unique(recording.segment[recording.segment >= 0]):
        idx = np.flatnonzero(recording.segment == seg)
        t = recording.t[idx]
        idx = idx[(t >= t[0] + trim_s - 1e-12) & (t <= t[-1] - trim_s + 1e-12)]
        if len(idx) < 3:
            raise FormatError(f"segment {seg} has fewer than 3 samples after trimming", where=where)
        cmd = recording.command[idx]
        if np.ptp(cmd) > 1e-9 * max(1.0, float(np.max(np.abs(cmd)))):
            raise FormatError(f"segment {seg}: the table command changes inside it", where=where)
        a = recording.readings[idx]
        mean = a.mean(axis=0)
        if cmd[0] == 0:
            static.append(mean)
            static_n.append(len(idx))
            sids.append(int(seg))
            spread += np.sum((a - mean) ** 2, axis=0)
            dof += len(idx) - 1
        else:
            spin.append(mean)
            spin_n.append(len(idx))
            rates.append(abs(float(cmd[0])))
            jids.append(int(seg))
    if len(static) < MIN_POSES:
        raise FormatError(
            f"too few static poses: {len(static)} (segments with command 0); "
            f"calibration needs at least {MIN_POSES}",
            where=where,
        )
    n = recording.readings.shape[1]
    noise = np.sqrt(spread / dof)
    # A perfectly quiet element (e.g. a simulation without noise) still needs a weight.
    noise = np.maximum(noise, 1e-6)
    return SegmentMeans(
        static=np.array(static),
        static_count=np.array(static_n, dtype=np.float64),
        spin=np.array(spin).reshape(-1, n),
        spin_count=np.array(spin_n, dtype=np.float64),
        spin_rate=np.array(rates),
        noise_std=noise,
        static_segments=tuple(sids),
        spin_segments=tuple(jids),
    )


def _groups(layout: Layout) -> tuple[list[str], np.ndarray]:
    """Position groups (chips, then lone elements) and each element's group index."""
    names, index = [], np.zeros(layout.n_sensors, dtype=np.int64)
    for chip in layout.chip_ids:
        for i in layout.chip_members(chip):
            index[i] = len(names)
        names.append(chip)
    for i, chip in enumerate(layout.chips):
        if chip is None:
            index[i] = len(names)
            names.append(layout.ids[i])
    return names, index


def _perpendicular(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return tilt_basis(d / np.linalg.norm(d, axis=1, keepdims=True))


def _normalise(v):
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


class _Problem:
    """Index bookkeeping and the residual function for one layout and recording."""

    def __init__(self, layout: Layout, means: SegmentMeans, with_spins: bool):
        n = layout.n_sensors
        self.n = n
        self.K = len(means.static)
        self.S = len(means.spin) if with_spins else 0
        self.group_names, self.group = _groups(layout)
        self.G = len(self.group_names) if self.S else 0
        sizes = [
            ("bias", n),
            ("scale", n),
            ("tilt", 2 * n),
            ("dr", 3 * self.G),
            ("pose", 2 * self.K),
            ("axis", 2 * self.S),
            ("pbar", 3 * self.S),
        ]
        self.slices, start = {}, 0
        for name, size in sizes:
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start
        self.theta0 = np.asarray(layout.directions)
        self.r0 = np.asarray(layout.positions)
        self.U, self.V = tilt_basis(self.theta0)
        self.key = (n, self.K, self.S, self.G)

    # Hashable by its shapes alone, so that the compiled residual is reused for
    # every recording of the same shape; the geometry travels in `arrays`.
    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return isinstance(other, _Problem) and self.key == other.key

    def arrays(self) -> dict:
        """The nominal geometry the residuals need (inputs of the compiled function)."""
        return {"theta0": self.theta0, "U": self.U, "V": self.V, "r0": self.r0, "group": self.group}

    def unpack(self, x):
        s = self.slices
        return (
            x[s["bias"]],
            x[s["scale"]],
            x[s["tilt"]].reshape(self.n, 2),
            x[s["dr"]].reshape(self.G, 3),
            x[s["pose"]].reshape(self.K, 2),
            x[s["axis"]].reshape(self.S, 2),
            x[s["pbar"]].reshape(self.S, 3),
        )

    def gauge_basis(self) -> np.ndarray:
        """Orthonormal basis ``Z`` of the null space of the gauge conditions."""
        rows = []
        for c in range(3):  # sum_i alpha_i v_i - beta_i u_i = 0 (first-order alignment)
            row = np.zeros(self.size)
            tilt = np.zeros((self.n, 2))
            tilt[:, 0], tilt[:, 1] = self.V[:, c], -self.U[:, c]
            row[self.slices["tilt"]] = tilt.ravel()
            rows.append(row)
        if self.G:
            for c in range(3):  # sum_groups dr = 0
                row = np.zeros(self.size)
                dr = np.zeros((self.G, 3))
                dr[:, c] = 1.0
                row[self.slices["dr"]] = dr.ravel()
                rows.append(row)
        C = np.array(rows)
        # The identity on the coordinates the conditions leave alone (so that each
        # keeps its own column scale), a null-space basis on the tilts and shifts.
        touched = np.flatnonzero(np.any(C != 0, axis=0))
        free = np.setdiff1d(np.arange(self.size), touched)
        _, _, vt = np.linalg.svd(C[:, touched], full_matrices=True)
        Z = np.zeros((self.size, self.size - len(rows)))
        Z[free, np.arange(len(free))] = 1.0
        Z[np.ix_(touched, np.arange(len(free), Z.shape[1]))] = vt[len(rows) :].T
        return Z

    def residuals(self, x, data):
        b, s, tilt, dr, pose, axis, pbar = self.unpack(x)
        theta = _normalise(data["theta0"] + tilt[:, :1] * data["U"] + tilt[:, 1:] * data["V"])
        g = (1.0 + s)[:, None] * theta
        up = _normalise(data["u0"] + pose[:, :1] * data["e1"] + pose[:, 1:] * data["e2"])
        pred = (G0 * up) @ g.T + b
        out = [((data["static"] - pred) * data["w_static"]).ravel()]
        if self.S:
            r = data["r0"] + dr[data["group"]]
            n = _normalise(data["n0"] + axis[:, :1] * data["f1"] + axis[:, 1:] * data["f2"])
            w = data["rate"][:, None] * n
            # [w x]^2 r = w (w . r) - |w|^2 r, for each spin and element.
            cen = (
                w[:, None, :] * (w @ r.T)[:, :, None] - jnp.sum(w * w, -1)[:, None, None] * r[None]
            )
            pred = pbar @ g.T + jnp.sum(g[None] * cen, -1) + b
            out.append(((data["spin"] - pred) * data["w_spin"]).ravel())
        return jnp.concatenate(out)


def _levenberg_marquardt(residual_and_jacobian, y0: np.ndarray, max_steps: int):
    """Levenberg-Marquardt on ``|r(y)|^2`` with identity damping (y is column-scaled).

    Converged when an accepted step changes no coordinate by more than 1e-7
    (the columns have unit norm at the start, so a unit of ``y`` is about one
    standard deviation) or lowers the cost by less than 1e-12 of itself (a
    direction the data do not fix lets the step wander without gain).
    Returns ``(y, residual, jacobian, converged, steps)``.
    """
    y = np.asarray(y0, dtype=np.float64)
    r, J = (np.asarray(v) for v in residual_and_jacobian(y))
    cost, lam = float(r @ r), 1e-3
    for step in range(1, max_steps + 1):
        A, g = J.T @ J, J.T @ r
        delta = -np.linalg.solve(A + lam * np.eye(len(y)), g)
        r_new, J_new = (np.asarray(v) for v in residual_and_jacobian(y + delta))
        cost_new = float(r_new @ r_new)
        if np.isfinite(cost_new) and cost_new <= cost:
            gain = cost - cost_new
            y, r, J, cost, lam = y + delta, r_new, J_new, cost_new, max(lam / 3.0, 1e-12)
            if np.max(np.abs(delta)) < 1e-7 or gain <= 1e-12 * cost:
                return y, r, J, True, step
        else:
            lam *= 4.0
            if lam > 1e12:
                break
    return y, r, J, False, max_steps


@partial(jax.jit, static_argnums=0)
def _residual_and_jacobian(problem: _Problem, data: dict, x0, M, y):
    fn = lambda y: problem.residuals(x0 + M @ y, data)
    return fn(y), jax.jacfwd(fn)(y)


def _solve(problem: _Problem, x0: np.ndarray, data: dict, max_steps: int):
    """LM over the gauge-fixed, column-scaled parameters.

    Returns ``(x, jacobian in y, map y -> x, residual, converged, steps)``.
    The residual and its Jacobian are one compiled JAX function; the damped
    normal equations (a few hundred unknowns) are solved in NumPy.
    """
    Z = problem.gauge_basis()
    data = {k: jnp.asarray(v) for k, v in {**data, **problem.arrays()}.items()}
    _, J0 = _residual_and_jacobian(problem, data, x0, Z, np.zeros(Z.shape[1]))
    norms = np.linalg.norm(np.asarray(J0), axis=0)
    # Unit columns, but a column the data hardly see (a spin axis that the mean
    # specific force can absorb) is not blown up: its steps would then wander.
    M = Z / np.maximum(norms, 1e-3 * np.median(norms))[None, :]
    y, r, J, converged, steps = _levenberg_marquardt(
        lambda y: _residual_and_jacobian(problem, data, x0, M, y), np.zeros(Z.shape[1]), max_steps
    )
    return x0 + M @ y, J, M, r, converged, steps


@dataclasses.dataclass(frozen=True)
class CalibrationFit:
    """The result of :func:`calibrate` (SI units).

    Attributes:
        calibration: the :class:`Calibration` to apply.
        names: names of the reported parameters (``bias[a11]``,
            ``scale_factor[a11]``, ``tilt_u[a11]``, ``tilt_v[a11]``,
            ``position_x[chip1]`` ...).
        estimate, std: their values and standard deviations (``nan`` std for undetermined).
        covariance: ``(P, P)`` their covariance.
        undetermined: names of parameters the recording does not determine.
        converged, steps: the solver's verdict and iteration count.
        chi2, dof: the weighted residual sum of squares and its degrees of freedom.
        noise_std: ``(N,)`` the per-sample noise estimated from the static poses.
        static_poses, spins: how many of each the recording has.
    """

    calibration: Calibration
    names: tuple[str, ...]
    estimate: np.ndarray
    std: np.ndarray
    covariance: np.ndarray
    undetermined: tuple[str, ...]
    converged: bool
    steps: int
    chi2: float
    dof: int
    noise_std: np.ndarray
    static_poses: int
    spins: int
    layout: Layout
    group_names: tuple[str, ...]
    residual_rms: float

    @property
    def reduced_chi2(self) -> float:
        """``chi2 / dof`` (about 1 when the model and the noise estimate fit the data)."""
        return self.chi2 / max(self.dof, 1)

    def value(self, name: str) -> float:
        """The estimate of the parameter called `name`."""
        return float(self.estimate[self.names.index(name)])

    def to_dict(self, *, provenance: dict | None = None) -> dict:
        """The calibration file's content (``gfopt-calibration`` version 1)."""
        cal = self.calibration
        index = {name: k for k, name in enumerate(self.names)}

        def std(name):
            v = self.std[index[name]] if name in index else math.nan
            return None if not math.isfinite(v) else float(v)

        groups = dict(zip(self.layout.ids, (self.group_names[g] for g in _groups(self.layout)[1])))
        elements = []
        for i, sensor in enumerate(cal.ids):
            group = groups[sensor]
            pos_names = [f"position_{c}[{group}]" for c in "xyz"]
            determined = all(n in index and n not in self.undetermined for n in pos_names)
            elements.append(
                {
                    "id": sensor,
                    "group": group,
                    "bias_mps2": float(cal.bias[i]),
                    "bias_std": std(f"bias[{sensor}]"),
                    "scale_factor": float(cal.scale_factor[i]),
                    "scale_factor_std": std(f"scale_factor[{sensor}]"),
                    "direction": [float(v) for v in cal.directions[i]],
                    "tilt_rad": [self.value(f"tilt_u[{sensor}]"), self.value(f"tilt_v[{sensor}]")],
                    "tilt_std": [std(f"tilt_u[{sensor}]"), std(f"tilt_v[{sensor}]")],
                    "nominal_direction": [float(v) for v in self.layout.directions[i]],
                    "position_m": [float(v) for v in cal.positions[i]] if determined else None,
                    "position_std": [std(n) for n in pos_names] if determined else None,
                    "nominal_position_m": [float(v) for v in self.layout.positions[i]],
                }
            )
        finite = np.isfinite(self.std)
        return {
            "format": CALIBRATION_FORMAT,
            "version": CALIBRATION_VERSION,
            "layout": {
                "name": self.layout.name,
                "content_hash": cal.layout_hash,
                "length_unit": "m",
                "cube_edge": self.layout.cube_edge,
                "n_sensors": self.layout.n_sensors,
            },
            "gauge": GAUGE,
            "elements": elements,
            "parameters": [n for n, f in zip(self.names, finite) if f],
            "estimate": [float(v) for v, f in zip(self.estimate, finite) if f],
            "covariance": self.covariance[np.ix_(finite, finite)].tolist(),
            "undetermined": list(self.undetermined),
            "fit": {
                "converged": self.converged,
                "steps": self.steps,
                "chi2": self.chi2,
                "dof": self.dof,
                "reduced_chi2": self.reduced_chi2,
                "residual_rms": self.residual_rms,
                "noise_std_mps2": [float(v) for v in self.noise_std],
                "static_poses": self.static_poses,
                "spins": self.spins,
            },
            "provenance": dict(provenance or {}),
        }


#: The gauge, as written into every calibration file.
GAUGE = (
    "body frame: the rotation that best aligns the estimated sensing directions with the "
    "nominal ones (first order: sum_i nominal_i x direction_i = 0); origin: the mean of the "
    "chip (or lone element) positions is nominal; lengths: from the table's commanded rates"
)


def _initial_up(layout: Layout, means: np.ndarray) -> np.ndarray:
    p = np.linalg.lstsq(np.asarray(layout.directions), means.T, rcond=None)[0].T
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def _initial_spins(theta, bias, scale, r, means, rates, noise, candidates: int = 600):
    """Spin axes and mean specific forces to start the fit from.

    For each spin, every axis of a near-uniform set on the half sphere (the sign
    of an axis does not matter: q(w) = q(-w)) is tried: given the axis, the mean
    specific force follows by weighted linear least squares, and the axis with
    the smallest residual wins.  A search rather than a linear fit of q(w),
    because some layouts (lone corner elements) leave part of q(w) in the range
    of the sensing directions, and a wrong start then ends in a wrong minimum.
    """
    k = np.arange(candidates) + 0.5
    z = k / candidates  # z in (0, 1): the upper half sphere, Fibonacci spiral
    phi = np.pi * (1 + 5**0.5) * k
    axes = np.stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z], -1)
    g = (1 + scale)[:, None] * theta  # (N, 3)
    corrected = (means - bias) / noise  # (S, N), whitened
    gw = g / noise[:, None]
    # Centripetal reading per unit |w|^2: g . (n (n . r) - r) for each candidate n and element.
    cen = np.einsum("ik,ck,cj,ij->ci", g, axes, axes, r) - np.sum(g * r, -1)[None]  # (C, N)
    Q, _ = np.linalg.qr(gw)  # projector onto the readings the mean specific force explains
    best_axes, pbar = [], []
    for mean, rate in zip(corrected, rates):
        resid = mean[None] - rate**2 * cen / noise[None]  # (C, N)
        resid = resid - (resid @ Q) @ Q.T
        c = int(np.argmin(np.sum(resid**2, -1)))
        best_axes.append(axes[c])
        pbar.append(np.linalg.lstsq(gw, mean - rate**2 * cen[c] / noise, rcond=None)[0])
    return np.array(best_axes).reshape(-1, 3), np.array(pbar).reshape(-1, 3)


def calibrate(
    layout: Layout, recording: Recording, *, trim_s: float = 0.1, max_steps: int = 200
) -> CalibrationFit:
    """Fit bias, scale factor, direction (and, with spins, position) of each element.

    Args:
        layout: the nominal layout in metres (``gfopt.simulate.layout_in_metres``).
        recording: a :class:`Recording` of that layout (``read_recording``).
        trim_s: seconds dropped at both ends of every segment.
        max_steps: Levenberg-Marquardt iterations per stage at the most.

    Raises:
        FormatError: too few static poses and the other problems of
            :func:`segment_means`.
        GfoptError: a layout not in metres, readings of the wrong width.
    """
    if layout.length_unit != "m":
        raise GfoptError(
            f"layout is in {layout.length_unit!r} units; calibrate in metres",
            where=f"layout {layout.name}",
        )
    if recording.readings.shape[1] != layout.n_sensors:
        raise GfoptError(
            f"recording has {recording.readings.shape[1]} readings per sample, layout "
            f"{layout.name} has {layout.n_sensors} elements",
            where=recording.source,
        )
    means = segment_means(recording, trim_s=trim_s)
    w_static = np.sqrt(means.static_count)[:, None] / means.noise_std[None, :]
    u0 = _initial_up(layout, means.static)
    e1, e2 = _perpendicular(u0)
    data = {"static": means.static, "w_static": w_static, "u0": u0, "e1": e1, "e2": e2}
    first = _Problem(layout, means, with_spins=False)
    x, J, M, r, converged, steps = _solve(first, np.zeros(first.size), data, max_steps)
    problem = first
    if len(means.spin):
        problem = _Problem(layout, means, with_spins=True)
        b, s, tilt, _, pose, _, _ = first.unpack(x)
        theta = np.asarray(_normalise(first.theta0 + tilt[:, :1] * first.U + tilt[:, 1:] * first.V))
        n0, pbar0 = _initial_spins(
            theta,
            np.asarray(b),
            np.asarray(s),
            np.asarray(layout.positions),
            means.spin,
            means.spin_rate,
            means.noise_std,
        )
        f1, f2 = _perpendicular(n0)
        x2 = np.zeros(problem.size)
        for name in ("bias", "scale", "tilt", "pose"):
            x2[problem.slices[name]] = x[first.slices[name]]
        x2[problem.slices["pbar"]] = pbar0.ravel()
        data.update(
            {
                "spin": means.spin,
                "w_spin": np.sqrt(means.spin_count)[:, None] / means.noise_std[None, :],
                "n0": n0,
                "f1": f1,
                "f2": f2,
                "rate": means.spin_rate,
            }
        )
        x, J, M, r, converged2, steps2 = _solve(problem, x2, data, max_steps)
        converged, steps = converged and converged2, steps + steps2
    return _result(layout, problem, means, x, J, M, r, converged, steps)


def _result(layout, problem, means, x, J, M, r, converged, steps) -> CalibrationFit:
    """The fit at the solution `x` (:func:`_solve`'s returns: `J` the Jacobian of the
    residuals `r` in the solver's parameters y, `M` the map y -> x)."""
    cov_y, null, chi2, dof, inflate = _solver_covariance(J, r)
    b, s, tilt, dr, _, _, _ = problem.unpack(x)
    names, rows, values = _reported(layout, problem, b, s, tilt, dr)
    Mr = M[rows]
    cov = inflate * Mr @ cov_y @ Mr.T
    leak = np.abs(Mr @ null).max(axis=1) if null.shape[1] else np.zeros(len(rows))
    undetermined = leak > 1e-6 * np.maximum(np.linalg.norm(Mr, axis=1), 1e-300)
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    std[undetermined] = np.nan
    missing = ()
    if not problem.G:
        missing = tuple(f"position_{c}[{g}]" for g in _groups(layout)[0] for c in "xyz")
    return CalibrationFit(
        calibration=_calibration(layout, problem, b, s, tilt, dr, names, undetermined),
        names=tuple(names),
        estimate=np.array(values, dtype=np.float64),
        std=std,
        covariance=cov,
        undetermined=tuple(nm for nm, u in zip(names, undetermined) if u) + missing,
        converged=converged,
        steps=steps,
        chi2=chi2,
        dof=dof,
        noise_std=means.noise_std,
        static_poses=len(means.static),
        spins=len(means.spin),
        layout=layout,
        group_names=tuple(_groups(layout)[0]),
        residual_rms=float(np.sqrt(np.mean(r**2))),
    )


def _solver_covariance(J, r) -> tuple[np.ndarray, np.ndarray, float, int, float]:
    """``(covariance, null space, chi2, dof, inflation)`` of the solver's parameters y.

    The covariance is the pseudo-inverse of the Fisher matrix ``J^T J`` on the
    directions the data determine (eigenvalues above ``RANK_TOL`` of the
    largest); the null space holds the others.  The inflation
    ``max(1, chi2 / dof)`` widens it when the residuals are larger than the
    noise estimate says.
    """
    F = J.T @ J
    vals, vecs = np.linalg.eigh(F)
    keep = vals > RANK_TOL * vals[-1]
    cov_y = (vecs[:, keep] / vals[keep]) @ vecs[:, keep].T
    chi2 = float(r @ r)
    dof = int(len(r) - np.sum(keep))
    inflate = max(1.0, chi2 / max(dof, 1))
    return cov_y, vecs[:, ~keep], chi2, dof, inflate


def _reported(layout, problem, b, s, tilt, dr) -> tuple[list[str], list[int], list]:
    """``(names, rows of M, values)`` of the reported parameters: everything but the
    nuisances (poses, spin axes, pbar); positions only when spins determine them."""
    names = [f"bias[{i}]" for i in layout.ids] + [f"scale_factor[{i}]" for i in layout.ids]
    names += [f"tilt_{c}[{i}]" for i in layout.ids for c in "uv"]
    rows = list(range(problem.slices["tilt"].stop))
    values = list(b) + list(s) + list(np.asarray(tilt).ravel())
    if problem.G:
        names += [f"position_{c}[{g}]" for g in problem.group_names for c in "xyz"]
        rows += list(range(problem.slices["dr"].start, problem.slices["dr"].stop))
        group_r0 = np.array(
            [layout.positions[np.flatnonzero(problem.group == g)[0]] for g in range(problem.G)]
        )
        values += list((group_r0 + np.asarray(dr)).ravel())
    return names, rows, values


def _calibration(layout, problem, b, s, tilt, dr, names, undetermined) -> Calibration:
    """The :class:`Calibration` to apply (a group with an undetermined position stays nominal)."""
    theta = np.asarray(
        _normalise(problem.theta0 + tilt[:, :1] * problem.U + tilt[:, 1:] * problem.V)
    )
    positions = np.asarray(layout.positions, dtype=np.float64).copy()
    if problem.G:
        positions = positions + np.asarray(dr)[problem.group]
        bad_groups = {
            nm.split("[")[1][:-1]
            for nm, u in zip(names, undetermined)
            if u and nm.startswith("position")
        }
        for g, gname in enumerate(problem.group_names):
            if gname in bad_groups:
                positions[problem.group == g] = layout.positions[problem.group == g]
    return Calibration(
        layout_hash=layout.content_hash(),
        layout_name=layout.name,
        ids=tuple(layout.ids),
        bias=np.asarray(b, dtype=np.float64),
        scale_factor=np.asarray(s, dtype=np.float64),
        directions=theta,
        positions=positions,
        positions_determined=bool(problem.G)
        and not any(u for nm, u in zip(names, undetermined) if nm.startswith("position")),
    )


def gauge_fixed_truth(layout: Layout, true_positions, true_directions) -> dict[str, float]:
    """The true geometry of a simulated unit written in the calibration's gauge.

    Rotates the true frame so that the true directions meet the gauge condition
    (``sum alpha_i v_i - beta_i u_i = 0``), then shifts it so that the mean of
    the group positions is nominal.  Returns ``{"tilt_u[a11]": ..., "position_x[chip1]": ...}``.
    """
    theta0 = np.asarray(layout.directions)
    U, V = tilt_basis(theta0)
    names, group = _groups(layout)
    d_true = np.asarray(true_directions, dtype=np.float64)
    r_true = np.asarray(true_positions, dtype=np.float64)

    def tilts(Q):
        d = d_true @ Q.T
        c = np.sum(d * theta0, 1)
        return np.sum(d * U, 1) / c, np.sum(d * V, 1) / c

    def condition(phi):
        from gfopt.simulate._sensor import _small_rotation

        a, b = tilts(_small_rotation(phi[None])[0])
        return (a[:, None] * V - b[:, None] * U).sum(0)

    from gfopt.simulate._sensor import _small_rotation

    phi = np.zeros(3)
    for _ in range(20):  # Newton on the three conditions (numerical Jacobian)
        f = condition(phi)
        Jc = np.column_stack([(condition(phi + 1e-7 * e) - f) / 1e-7 for e in np.eye(3)])
        phi = phi - np.linalg.solve(Jc, f)
        if np.max(np.abs(f)) < 1e-14:
            break
    Q = _small_rotation(phi[None])[0]
    a, b = tilts(Q)
    r = r_true @ Q.T
    G = len(names)
    group_r = np.array([r[np.flatnonzero(group == g)[0]] for g in range(G)])
    group_r0 = np.array([layout.positions[np.flatnonzero(group == g)[0]] for g in range(G)])
    group_r = group_r - (group_r - group_r0).mean(0)
    out = {}
    for i, sensor in enumerate(layout.ids):
        out[f"tilt_u[{sensor}]"], out[f"tilt_v[{sensor}]"] = float(a[i]), float(b[i])
    for g, gname in enumerate(names):
        for c, axis in enumerate("xyz"):
            out[f"position_{axis}[{gname}]"] = float(group_r[g, c])
    return out
