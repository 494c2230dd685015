"""Self-calibration of an array of accelerometers and gyros without a rate table.

In the manner of Carlsson, Skog & Jaldén, "Self-Calibration of Inertial Sensor
Arrays", IEEE Sensors J. 21(6), 2021: a recording of a static phase (the board
at rest in unknown orientations) followed by a dynamic phase (turned by hand),
one maximum-likelihood fit of every element's bias, gain vector and drift, the
positions of the chips and local gravity.

Model.  Accelerometer ``i`` (gain vector ``g_i``, so that a chip's three
``g_i`` are the rows of its full 3 x 3 gain: scale factors and misalignment;
bias ``b_i``, drift ``d_i``; position ``r_c`` of its chip ``c``)::

    static pose k:   a_ki = g_i . (G u_k) + b_i + d_i (t_k - t_ref)
    dynamic sample:  a_ti = g_i . (p_t + wdot_t x r_c + w_t x (w_t x r_c)) + b_i + d_i (t - t_ref)

Gyro ``j`` (gain vector ``h_j``, bias ``c_j``, drift ``e_j``)::

    static pose k:   y_kj = c_j + e_j (t_k - t_ref)
    dynamic sample:  y_tj = h_j . w_t + c_j + e_j (t - t_ref)

``u_k`` (unit, 'up' in board axes) is unknown per pose; ``w_t``, ``wdot_t``,
``p_t`` (the specific force at the origin) are unknown per dynamic sample:
nothing is assumed about the motion but rigidity (``wdot`` is not tied to the
derivative of ``w``).  Earth rate (7.3e-5 rad/s) is not modelled: it enters the
static gyro means as an error floor of that size.

Data and noise.  Static poses enter as their means (less `trim_s` at both
ends, samples with a clipped channel left out).  The std of a pose mean is
estimated from the spread of 1-s block means pooled over the poses, per
element (so slow noise counts, not just white noise).  Dynamic samples enter
one by one (every sample outside the static intervals with no clipped channel,
sub-sampled evenly to at most `max_samples`); their noise std is the static
per-sample std times one factor per kind (accelerometers, gyros), estimated by
maximum likelihood from the dynamic residuals (motion adds vibration, timing
jitter and the sensors' g- and rate-dependent errors; the factors are
reported).

Gauge.  Rotating the board frame (all ``g_i``, ``h_j``, ``u_k``, ``w``, ...)
changes nothing: the frame is the one that best aligns the whole array's
accelerometer gain vectors with their nominal directions (``sum_i theta0_i x
g_i = 0`` to first order; one reference IMU would carry its own misalignment
into every other one).  Translating all positions is absorbed by ``p_t``: the
mean of the chip positions is nominal.  Scaling all positions by ``1/l`` and the
rates by ``sqrt(l)`` (gyro gains by ``1/sqrt(l)``) changes nothing: the size of
the array (``sum_c (r0_c - mean r0) . (r_c - r0_c) = 0``) is nominal, taken
from the board drawing.  Scaling all accelerometer gains by ``1/l`` and gravity
by ``l`` changes nothing: either gravity is given (``gravity=``) and the gains
are absolute, or the mean accelerometer scale factor is nominal
(``sum_i theta0_i . (g_i - theta0_i) = 0``) and gravity is fitted in that gauge
(then the fitted gravity is the array's mean reading of g, uncertain by the
datasheet's sensitivity tolerance, not by its std).

Solver.  Levenberg-Marquardt over the global parameters and every sample's
nine unknowns at once, the per-sample unknowns eliminated in each step by the
Schur complement (their blocks are 9 x 9).  Residuals, Jacobians and the
reduced normal equations are one compiled JAX function per shape.  First the
static poses alone (accelerometers and gyro biases), then everything.
Covariance: the inverse of the reduced Fisher matrix (the Schur complement at
the solution, so the per-sample unknowns are marginalised) in the gauge,
inflated by the reduced chi-square where it exceeds 1; a parameter along a
null direction is reported as undetermined.
"""

from __future__ import annotations

import dataclasses
import math
import functools

import numpy as np

from gfopt.calibrate._calibration import CALIBRATION_FORMAT, CALIBRATION_VERSION_SELF, Calibration
from gfopt.calibrate._limits import SensorLimits, sensor_limits
from gfopt.errors import GfoptError
from gfopt.layout import Layout

__all__ = [
    "GAUGE_SELF",
    "MIN_STATIC_POSES",
    "QualityGate",
    "SelfCalibrationFit",
    "self_calibrate",
    "self_calibration_truth",
]

#: Static poses needed at the least.  To first order the static model keeps
#: the readings when the poses' unit vectors move as ``u_k -> u_k + M u_k + c``
#: (``M`` symmetric, 6; ``c``, 3: absorbed by the gains and biases) as long as
#: every ``u_k`` stays unit: ``u_k . (M u_k + c) = 0``, one condition per pose.
#: Nine poses in general position leave none of these 9 directions free.  A
#: linear drift adds ``w tau_k`` (3 more): with the static phase alone it takes
#: :data:`MIN_STATIC_POSES_DRIFT` poses (the dynamic phase also fixes them).
MIN_STATIC_POSES = 9
MIN_STATIC_POSES_DRIFT = 12
#: Dynamic samples needed at the least for positions and gyro gains.
MIN_DYNAMIC_SAMPLES = 200
#: Earth rate (rad/s): the error floor of a static gyro mean.
EARTH_RATE = 7.292115e-5
#: Relative eigenvalue below which a direction counts as undetermined.
RANK_TOL = 1e-12

GAUGE_SELF = (
    "board frame: the rotation that best aligns the accelerometer gain vectors of the whole "
    "array with their nominal directions (first order: sum_i nominal_i x gain_i = 0); origin: "
    "the mean of the chip positions is nominal; size: the array's spread about that mean is "
    "nominal (the board drawing); accelerometer scale: {scale}"
)


@dataclasses.dataclass(frozen=True)
class QualityGate:
    """When a self-calibration counts as failed.

    Attributes:
        reduced_chi2: the acceptance interval of the static fit's chi2/dof.
            The pose means' std comes from the recording's own noise, so a
            model that holds gives about 1 (within ``3 sqrt(2/dof)``); the
            default upper end 4 leaves room for what the model omits at the
            0.1-mg level (temperature, nonlinearity) and still refuses a pose
            recorded in motion or a wrong layout, which give 100 and more.
        limits: the datasheet limits (:mod:`gfopt.calibrate._limits`).
        max_dynamic_scale: the largest accepted dynamic noise factor (the
            ratio of the dynamic residuals to the static noise).
    """

    reduced_chi2: tuple[float, float] = (0.25, 4.0)
    limits: SensorLimits = dataclasses.field(default_factory=lambda: sensor_limits(None))
    max_dynamic_scale: float = 100.0


def _intervals(intervals) -> list[tuple[int, int]]:
    """``[(start, stop)]`` sample indices (stop exclusive) from tuples or interval objects."""
    out = []
    for iv in intervals:
        if hasattr(iv, "start") and hasattr(iv, "stop"):
            out.append((int(iv.start), int(iv.stop)))
        else:
            a, b = iv
            out.append((int(a), int(b)))
    return out


@dataclasses.dataclass
class _Static:
    mean: np.ndarray  # (K, N)
    std_mean: np.ndarray  # (K, N)
    t_mid: np.ndarray  # (K,)
    count: np.ndarray  # (K,)
    bounds: list  # (start_s, stop_s, start, stop)
    noise: np.ndarray  # (N,) per-sample std


def _static_means(t, x, clipped, intervals, trim_s, block_s) -> _Static:
    T, N = x.shape
    means, tmid, counts, bounds = [], [], [], []
    spread, dof = np.zeros(N), 0
    bsum, bdof = np.zeros(N), 0
    for a, b in intervals:
        idx = np.arange(a, b)
        tt = t[idx]
        idx = idx[(tt >= tt[0] + trim_s) & (tt <= tt[-1] - trim_s)]
        idx = idx[~clipped[idx].any(axis=1)]
        if len(idx) < 10:
            continue
        seg = x[idx]
        m = seg.mean(0)
        spread += ((seg - m) ** 2).sum(0)
        dof += len(idx) - 1
        rate = (len(idx) - 1) / max(t[idx[-1]] - t[idx[0]], 1e-9)
        B = max(int(round(block_s * rate)), 1)
        nb = len(idx) // B
        if nb >= 2:
            bm = seg[: nb * B].reshape(nb, B, N).mean(1)
            bsum += ((bm - bm.mean(0)) ** 2).sum(0) * B  # per-sample-equivalent variance x dof
            bdof += nb - 1
        means.append(m)
        tmid.append(float(t[idx].mean()))
        counts.append(len(idx))
        bounds.append((float(t[idx[0]]), float(t[idx[-1]]), int(a), int(b)))
    if not means:
        return _Static(np.zeros((0, N)), np.zeros((0, N)), np.zeros(0), np.zeros(0), [], np.ones(N))
    noise = np.sqrt(spread / max(dof, 1))
    # Effective per-sample variance of a mean: the larger of the white estimate
    # and the one from block means (which sees slow noise).
    slow = np.sqrt(bsum / bdof) if bdof else noise
    eff = np.maximum(noise, slow)
    counts = np.array(counts, dtype=np.float64)
    std_mean = eff[None, :] / np.sqrt(counts)[:, None]
    return _Static(
        np.array(means), std_mean, np.array(tmid), counts, bounds, np.maximum(noise, 1e-9)
    )


class _Params:
    """Index bookkeeping of the global parameter vector."""

    def __init__(self, na, ng, nc, K, fit_gravity, drift):
        self.sizes = [
            ("acc_gain", 3 * na),
            ("acc_bias", na),
            ("acc_drift", na if drift else 0),
            ("gravity", 1 if fit_gravity else 0),
            ("pose", 2 * K),
            ("gyro_gain", 3 * ng),
            ("gyro_bias", ng),
            ("gyro_drift", ng if drift else 0),
            ("dr", 3 * nc),
        ]
        self.sl, start = {}, 0
        for name, size in self.sizes:
            self.sl[name] = slice(start, start + size)
            start += size
        self.size = start
        self.dummy = start  # index of a slot that is always zero (absent parameters)

    def idx(self, name, k=None, width=1):
        s = self.sl[name]
        if s.stop == s.start:
            return [self.dummy] * width
        if k is None:
            return list(range(s.start, s.stop))
        return list(range(s.start + width * k, s.start + width * (k + 1)))


def _tangent(u):
    helper = np.where(np.abs(u[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(u, e1)


@functools.lru_cache(maxsize=1)
def _compiled():
    """The compiled residual and normal-equation functions (``jax.jit`` traces once per shape)."""
    import jax
    import jax.numpy as jnp

    from gfopt import _jax  # noqa: F401  (float64)

    def static_res(theta, D):
        th = jnp.concatenate([theta, jnp.zeros(1)])
        g = D["theta0_a"] + th[D["i_gain_a"]]  # (na, 3)
        b = th[D["i_bias_a"]]
        d = th[D["i_drift_a"]]
        G = D["G0"] + th[D["i_grav"]]
        pose = th[D["i_pose"]].reshape(-1, 2)
        up = D["u0"] + pose[:, :1] * D["e1"] + pose[:, 1:] * D["e2"]
        up = up / jnp.linalg.norm(up, axis=1, keepdims=True)
        tau = D["tk"][:, None]
        pa = G * up @ g.T + b + d * tau
        ra = ((D["ma"] - pa) / D["sa"]).ravel()
        c = th[D["i_bias_g"]]
        e = th[D["i_drift_g"]]
        rg = ((D["mg"] - c - e * tau) / D["sg"]).ravel()
        return jnp.concatenate([ra, rg])

    def acc_elem(q, z, a, tau):
        g, b, d, r = q[:3], q[3], q[4], q[5:8]
        w, wd, p = z[:3], z[3:6], z[6:9]
        f = p + jnp.cross(wd, r) + jnp.cross(w, jnp.cross(w, r))
        return a - b - d * tau - g @ f

    def gyro_elem(q, z, y, tau):
        h, c, e = q[:3], q[3], q[4]
        return y - c - e * tau - h @ z[:3]

    def per_sample(fn):
        # over elements (q, data), then over samples (z, data, tau)
        inner = jax.vmap(
            lambda q, z, a, tau: (
                fn(q, z, a, tau),
                jax.grad(fn, 0)(q, z, a, tau),
                jax.grad(fn, 1)(q, z, a, tau),
            ),
            (0, None, 0, None),
        )
        return jax.vmap(inner, (None, 0, 0, 0))

    acc_all = per_sample(acc_elem)
    gyro_all = per_sample(gyro_elem)

    def qa(theta, D):
        th = jnp.concatenate([theta, jnp.zeros(1)])
        return D["base_a"] + th[D["i_qa"]]  # (na, 8)

    def qg(theta, D):
        th = jnp.concatenate([theta, jnp.zeros(1)])
        return D["base_g"] + th[D["i_qg"]]

    def dyn_res(theta, Z, D):
        ea, _, _ = acc_all(qa(theta, D), Z, D["A"], D["tau"])
        eg, _, _ = gyro_all(qg(theta, D), Z, D["Y"], D["tau"])
        return (ea * D["wa"]).ravel(), (eg * D["wg"]).ravel()

    def cost(theta, Z, D, dynamic):
        rs = static_res(theta, D)
        c = rs @ rs
        if dynamic:
            ra, rg = dyn_res(theta, Z, D)
            c = c + ra @ ra + rg @ rg
        return c

    def normal(theta, Z, D, dynamic):
        """Gradient and Gauss-Newton blocks (globals P, locals per sample)."""
        P = theta.shape[0]
        rs = static_res(theta, D)
        Js = jax.jacfwd(static_res)(theta, D)
        Agg = Js.T @ Js
        gg = Js.T @ rs
        if not dynamic:
            return Agg, gg, None, None, None
        M = Z.shape[0]
        Agl = jnp.zeros((M, P + 1, 9))
        All = jnp.zeros((M, 9, 9))
        gl = jnp.zeros((M, 9))
        Agg = jnp.pad(Agg, ((0, 1), (0, 1)))
        gg = jnp.pad(gg, (0, 1))
        for fn, q, data, w, idx in (
            (acc_all, qa(theta, D), D["A"], D["wa"], D["i_qa"]),
            (gyro_all, qg(theta, D), D["Y"], D["wg"], D["i_qg"]),
        ):
            e, dq, dz = fn(q, Z, data, D["tau"])  # (M, n), (M, n, k), (M, n, 9); d e / d
            # fn is data - prediction, so its gradients are the residual's Jacobian
            e = e * w
            dq = dq * w[:, :, None]
            dz = dz * w[:, :, None]
            B = jnp.einsum("tia,tib->iab", dq, dq)
            Agg = Agg.at[idx[:, :, None], idx[:, None, :]].add(B)
            gg = gg.at[idx].add(jnp.einsum("tia,ti->ia", dq, e))
            All = All + jnp.einsum("tia,tib->tab", dz, dz)
            gl = gl + jnp.einsum("tia,ti->ta", dz, e)
            Agl = Agl.at[:, idx].add(jnp.einsum("tia,tib->tiab", dq, dz))
        return Agg[:P, :P], gg[:P], Agl[:, :P], All, gl

    def step(theta, Z, D, lam, Zg, dynamic):
        """One damped Gauss-Newton step in the gauge (Zg: basis of the allowed directions)."""
        Agg, gg, Agl, All, gl = normal(theta, Z, D, dynamic)
        if dynamic:
            Alld = (
                All
                + lam * (jnp.diagonal(All, axis1=1, axis2=2)[:, :, None] * jnp.eye(9))
                + 1e-18 * jnp.eye(9)
            )
            # Li = L^-1 (L L^T = All), W = Li Agl^T: Schur S = Agg - sum W^T W,
            # rhs = gg - sum W^T Li gl (9 right-hand sides per sample, not P)
            L = jnp.linalg.cholesky(Alld)
            Li = jax.scipy.linalg.solve_triangular(
                L, jnp.broadcast_to(jnp.eye(9), L.shape), lower=True
            )
            W = jnp.einsum("tab,tpb->tap", Li, Agl)  # (M, 9, P)
            v = jnp.einsum("tab,tb->ta", Li, gl)
            S = Agg - jnp.einsum("tap,taq->pq", W, W)
            rhs = gg - jnp.einsum("tap,ta->p", W, v)
        else:
            S, rhs = Agg, gg
        Sy = Zg.T @ S @ Zg
        dS = jnp.diagonal(Sy)
        dy = -jnp.linalg.solve(Sy + lam * jnp.diag(dS) + 1e-18 * jnp.eye(Sy.shape[0]), Zg.T @ rhs)
        dth = Zg @ dy
        if dynamic:
            rhs_l = gl + jnp.einsum("tpa,p->ta", Agl, dth)
            dz = -jnp.einsum("tba,tb->ta", Li, jnp.einsum("tab,tb->ta", Li, rhs_l))
        else:
            dz = jnp.zeros_like(Z)
        return dth, dz, Sy

    return {
        "cost": jax.jit(cost, static_argnums=3),
        "step": jax.jit(step, static_argnums=5),
        "static_res": jax.jit(static_res),
        "dyn_res": jax.jit(dyn_res),
    }


def _lm(fns, theta, Z, D, Zg, dynamic, max_steps):
    """Levenberg-Marquardt (Marquardt's diagonal damping) over globals and locals.

    Converged when an accepted step lowers chi2 by less than 0.01, or when no
    damping finds a lower cost and the last trial equals it within rounding.
    Returns ``(theta, locals, cost, converged, steps)``.
    """
    import jax.numpy as jnp

    Dj = {k: jnp.asarray(v) for k, v in D.items()}
    cost = float(fns["cost"](theta, Z, Dj, dynamic))
    lam = 1e-3
    for step in range(1, max_steps + 1):
        dth, dz, _ = fns["step"](theta, Z, Dj, lam, Zg, dynamic)
        dth, dz = np.asarray(dth), np.asarray(dz)
        new_t, new_z = theta + dth, Z + dz
        new = float(fns["cost"](new_t, new_z, Dj, dynamic))
        if np.isfinite(new) and new <= cost:
            gain = cost - new
            theta, Z, cost, lam = new_t, new_z, new, max(lam / 5, 1e-12)
            # chi2 lowered by less than 0.01: every parameter is within about
            # 0.1 sigma of the minimum
            if gain <= 1e-2:
                return theta, Z, cost, True, step
        else:
            lam *= 10
            if lam > 1e10:
                return theta, Z, cost, gain_small(cost, new), step
    return theta, Z, cost, False, max_steps


def gain_small(cost, new):
    """A rejected step that could not lower the cost at all: at the minimum within rounding."""
    return bool(np.isfinite(new) and abs(new - cost) <= 1e-9 * max(cost, 1.0))


def _gauge(params: _Params, theta0_a, r0_c, fit_gravity, with_dr) -> np.ndarray:
    """Orthonormal-ish basis of the parameter directions the gauge conditions allow."""
    P = params.size
    rows = []
    sa = params.sl["acc_gain"]
    na = (sa.stop - sa.start) // 3
    for c in range(3):  # sum_i theta0_i x dg_i = 0
        row = np.zeros(P)
        block = np.zeros((na, 3))
        e = np.zeros(3)
        e[c] = 1.0
        # (theta0 x dg)_c = dg . (e_c x theta0)
        block[:] = np.cross(e[None, :], theta0_a)
        row[sa] = block.ravel()
        rows.append(row)
    if fit_gravity:
        row = np.zeros(P)
        row[sa] = theta0_a.ravel()
        rows.append(row)
    if with_dr:
        sd = params.sl["dr"]
        nc = (sd.stop - sd.start) // 3
        for c in range(3):
            row = np.zeros(P)
            block = np.zeros((nc, 3))
            block[:, c] = 1.0
            row[sd] = block.ravel()
            rows.append(row)
        row = np.zeros(P)
        row[sd] = (r0_c - r0_c.mean(0)).ravel()
        rows.append(row)
    C = np.array(rows)
    _, sv, vt = np.linalg.svd(C, full_matrices=True)
    rank = int(np.sum(sv > 1e-12 * sv[0]))
    return vt[rank:].T


@dataclasses.dataclass(frozen=True)
class SelfCalibrationFit:
    """The result of :func:`self_calibrate` (SI units).

    Attributes:
        calibration: the :class:`Calibration` to apply (status and failures included).
        names, estimate, std, covariance: the reported parameters
            (``acc_bias[a1x]``, ``acc_gain_x[a1x]``, ``acc_scale[a1x]``,
            ``acc_misalignment[a1x]``, ``acc_drift[a1x]``, ``gyro_bias[g1x]``,
            ``gyro_gain_x[g1x]``, ``gyro_scale[g1x]``, ``position_x[imu1]``, ``gravity``),
            ``nan`` std where undetermined.
        undetermined: names the recording does not determine.
        converged, steps: the solver's verdict.
        chi2, dof: of the whole fit (dynamic weights as rescaled); static_chi2, static_dof: of the poses.
        dynamic_scale: ``{"accelerometer": f, "gyro": f}`` the dynamic noise factors.
        dynamic_samples: samples of the dynamic phase used (after sub-sampling), and of those available.
        static: the pose table (start/stop s, samples) and the residual report.
        gravity, gravity_std, gravity_fitted: local gravity (m/s^2), its std, whether it was fitted.
        failures: the quality gate's reasons (empty: passed).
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
    static_chi2: float
    static_dof: int
    dynamic_scale: dict
    dynamic_samples: tuple[int, int]
    intervals: list
    report: dict
    gravity: float
    gravity_std: float | None
    gravity_fitted: bool
    failures: tuple[str, ...]
    layout: Layout
    limits: SensorLimits
    gauge: str
    noise_std: np.ndarray
    t_ref: float

    @property
    def reduced_chi2(self) -> float:
        return self.chi2 / max(self.dof, 1)

    @property
    def static_reduced_chi2(self) -> float:
        return self.static_chi2 / max(self.static_dof, 1)

    @property
    def failed(self) -> bool:
        return bool(self.failures)

    def value(self, name: str) -> float:
        return float(self.estimate[self.names.index(name)])

    def sigma(self, name: str) -> float:
        return float(self.std[self.names.index(name)])

    def to_dict(self, *, provenance: dict | None = None) -> dict:
        """The calibration file's content (``gfopt-calibration`` version 2)."""
        cal = self.calibration
        index = {n: k for k, n in enumerate(self.names)}

        def std(name):
            v = self.std[index[name]] if name in index else math.nan
            return None if not math.isfinite(v) else float(v)

        elements = []
        for i, sensor in enumerate(cal.ids):
            kind = cal.kinds[i]
            pre = "acc" if kind == "accelerometer" else "gyro"
            chip = self.layout.chips[i] or sensor
            pos = [f"position_{c}[{chip}]" for c in "xyz"]
            determined = kind == "accelerometer" and all(
                n in index and n not in self.undetermined for n in pos
            )
            elements.append(
                {
                    "id": sensor,
                    "kind": kind,
                    "group": chip,
                    "bias": float(cal.bias[i]),
                    "bias_std": std(f"{pre}_bias[{sensor}]"),
                    "bias_unit": "m/s^2" if kind == "accelerometer" else "rad/s",
                    "bias_drift": float(cal.bias_drift[i]),
                    "bias_drift_std": std(f"{pre}_drift[{sensor}]"),
                    "scale_factor": float(cal.scale_factor[i]),
                    "scale_factor_std": std(f"{pre}_scale[{sensor}]"),
                    "direction": [float(v) for v in cal.directions[i]],
                    "gain": [float(v) for v in cal.gain([i])[0]],
                    "gain_std": [std(f"{pre}_gain_{c}[{sensor}]") for c in "xyz"],
                    "nominal_direction": [float(v) for v in self.layout.directions[i]],
                    "position_m": [float(v) for v in cal.positions[i]] if determined else None,
                    "position_std": [std(n) for n in pos] if determined else None,
                    "nominal_position_m": [float(v) for v in self.layout.positions[i]],
                }
            )
        finite = np.isfinite(self.std)
        return {
            "format": CALIBRATION_FORMAT,
            "version": CALIBRATION_VERSION_SELF,
            "status": "failed" if self.failed else "ok",
            "failures": list(self.failures),
            "layout": {
                "name": self.layout.name,
                "content_hash": cal.layout_hash,
                "length_unit": "m",
                "cube_edge": self.layout.cube_edge,
                "n_sensors": self.layout.n_sensors,
            },
            "gauge": self.gauge,
            "gravity": {
                "value_mps2": self.gravity,
                "std": self.gravity_std,
                "fitted": self.gravity_fitted,
                "note": (
                    "fitted in the gauge 'mean accelerometer scale factor nominal'; its "
                    "absolute accuracy is that of the datasheet sensitivity"
                    if self.gravity_fitted
                    else "given"
                ),
            },
            "t_ref_s": self.t_ref,
            "sensor": self.limits.to_dict(),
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
                "static_chi2": self.static_chi2,
                "static_dof": self.static_dof,
                "static_reduced_chi2": self.static_reduced_chi2,
                "acceptance_reduced_chi2": list(QualityGate().reduced_chi2),
                "dynamic_noise_scale": dict(self.dynamic_scale),
                "dynamic_samples_used": self.dynamic_samples[0],
                "dynamic_samples_available": self.dynamic_samples[1],
                "noise_std": [float(v) for v in self.noise_std],
                "static_poses": len(self.intervals),
            },
            "static_intervals": [
                {"start_s": a, "stop_s": b, "samples": int(n)} for (a, b, n) in self.intervals
            ],
            "report": self.report,
            "provenance": dict(provenance or {}),
        }


def self_calibrate(
    layout: Layout,
    recording,
    intervals,
    *,
    gravity: float | None = None,
    drift: bool = True,
    dynamic: bool = True,
    max_samples: int = 1500,
    trim_s: float = 0.5,
    block_s: float = 1.0,
    margin_s: float = 0.5,
    gate: QualityGate | None = None,
    max_steps: int = 60,
    gyro_floor: float = EARTH_RATE,
) -> SelfCalibrationFit:
    """Fit every element's bias, gain and drift, the chip positions and gravity.

    Args:
        layout: the nominal layout in metres, accelerometers and gyros grouped
            into chips (the position of a chip is shared by its elements).
        recording: a recording of it (``t`` (T,) s, ``readings`` (T, N) SI in
            layout order, ``clipped`` (T, N) bool; ``gfopt.recording.Recording``).
        intervals: its static intervals, ``(start, stop)`` sample indices (stop
            exclusive) or objects with ``start``/``stop``
            (``gfopt.recording.find_static_intervals``).
        gravity: local gravity (m/s^2); ``None`` fits it in the gauge 'mean
            accelerometer scale factor nominal' (module docstring).
        drift: fit a linear drift of every bias (else biases are constant and
            drift shows in chi2 and the per-pose residuals).
        dynamic: use the dynamic phase (positions, gyro gains).  Without it
            these stay nominal and are reported undetermined.
        max_samples: dynamic samples used at the most (evenly sub-sampled).
        trim_s: seconds dropped at both ends of every static interval.
        block_s: block length for the pose means' std (slow noise).
        margin_s: dynamic samples closer than this to a static interval are not used.
        gate: the quality gate (:class:`QualityGate`).
        max_steps: Levenberg-Marquardt iterations per stage at the most.
        gyro_floor: error floor (rad/s) added in quadrature to the std of a
            static gyro mean: the earth rate, which the model omits (0 for a
            simulation without it).

    Returns:
        a :class:`SelfCalibrationFit`; its ``failures`` say whether the gate
        refused it (the caller decides whether to write it).

    Raises:
        GfoptError: a layout not in metres, readings of the wrong width, a
            gravity that is not a positive number.
    """
    gate = gate or QualityGate()
    where = getattr(recording, "source", "recording")
    if layout.length_unit != "m":
        raise GfoptError(
            f"layout is in {layout.length_unit!r} units; calibrate in metres",
            where=f"layout {layout.name}",
        )
    t = np.asarray(recording.t, dtype=np.float64)
    x = np.asarray(recording.readings, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != layout.n_sensors:
        raise GfoptError(
            f"recording has {x.shape[-1]} readings per sample, layout {layout.name} "
            f"has {layout.n_sensors} elements",
            where=where,
        )
    clipped = getattr(recording, "clipped", None)
    clipped = np.zeros(x.shape, bool) if clipped is None else np.asarray(clipped, bool)
    clipped = clipped | ~np.isfinite(x)
    x = np.where(np.isfinite(x), x, 0.0)
    if gravity is not None and not (math.isfinite(gravity) and gravity > 0):
        raise GfoptError(f"must be a positive number, got {gravity}", where="--gravity")
    ai = np.array(layout.accelerometer_indices)
    gi = np.array(layout.gyro_indices, dtype=np.int64)
    na, ng = len(ai), len(gi)
    ivs = _intervals(intervals)
    st = _static_means(t, x, clipped, ivs, trim_s, block_s)
    K = len(st.mean)
    failures: list[str] = []
    if K < MIN_STATIC_POSES:
        raise GfoptError(
            f"too few static poses: {K} found (calibration needs at least {MIN_STATIC_POSES}); "
            "record more orientations at rest, or loosen the static thresholds",
            where=where,
        )

    # chips holding accelerometers: their positions are fitted
    chip_of = [layout.chips[i] or layout.ids[i] for i in range(layout.n_sensors)]
    chips = list(dict.fromkeys(chip_of[i] for i in ai))
    nc = len(chips)
    chip_index = np.array([chips.index(chip_of[i]) for i in ai])
    r0_c = np.array([layout.positions[ai[chip_index == c][0]] for c in range(nc)])
    theta0_a = np.asarray(layout.directions)[ai]
    theta0_g = np.asarray(layout.directions)[gi] if ng else np.zeros((0, 3))

    # dynamic samples
    moving = np.ones(len(t), bool)
    for a, b in ivs:
        lo, hi = t[a] - margin_s, t[b - 1] + margin_s
        moving &= ~((t >= lo) & (t <= hi))
    usable = moving & ~clipped.any(axis=1)
    if ng:
        # motion: the gyros (bias removed roughly) above 10 x their static noise
        wg = x[:, gi] - st.mean[:, gi].mean(0)
        usable &= np.max(np.abs(wg), axis=1) > 10 * st.noise[gi].max()
    avail = np.flatnonzero(usable)
    use_dynamic = dynamic and ng > 0
    if use_dynamic and len(avail) < MIN_DYNAMIC_SAMPLES:
        failures.append(
            f"no usable dynamic phase: {len(avail)} moving samples without clipping (at least "
            f"{MIN_DYNAMIC_SAMPLES} needed): positions and gyro gains are not determined"
        )
        use_dynamic = False
    if len(avail) > max_samples:
        pick = avail[np.round(np.linspace(0, len(avail) - 1, max_samples)).astype(int)]
    else:
        pick = avail
    if not use_dynamic:
        pick = pick[:0]

    if drift and not use_dynamic and K < MIN_STATIC_POSES_DRIFT:
        failures.append(
            f"{K} static poses cannot separate a bias drift from the poses without a dynamic "
            f"phase (at least {MIN_STATIC_POSES_DRIFT} needed): record more poses or fit no drift"
        )
    fit_gravity = gravity is None
    params = _Params(na, ng, nc if use_dynamic else 0, K, fit_gravity, drift)
    P = params.size
    t_ref = float(np.sum(st.t_mid * st.count) / np.sum(st.count))

    # initial values: poses from the nominal directions, gravity from the mean |f|
    ma = st.mean[:, ai]
    f0 = np.linalg.lstsq(theta0_a, (ma - ma.mean(0) * 0).T, rcond=None)[0].T
    G0 = float(gravity) if gravity is not None else float(np.median(np.linalg.norm(f0, axis=1)))
    u0 = f0 / np.linalg.norm(f0, axis=1, keepdims=True)
    e1, e2 = _tangent(u0)
    ar = lambda v: np.asarray(v, dtype=np.int64)
    D = {
        "theta0_a": theta0_a,
        "G0": np.float64(G0),
        "u0": u0,
        "e1": e1,
        "e2": e2,
        "tk": st.t_mid - t_ref,
        "ma": ma,
        "sa": st.std_mean[:, ai],
        "mg": st.mean[:, gi] if ng else np.zeros((K, 0)),
        "sg": np.sqrt(st.std_mean[:, gi] ** 2 + gyro_floor**2) if ng else np.ones((K, 0)),
        "i_gain_a": ar(params.idx("acc_gain")).reshape(na, 3),
        "i_bias_a": ar(params.idx("acc_bias")),
        "i_drift_a": ar(params.idx("acc_drift") if drift else [params.dummy] * na),
        "i_grav": ar(params.idx("gravity") if fit_gravity else [params.dummy])[0],
        "i_pose": ar(params.idx("pose")),
        "i_bias_g": ar(params.idx("gyro_bias") if ng else []),
        "i_drift_g": ar(params.idx("gyro_drift") if (drift and ng) else [params.dummy] * ng),
    }
    Zs = _gauge(params, theta0_a, r0_c, fit_gravity, False)
    # The static stage leaves the dynamic-only parameters fixed.
    dyn_only = np.zeros(P, bool)
    for name in ("gyro_gain", "dr"):
        dyn_only[params.sl[name]] = True
    Zs_static = _restrict(Zs, dyn_only)
    D_dyn_dummy = _dynamic_data(
        params,
        np.zeros((0,), int),
        t,
        x,
        ai,
        gi,
        chip_index,
        theta0_a,
        theta0_g,
        r0_c,
        st,
        t_ref,
        {"accelerometer": 1.0, "gyro": 1.0},
        drift,
        use_dynamic,
    )
    theta = np.zeros(P)
    Dall = {**D, **D_dyn_dummy}
    fns = _compiled()
    theta, _, cost, conv1, steps1 = _lm(
        fns, theta, np.zeros((0, 9)), Dall, Zs_static, False, max_steps
    )
    steps, converged = steps1, conv1
    scale = {"accelerometer": 1.0, "gyro": 1.0}
    Z = np.zeros((0, 9))
    if use_dynamic:
        Zg = _gauge(params, theta0_a, r0_c, fit_gravity, True)
        Dd = _dynamic_data(
            params,
            pick,
            t,
            x,
            ai,
            gi,
            chip_index,
            theta0_a,
            theta0_g,
            r0_c,
            st,
            t_ref,
            scale,
            drift,
            True,
        )
        Dall = {**D, **Dd}
        Z = _initial_locals(theta, params, Dall, pick, t, x, ai, gi, theta0_g, st, t_ref)
        fns = _compiled()
        for _ in range(2):  # the noise factors by ML, then refit with them
            theta, Z, cost, conv2, steps2 = _lm(fns, theta, Z, Dall, Zg, True, max_steps)
            steps += steps2
            ra, rg = (np.asarray(v) for v in fns["dyn_res"](theta, Z, _j(Dall)))
            nloc = 9 * len(pick)
            na_res, ng_res = np.count_nonzero(Dall["wa"]), np.count_nonzero(Dall["wg"])
            share = nloc / max(na_res + ng_res, 1)
            fa = math.sqrt(ra @ ra / max(na_res * (1 - share), 1))
            fg = math.sqrt(rg @ rg / max(ng_res * (1 - share), 1))
            scale = {"accelerometer": scale["accelerometer"] * fa, "gyro": scale["gyro"] * fg}
            Dall["wa"] = Dall["wa"] / fa
            Dall["wg"] = Dall["wg"] / fg
        converged = converged and conv2
        Zgauge = Zg
    else:
        Zgauge = Zs_static
    return _finish(
        layout,
        params,
        theta,
        Z,
        Dall,
        fns,
        Zgauge,
        use_dynamic,
        converged,
        steps,
        st,
        ai,
        gi,
        chips,
        chip_index,
        r0_c,
        theta0_a,
        theta0_g,
        G0,
        fit_gravity,
        drift,
        t_ref,
        scale,
        (len(pick), len(avail)),
        failures,
        gate,
        t,
    )


def _j(D):
    import jax.numpy as jnp

    return {k: jnp.asarray(v) for k, v in D.items()}


def _restrict(Z: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """A basis of the columns of `Z`'s span that leave the `fixed` coordinates at zero."""
    if not fixed.any():
        return Z
    A = Z[fixed]
    _, sv, vt = np.linalg.svd(A, full_matrices=True)
    rank = int(np.sum(sv > 1e-12 * (sv[0] if len(sv) else 1)))
    return Z @ vt[rank:].T


def _dynamic_data(
    params,
    pick,
    t,
    x,
    ai,
    gi,
    chip_index,
    theta0_a,
    theta0_g,
    r0_c,
    st,
    t_ref,
    scale,
    drift,
    with_dr,
):
    na, ng = len(ai), len(gi)
    i_qa = np.zeros((na, 8), np.int64)
    base_a = np.zeros((na, 8))
    for k in range(na):
        c = chip_index[k]
        i_qa[k] = (
            params.idx("acc_gain", k, 3)
            + [params.idx("acc_bias")[k]]
            + [params.idx("acc_drift")[k] if drift else params.dummy]
            + (params.idx("dr", c, 3) if with_dr else [params.dummy] * 3)
        )
        base_a[k, :3] = theta0_a[k]
        base_a[k, 5:] = r0_c[c]
    i_qg = np.zeros((ng, 5), np.int64)
    base_g = np.zeros((ng, 5))
    for k in range(ng):
        i_qg[k] = (
            params.idx("gyro_gain", k, 3)
            + [params.idx("gyro_bias")[k]]
            + [params.idx("gyro_drift")[k] if drift else params.dummy]
        )
        base_g[k, :3] = theta0_g[k]
    A = x[np.ix_(pick, ai)]
    Y = x[np.ix_(pick, gi)] if ng else np.zeros((len(pick), 0))
    wa = np.broadcast_to(1.0 / (st.noise[ai] * scale["accelerometer"]), A.shape).copy()
    wg = (
        np.broadcast_to(1.0 / (st.noise[gi] * scale["gyro"]), Y.shape).copy()
        if ng
        else np.zeros(Y.shape)
    )
    return {
        "i_qa": i_qa,
        "base_a": base_a,
        "i_qg": i_qg,
        "base_g": base_g,
        "A": A,
        "Y": Y,
        "wa": wa,
        "wg": wg,
        "tau": t[pick] - t_ref,
    }


def _initial_locals(theta, params, D, pick, t, x, ai, gi, theta0_g, st, t_ref):
    """w from the gyros (nominal gains, static biases), wdot by differences, p by least squares."""
    th = np.concatenate([theta, [0.0]])
    c, e = th[D["i_qg"][:, 3]], th[D["i_qg"][:, 4]]
    Yall = x[:, gi] - c - e * (t - t_ref)[:, None]
    H = D["base_g"][:, :3] + th[D["i_qg"][:, :3]]
    w_all = np.linalg.lstsq(H, Yall.T, rcond=None)[0].T  # (T, 3)
    wd_all = np.gradient(w_all, t, axis=0)
    w, wd = w_all[pick], wd_all[pick]
    qa = D["base_a"] + th[D["i_qa"]]
    g, b, d, r = qa[:, :3], qa[:, 3], qa[:, 4], qa[:, 5:]
    A = D["A"] - b - d * D["tau"][:, None]
    rot = np.cross(wd[:, None, :], r[None]) + np.cross(
        w[:, None, :], np.cross(w[:, None, :], r[None])
    )
    rest = A - np.einsum("ik,tik->ti", g, rot)
    p = np.linalg.lstsq(g, rest.T, rcond=None)[0].T
    return np.concatenate([w, wd, p], axis=1)


def _finish(
    layout,
    params,
    theta,
    Z,
    D,
    fns,
    Zg,
    use_dynamic,
    converged,
    steps,
    st,
    ai,
    gi,
    chips,
    chip_index,
    r0_c,
    theta0_a,
    theta0_g,
    G0,
    fit_gravity,
    drift,
    t_ref,
    scale,
    samples,
    failures,
    gate,
    t,
):
    ids = layout.ids
    na, ng, nc = len(ai), len(gi), len(chips)
    Dj = _j(D)
    # the reduced Fisher matrix: the undamped Schur complement in the gauge
    F = np.asarray(fns["step"](theta, Z, Dj, 0.0, Zg, use_dynamic)[2])
    rs = np.asarray(fns["static_res"](theta, Dj))
    static_chi2 = float(rs @ rs)
    chi2 = static_chi2
    nres = len(rs)
    if use_dynamic:
        ra, rg = (np.asarray(v) for v in fns["dyn_res"](theta, Z, Dj))
        chi2 += float(ra @ ra + rg @ rg)
        nres += int(np.count_nonzero(D["wa"]) + np.count_nonzero(D["wg"]))
    vals, vecs = np.linalg.eigh(F)
    keep = vals > RANK_TOL * vals[-1]
    cov_y = (vecs[:, keep] / vals[keep]) @ vecs[:, keep].T
    null = vecs[:, ~keep]
    nloc = Z.size
    dof = int(nres - np.sum(keep) - nloc)
    # static dof: static residuals less the parameters the statics fix
    # (the gauge conditions: 3 rotations, and the mean scale when gravity is fitted)
    n_static_par = (4 + drift) * na + 2 * len(st.mean) - 3 + (1 + drift) * ng
    static_dof = int(len(rs) - n_static_par)
    inflate = max(1.0, chi2 / max(dof, 1))
    cov_th = inflate * Zg @ cov_y @ Zg.T
    leak_th = Zg @ null if null.shape[1] else np.zeros((params.size, 0))

    # reported parameters: linear functions of theta (value, gradient row)
    names, values, rows = [], [], []

    def add(name, value, row):
        names.append(name)
        values.append(float(value))
        rows.append(row)

    def unit_row(k):
        r = np.zeros(params.size)
        if k < params.size:
            r[k] = 1.0
        return r

    sl = params.sl
    ga = theta0_a + theta[sl["acc_gain"]].reshape(na, 3)
    for k, i in enumerate(ai):
        gk = ga[k]
        gidx = params.idx("acc_gain", k, 3)
        for c, axis in enumerate("xyz"):
            add(f"acc_gain_{axis}[{ids[i]}]", gk[c], unit_row(gidx[c]))
        norm = np.linalg.norm(gk)
        row = np.zeros(params.size)
        row[gidx] = gk / norm
        add(f"acc_scale[{ids[i]}]", norm - 1, row)
        mis, mrow = _misalignment(gk, theta0_a[k], gidx, params.size)
        add(f"acc_misalignment[{ids[i]}]", mis, mrow)
        add(f"acc_bias[{ids[i]}]", theta[sl["acc_bias"]][k], unit_row(params.idx("acc_bias")[k]))
        if drift:
            add(
                f"acc_drift[{ids[i]}]",
                theta[sl["acc_drift"]][k],
                unit_row(params.idx("acc_drift")[k]),
            )
    hg = theta0_g + theta[sl["gyro_gain"]].reshape(ng, 3) if ng else np.zeros((0, 3))
    for k, i in enumerate(gi):
        hk = hg[k]
        hidx = params.idx("gyro_gain", k, 3)
        if use_dynamic:
            for c, axis in enumerate("xyz"):
                add(f"gyro_gain_{axis}[{ids[i]}]", hk[c], unit_row(hidx[c]))
            norm = np.linalg.norm(hk)
            row = np.zeros(params.size)
            row[hidx] = hk / norm
            add(f"gyro_scale[{ids[i]}]", norm - 1, row)
            mis, mrow = _misalignment(hk, theta0_g[k], hidx, params.size)
            add(f"gyro_misalignment[{ids[i]}]", mis, mrow)
        add(f"gyro_bias[{ids[i]}]", theta[sl["gyro_bias"]][k], unit_row(params.idx("gyro_bias")[k]))
        if drift:
            add(
                f"gyro_drift[{ids[i]}]",
                theta[sl["gyro_drift"]][k],
                unit_row(params.idx("gyro_drift")[k]),
            )
    r_c = r0_c.copy()
    if use_dynamic:
        r_c = r0_c + theta[sl["dr"]].reshape(nc, 3)
        for c, chip in enumerate(chips):
            for a, axis in enumerate("xyz"):
                add(f"position_{axis}[{chip}]", r_c[c, a], unit_row(params.idx("dr", c, 3)[a]))
    G = G0 + (theta[sl["gravity"]][0] if fit_gravity else 0.0)
    if fit_gravity:
        add("gravity", G, unit_row(sl["gravity"].start))
    R = np.array(rows)
    cov = R @ cov_th @ R.T
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    leak = np.abs(R @ leak_th).max(axis=1) if leak_th.shape[1] else np.zeros(len(names))
    undet = leak > 1e-6 * np.maximum(np.linalg.norm(R, axis=1), 1e-300)
    std[undet] = np.nan
    undetermined = [n for n, u in zip(names, undet) if u]
    if not use_dynamic:
        undetermined += [f"position_{a}[{c}]" for c in chips for a in "xyz"]
        undetermined += [f"gyro_gain_{a}[{ids[i]}]" for i in gi for a in "xyz"]
    index = {n: k for k, n in enumerate(names)}

    # the Calibration
    N = layout.n_sensors
    bias = np.zeros(N)
    bdrift = np.zeros(N)
    scale_f = np.zeros(N)
    dirs = np.asarray(layout.directions, dtype=np.float64).copy()
    pos = np.asarray(layout.positions, dtype=np.float64).copy()
    for k, i in enumerate(ai):
        bias[i] = theta[sl["acc_bias"]][k]
        bdrift[i] = theta[sl["acc_drift"]][k] if drift else 0.0
        scale_f[i] = np.linalg.norm(ga[k]) - 1
        dirs[i] = ga[k] / np.linalg.norm(ga[k])
        pos[i] = r_c[chip_index[k]]
    for k, i in enumerate(gi):
        bias[i] = theta[sl["gyro_bias"]][k]
        bdrift[i] = theta[sl["gyro_drift"]][k] if drift else 0.0
        if use_dynamic:
            scale_f[i] = np.linalg.norm(hg[k]) - 1
            dirs[i] = hg[k] / np.linalg.norm(hg[k])

    # report: per pose and per element
    report = _report(
        layout, st, D, rs, theta, ai, gi, chips, chip_index, G, ga, t_ref, drift, params
    )
    if use_dynamic:
        report["dynamic"] = _dynamic_report(layout, ai, gi, D, ra, rg, scale)

    # the quality gate
    failures = list(failures)
    if not converged:
        failures.append(f"the fit did not converge in {steps} steps")
    lo, hi = gate.reduced_chi2
    red = static_chi2 / max(static_dof, 1)
    if not lo <= red <= hi:
        worst = report["worst_pose"]
        failures.append(
            f"static chi2/dof = {red:.2f} outside [{lo:g}, {hi:g}]; worst pose {worst['pose']} "
            f"(t = {worst['start_s']:.1f}..{worst['stop_s']:.1f} s, {worst['acc_rms_mg']:.3f} mg rms, "
            f"element {worst['acc_max_element']}); worst element {report['worst_element']['id']}"
        )
    for f, v in scale.items():
        if v > gate.max_dynamic_scale:
            failures.append(
                f"dynamic {f} residuals are {v:.0f} x the static noise (> "
                f"{gate.max_dynamic_scale:g}): the rigid-body model does not fit the motion"
            )
    lim = gate.limits
    checks = [
        ("acc_bias", lim.acc_bias_mps2, "m/s^2"),
        ("acc_scale", lim.acc_scale, ""),
        ("acc_misalignment", lim.acc_misalignment_rad, "rad"),
        ("gyro_bias", lim.gyro_bias_rps, "rad/s"),
        ("gyro_scale", lim.gyro_scale, ""),
        ("gyro_misalignment", lim.gyro_misalignment_rad, "rad"),
    ]
    for prefix, limit, unit in checks:
        bad = [
            (n, v) for n, v in zip(names, values) if n.startswith(prefix + "[") and abs(v) > limit
        ]
        if bad:
            n, v = max(bad, key=lambda nv: abs(nv[1]))
            failures.append(
                f"{n} = {v:.4g} {unit} beyond the {lim.name} limit {limit:.4g} {unit}"
                + (f" ({len(bad)} parameters)" if len(bad) > 1 else "")
            )
    if use_dynamic:
        # poorly determined: the recording's motion fixes a position to worse than a
        # tenth of the array's size, or a gyro scale factor to worse than its datasheet limit
        size = float(np.sqrt(np.mean(np.sum((r0_c - r0_c.mean(0)) ** 2, axis=1))))
        weak = [
            (n, sd)
            for n, sd in zip(names, std)
            if math.isfinite(sd)
            and (
                (n.startswith("position_") and sd > 0.1 * size)
                or (n.startswith("gyro_scale[") and sd > lim.gyro_scale)
            )
        ]
        if weak:
            n, sd = max(weak, key=lambda v: v[1])
            failures.append(
                f"the dynamic phase hardly determines {len(weak)} parameters (e.g. {n}, sigma "
                f"{sd:.3g}): turn the board faster (positions need 0.1 x the array's size, gyro "
                f"scales the {lim.name} tolerance), or use --static-only"
            )
    real_undet = [
        n
        for n in undetermined
        if not (not use_dynamic and (n.startswith("position") or n.startswith("gyro_gain")))
    ]
    if real_undet:
        failures.append(
            f"the recording does not determine {', '.join(real_undet[:4])}"
            + (f" and {len(real_undet) - 4} more" if len(real_undet) > 4 else "")
        )
    status = "failed" if failures else "ok"
    cal = Calibration(
        layout_hash=layout.content_hash(),
        layout_name=layout.name,
        ids=tuple(ids),
        bias=bias,
        scale_factor=scale_f,
        directions=dirs,
        positions=pos,
        positions_determined=use_dynamic,
        kinds=tuple(layout.kinds),
        bias_drift=bdrift,
        t_ref=t_ref,
        gravity=float(G),
        status=status,
        failures=tuple(failures),
    )
    gauge = GAUGE_SELF.format(
        scale="mean accelerometer scale factor nominal (gravity fitted)"
        if fit_gravity
        else f"absolute (gravity given: {G0:.6g} m/s^2)"
    )
    intervals = [(a, b, int(n)) for (a, b, _, _), n in zip(st.bounds, st.count)]
    return SelfCalibrationFit(
        calibration=cal,
        names=tuple(names),
        estimate=np.array(values),
        std=std,
        covariance=cov,
        undetermined=tuple(undetermined),
        converged=bool(converged),
        steps=int(steps),
        chi2=chi2,
        dof=dof,
        static_chi2=static_chi2,
        static_dof=static_dof,
        dynamic_scale=scale,
        dynamic_samples=samples,
        intervals=intervals,
        report=report,
        gravity=float(G),
        gravity_std=(
            float(std[index["gravity"]])
            if fit_gravity and math.isfinite(std[index["gravity"]])
            else None
        ),
        gravity_fitted=fit_gravity,
        failures=tuple(failures),
        layout=layout,
        limits=lim,
        gauge=gauge,
        noise_std=st.noise,
        t_ref=t_ref,
    )


def _misalignment(g, theta0, gidx, P):
    """Angle between gain vector `g` and the nominal direction, and its gradient row."""
    n = np.linalg.norm(g)
    c = np.clip(g @ theta0 / n, -1, 1)
    ang = float(np.arccos(c))
    row = np.zeros(P)
    perp = g / n - c * theta0
    s = np.linalg.norm(perp)
    if s > 1e-15:
        # d ang / d g = -(theta0 - c g/n) / (n sin ang)
        row[gidx] = -(theta0 - c * g / n) / (n * max(math.sin(ang), 1e-15))
    return ang, row


def _report(layout, st, D, rs, theta, ai, gi, chips, chip_index, G, ga, t_ref, drift, params):
    """Static residuals per pose and element (mg, deg/s) and per triad."""
    from gfopt import units

    K = len(st.mean)
    na, ng = len(ai), len(gi)
    wa = rs[: K * na].reshape(K, na)
    res_a = wa * D["sa"]  # m/s^2
    res_g = (rs[K * na :].reshape(K, ng) * D["sg"]) if ng else np.zeros((K, 0))
    mg, dps = units.mps2_to_mg(1.0), 180 / math.pi
    ids = layout.ids
    poses = []
    for k in range(K):
        j = int(np.argmax(np.abs(res_a[k])))
        poses.append(
            {
                "pose": k,
                "start_s": st.bounds[k][0],
                "stop_s": st.bounds[k][1],
                "samples": int(st.count[k]),
                "acc_rms_mg": float(np.sqrt(np.mean(res_a[k] ** 2)) * mg),
                "acc_max_mg": float(abs(res_a[k, j]) * mg),
                "acc_max_element": ids[ai[j]],
                "gyro_rms_dps": float(np.sqrt(np.mean(res_g[k] ** 2)) * dps) if ng else None,
                "whitened_rms": float(np.sqrt(np.mean(wa[k] ** 2))),
            }
        )
    elements = []
    for k, i in enumerate(ai):
        elements.append(
            {
                "id": ids[i],
                "kind": "accelerometer",
                "static_rms": float(np.sqrt(np.mean(res_a[:, k] ** 2)) * mg),
                "unit": "mg",
                "whitened_rms": float(np.sqrt(np.mean(wa[:, k] ** 2))),
                "noise_per_sample": float(st.noise[i] * mg),
            }
        )
    for k, i in enumerate(gi):
        elements.append(
            {
                "id": ids[i],
                "kind": "gyro",
                "static_rms": float(np.sqrt(np.mean(res_g[:, k] ** 2)) * dps),
                "unit": "deg/s",
                "noise_per_sample": float(st.noise[i] * dps),
            }
        )
    triads = []
    for c, chip in enumerate(chips):
        cols = np.flatnonzero(chip_index == c)
        triads.append(
            {"chip": chip, "static_rms_mg": float(np.sqrt(np.mean(res_a[:, cols] ** 2)) * mg)}
        )
    worst_pose = max(poses, key=lambda p: p["whitened_rms"])
    worst_el = max(elements[:na], key=lambda e: e["whitened_rms"])
    return {
        "poses": poses,
        "elements": elements,
        "triads": triads,
        "worst_pose": worst_pose,
        "worst_element": {"id": worst_el["id"], "static_rms_mg": worst_el["static_rms"]},
    }


def _dynamic_report(layout, ai, gi, D, ra, rg, scale):
    from gfopt import units

    M = D["A"].shape[0]
    ra = ra.reshape(M, -1) / np.where(D["wa"] > 0, D["wa"], 1)
    rg = rg.reshape(M, -1) / np.where(D["wg"] > 0, D["wg"], 1) if len(gi) else np.zeros((M, 0))
    mg, dps = units.mps2_to_mg(1.0), 180 / math.pi
    return {
        "samples": int(M),
        "noise_scale": dict(scale),
        "acc_rms_mg": {
            layout.ids[i]: float(np.sqrt(np.mean(ra[:, k] ** 2)) * mg) for k, i in enumerate(ai)
        },
        "gyro_rms_dps": {
            layout.ids[i]: float(np.sqrt(np.mean(rg[:, k] ** 2)) * dps) for k, i in enumerate(gi)
        },
    }


def self_calibration_truth(
    layout: Layout, truth, t_ref: float, *, gravity_fitted: bool = True, dynamic: bool = True
) -> dict[str, float]:
    """The true unit of a simulated handheld run written in the self-calibration's gauge.

    `truth` is a :class:`gfopt.simulate.HandheldTruth` (``sensitivity``,
    ``positions``, ``bias``, ``drift_rate``, ``gravity``).  The true frame is
    rotated so that ``sum_i theta0_i x Q s_i = 0`` over the accelerometers;
    with gravity fitted, the accelerometer gains are divided (and gravity
    multiplied) by their mean nominal-direction component; the positions are
    shifted and scaled to the gauge's mean and size, and the gyro gains scaled
    to match (``h sqrt(mu / lambda)``).  Biases are the true ones at `t_ref`.
    Returns ``{parameter name: value}`` with the names of :class:`SelfCalibrationFit`.
    """
    from gfopt.simulate._sensor import _small_rotation

    ids = layout.ids
    ai = np.array(layout.accelerometer_indices)
    gi = np.array(layout.gyro_indices, dtype=np.int64)
    theta0 = np.asarray(layout.directions)
    s = np.asarray(truth.sensitivity, dtype=np.float64)
    sa = s[ai]

    def cond(phi):
        Q = _small_rotation(phi[None])[0]
        return np.cross(theta0[ai], sa @ Q.T).sum(0)

    phi = np.zeros(3)
    for _ in range(30):
        f = cond(phi)
        if np.max(np.abs(f)) < 1e-15:
            break
        Jc = np.column_stack([(cond(phi + 1e-7 * e) - f) / 1e-7 for e in np.eye(3)])
        phi = phi - np.linalg.solve(Jc, f)
    Q = _small_rotation(phi[None])[0]
    lam = float(np.mean(np.sum(theta0[ai] * (sa @ Q.T), axis=1))) if gravity_fitted else 1.0
    ga = sa @ Q.T / lam
    chip_of = [layout.chips[i] or ids[i] for i in range(layout.n_sensors)]
    chips = list(dict.fromkeys(chip_of[i] for i in ai))
    r_true = np.array([truth.positions[[i for i in ai if chip_of[i] == c][0]] for c in chips]) @ Q.T
    r0 = np.array([layout.positions[[i for i in ai if chip_of[i] == c][0]] for c in chips])
    mu = 1.0
    if dynamic:
        d0 = r0 - r0.mean(0)
        mu = float(np.sum(d0 * d0) / np.sum(d0 * (r_true - r_true.mean(0))))
    r = mu * (r_true - r_true.mean(0)) + r0.mean(0)
    hg = s[gi] @ Q.T * math.sqrt(mu / lam) if len(gi) else np.zeros((0, 3))
    bias = np.asarray(truth.bias([t_ref]))[0]
    drift = np.asarray(truth.drift_rate)
    out: dict[str, float] = {}
    for k, i in enumerate(ai):
        for c, axis in enumerate("xyz"):
            out[f"acc_gain_{axis}[{ids[i]}]"] = float(ga[k, c])
        out[f"acc_scale[{ids[i]}]"] = float(np.linalg.norm(ga[k]) - 1)
        out[f"acc_misalignment[{ids[i]}]"] = float(
            np.arccos(np.clip(ga[k] @ theta0[i] / np.linalg.norm(ga[k]), -1, 1))
        )
        out[f"acc_bias[{ids[i]}]"] = float(bias[i])
        out[f"acc_drift[{ids[i]}]"] = float(drift[i])
    for k, i in enumerate(gi):
        for c, axis in enumerate("xyz"):
            out[f"gyro_gain_{axis}[{ids[i]}]"] = float(hg[k, c])
        out[f"gyro_scale[{ids[i]}]"] = float(np.linalg.norm(hg[k]) - 1)
        out[f"gyro_misalignment[{ids[i]}]"] = float(
            np.arccos(np.clip(hg[k] @ theta0[i] / np.linalg.norm(hg[k]), -1, 1))
        )
        out[f"gyro_bias[{ids[i]}]"] = float(bias[i])
        out[f"gyro_drift[{ids[i]}]"] = float(drift[i])
    for c, chip in enumerate(chips):
        for a, axis in enumerate("xyz"):
            out[f"position_{axis}[{chip}]"] = float(r[c, a])
    out["gravity"] = float(truth.gravity * lam)
    return out
