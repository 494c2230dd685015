"""The calibration of one built unit: what it holds, how it corrects readings, its file.

A :class:`Calibration` holds, per element ``i`` (accelerometer or gyro), the
bias ``b_i`` (m/s^2 or rad/s), its drift ``d_i`` (per second, about
``t_ref``), the scale-factor error ``s_i``, the sensing direction ``theta_i``
and the position ``r_i`` of the unit as built.  The element's gain vector is
``(1 + s_i) theta_i``: for a triad the three gain vectors are the rows of its
full 3 x 3 gain (scale factors and misalignment).  It corrects a reading as
``(a_i - b_i - d_i (t - t_ref)) / (1 + s_i)`` (the drift only when times are
given) and hands the estimators the as-built layout (``r_i``, ``theta_i``).
It belongs to one layout: the nominal layout in metres, named by
:meth:`gfopt.Layout.content_hash`.

Files: version 1 (the rate-table calibration, accelerometers only) and
version 2 (table-free self-calibration: gyros, drift, gravity, the quality
verdict and the residual report).  A calibration whose quality gate failed
(written with ``gfopt calibrate --force``) has ``status == "failed"``;
:func:`read_calibration` refuses it unless asked, and
:meth:`Calibration.check_usable` raises for it.
"""

from __future__ import annotations

import dataclasses
import json
from importlib import resources
from pathlib import Path

import numpy as np

from gfopt import _display
from gfopt._atomic import write_text_atomic
from gfopt.errors import FormatError, GfoptError
from gfopt.layout import Layout

__all__ = [
    "CALIBRATION_FORMAT",
    "CALIBRATION_VERSION",
    "Calibration",
    "calibration_schema",
    "read_calibration",
    "tilt_basis",
    "write_calibration",
]

CALIBRATION_FORMAT = "gfopt-calibration"
CALIBRATION_VERSION = 1
#: The version written by the table-free self-calibration (gyros, drift, gate).
CALIBRATION_VERSION_SELF = 2
#: Versions :func:`read_calibration` reads.
CALIBRATION_VERSIONS = (1, 2)


def tilt_basis(directions) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``(u, v)`` perpendicular to each direction, ``v = theta x u``.

    A direction's tilt ``(alpha, beta)`` means
    ``theta' = normalise(theta + alpha u + beta v)``.
    """
    d = np.asarray(directions, dtype=np.float64)
    helper = np.where(np.abs(d[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    u = np.cross(d, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(d, u)


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Per-element corrections of one unit (SI units).

    Attributes:
        layout_hash: content hash of the nominal layout (in metres) it belongs to.
        layout_name: that layout's name (for messages).
        ids: element ids, layout order.
        bias: ``(N,)`` m/s^2.  scale_factor: ``(N,)`` fraction (reading = (1 + s) x true).
        directions: ``(N, 3)`` unit sensing directions as built.
        positions: ``(N, 3)`` positions as built (m); the nominal ones where
            the recording did not determine them (see `positions_determined`).
        positions_determined: whether the positions come from the recording.
        label: ``"estimated"`` (from a recording) or ``"exact"`` (the true unit,
            known only in simulation).
        record: the calibration file's content, when it came from one or from a fit.
        kinds: ``"accelerometer"`` or ``"gyro"`` per element (empty: all
            accelerometers).  A gyro's bias is in rad/s, its position unused.
        bias_drift: ``(N,)`` bias change per second (zeros when not fitted);
            applied by :meth:`correct` only when it is given the sample times.
        t_ref: the time (s, the recording's clock) at which ``bias`` holds.
        gravity: local gravity used or fitted (m/s^2), ``None`` for a
            rate-table calibration (which assumes standard gravity).
        status: ``"ok"`` or ``"failed"`` (the quality gate refused the fit).
        failures: the gate's reasons, one line each (empty when ``"ok"``).
    """

    layout_hash: str
    layout_name: str
    ids: tuple[str, ...]
    bias: np.ndarray
    scale_factor: np.ndarray
    directions: np.ndarray
    positions: np.ndarray
    positions_determined: bool = True
    label: str = "estimated"
    record: dict | None = dataclasses.field(default=None, compare=False, repr=False)
    kinds: tuple[str, ...] = ()
    bias_drift: np.ndarray | None = None
    t_ref: float = 0.0
    gravity: float | None = None
    status: str = "ok"
    failures: tuple[str, ...] = ()

    # Display (gfopt/_display.py): an HTML table, and plain text saying the same.
    __repr__ = _display.text_repr
    _repr_html_ = _display.html_repr

    def __post_init__(self) -> None:
        n = len(self.ids)
        if not self.kinds:
            object.__setattr__(self, "kinds", ("accelerometer",) * n)
        if self.bias_drift is None:
            object.__setattr__(self, "bias_drift", np.zeros(n))

    @property
    def failed(self) -> bool:
        """True when the quality gate refused this calibration."""
        return self.status != "ok"

    def check_usable(self) -> None:
        """Raise a one-line GfoptError when this calibration is marked failed.

        Every consumer (estimate, simulate, export, firmware) calls this (or
        reads the file with :func:`read_calibration`, which does) before using it.
        """
        if self.failed:
            reasons = "; ".join(self.failures) or "no reason recorded"
            raise GfoptError(
                f"calibration of {self.layout_name} is marked failed ({reasons}); "
                "recalibrate (it was written with --force)",
                where="calibration",
            )

    def gain(self, indices=None) -> np.ndarray:
        """Gain vectors ``(1 + s_i) theta_i`` (rows), for `indices` or all elements.

        For the three accelerometer (or gyro) axes of a chip this is the chip's
        full 3 x 3 gain ``T``: reading = ``T f + b``.
        """
        idx = np.arange(len(self.ids)) if indices is None else np.asarray(indices)
        return (1.0 + self.scale_factor[idx])[:, None] * self.directions[idx]

    @classmethod
    def exact(cls, run) -> Calibration:
        """The true as-built unit of a simulated run (the oracle)."""
        layout = run.layout
        return cls(
            layout_hash=layout.content_hash(),
            layout_name=layout.name,
            ids=tuple(layout.ids),
            bias=np.asarray(run.bias, dtype=np.float64),
            scale_factor=np.asarray(run.scale_factor, dtype=np.float64),
            directions=np.asarray(run.true_directions, dtype=np.float64),
            positions=np.asarray(run.true_positions, dtype=np.float64),
            label="exact",
        )

    def check_fits(self, layout: Layout) -> None:
        """Raise GfoptError unless this calibration belongs to `layout` (in metres)."""
        if layout.n_sensors != len(self.ids) or tuple(layout.ids) != self.ids:
            raise GfoptError(
                f"calibration of {self.layout_name} ({len(self.ids)} elements: "
                f"{', '.join(self.ids[:4])}...) does not fit layout {layout.name} "
                f"({layout.n_sensors} elements)",
                where="calibration",
            )
        if layout.content_hash() != self.layout_hash:
            raise GfoptError(
                f"calibration is for layout hash {self.layout_hash[:12]}..., layout "
                f"{layout.name} at this size has hash {layout.content_hash()[:12]}... "
                "(another layout, or another --edge)",
                where="calibration",
            )

    def as_built(self, layout: Layout) -> Layout:
        """The as-built layout: `layout`'s ids with this unit's positions and directions.

        Chips are dropped (the axes of a built chip are not exactly orthogonal)
        and so is the cube (a mounted element may sit just outside it).
        """
        self.check_fits(layout)
        return Layout(
            ids=layout.ids,
            positions=self.positions,
            directions=self.directions,
            kinds=layout.kinds,
            name=f"{layout.name} as built",
            length_unit="m",
        )

    def correct(self, readings, t=None) -> np.ndarray:
        """Corrected readings ``(a - b - d (t - t_ref)) / (1 + s)`` for ``(T, N)`` raw ones.

        Raw readings in SI (m/s^2 for accelerometers, rad/s for gyros), layout
        order, every element (accelerometers and gyros).  The result is each
        element's reading of the true specific force (or rate) along its
        as-built direction ``theta_i`` at its as-built position: what the
        estimators expect with :meth:`as_built`.  With `t` (``(T,)`` s, the
        recording's clock) the fitted bias drift is removed too; it describes
        the recording the calibration was made from (a later run has its own
        turn-on bias), so leave `t` out for another recording.
        """
        a = np.asarray(readings, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != len(self.ids):
            raise GfoptError(
                f"readings have shape {a.shape}, expected (T, {len(self.ids)})", where="readings"
            )
        bias = self.bias
        if t is not None and np.any(self.bias_drift):
            tt = np.asarray(t, dtype=np.float64).reshape(-1, 1)
            bias = bias + self.bias_drift * (tt - self.t_ref)
        return (a - bias) / (1.0 + self.scale_factor)

    def apply(self, layout: Layout, readings, t=None) -> tuple[Layout, np.ndarray]:
        """(as-built layout, corrected readings): what the estimators use.

        Refuses a calibration marked failed (:meth:`check_usable`).
        """
        self.check_usable()
        return self.as_built(layout), self.correct(readings, t)


def calibration_schema(version: int = CALIBRATION_VERSION) -> dict:
    """The JSON Schema of a calibration file of `version` (1 or 2)."""
    text = (
        resources.files("gfopt").joinpath(f"schema/calibration-v{version}.schema.json").read_text()
    )
    return json.loads(text)


def write_calibration(record: dict, path: str | Path) -> None:
    """Write a calibration record (``fit.to_dict()``) atomically, after validating it."""
    import jsonschema

    jsonschema.validate(record, calibration_schema(record.get("version", CALIBRATION_VERSION)))
    write_text_atomic(path, json.dumps(record, indent=2) + "\n")


def read_calibration(
    path: str | Path, layout: Layout | None = None, *, allow_failed: bool = False
) -> Calibration:
    """Read a calibration file; with `layout`, check that it belongs to it.

    Args:
        allow_failed: return a calibration marked failed instead of refusing it
            (to inspect it; it still refuses :meth:`Calibration.apply`).

    Raises:
        FormatError: not a version-1 or -2 gfopt calibration (the message names the field).
        GfoptError: a calibration of another layout (hash mismatch), or one
            marked failed (unless `allow_failed`).
    """
    import jsonschema

    where = str(path)
    try:
        record = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FormatError("no such calibration file", where=where) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(f"not a readable JSON file ({exc})", where=where) from None
    if not isinstance(record, dict) or record.get("format") != CALIBRATION_FORMAT:
        raise FormatError(
            f"not a gfopt calibration file (format != {CALIBRATION_FORMAT!r})", where=where
        )
    version = record.get("version")
    if version not in CALIBRATION_VERSIONS:
        raise FormatError(
            f"calibration version {version!r}; this gfopt reads versions "
            f"{', '.join(map(str, CALIBRATION_VERSIONS))}",
            where=where,
        )
    try:
        jsonschema.validate(record, calibration_schema(version))
    except jsonschema.ValidationError as exc:
        field = "/".join(str(p) for p in exc.absolute_path) or "(top level)"
        raise FormatError(f"{field}: {exc.message}", where=where) from None
    if version == 2:
        cal = _calibration_v2(record)
    else:
        cal = _calibration_v1(record)
    if layout is not None:
        try:
            cal.check_fits(layout)
        except GfoptError as exc:
            raise exc.located(where) from None
    if not allow_failed:
        try:
            cal.check_usable()
        except GfoptError as exc:
            raise exc.located(where) from None
    return cal


def _calibration_v2(record: dict) -> Calibration:
    elements = record["elements"]
    acc = [e for e in elements if e["kind"] == "accelerometer"]
    determined = all(e["position_m"] is not None for e in acc)
    gravity = record.get("gravity") or {}
    return Calibration(
        layout_hash=record["layout"]["content_hash"],
        layout_name=record["layout"]["name"],
        ids=tuple(e["id"] for e in elements),
        bias=np.array([e["bias"] for e in elements]),
        scale_factor=np.array([e["scale_factor"] for e in elements]),
        directions=np.array([e["direction"] for e in elements]),
        positions=np.array([e["position_m"] or e["nominal_position_m"] for e in elements]),
        positions_determined=determined,
        record=record,
        kinds=tuple(e["kind"] for e in elements),
        bias_drift=np.array([e["bias_drift"] for e in elements]),
        t_ref=float(record.get("t_ref_s", 0.0)),
        gravity=gravity.get("value_mps2"),
        status=record["status"],
        failures=tuple(record.get("failures", ())),
    )


def _calibration_v1(record: dict) -> Calibration:
    elements = record["elements"]
    determined = all(e["position_m"] is not None for e in elements)
    return Calibration(
        layout_hash=record["layout"]["content_hash"],
        layout_name=record["layout"]["name"],
        ids=tuple(e["id"] for e in elements),
        bias=np.array([e["bias_mps2"] for e in elements]),
        scale_factor=np.array([e["scale_factor"] for e in elements]),
        directions=np.array([e["direction"] for e in elements]),
        positions=np.array([e["position_m"] or e["nominal_position_m"] for e in elements]),
        positions_determined=determined,
        record=record,
    )
