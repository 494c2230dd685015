"""The calibration of one built unit: what it holds, how it corrects readings, its file.

A :class:`Calibration` holds, per element ``i``, the bias ``b_i`` (m/s^2),
the scale-factor error ``s_i``, the sensing direction ``theta_i`` and the
position ``r_i`` of the unit as built.  It corrects a reading as
``(a_i - b_i) / (1 + s_i)`` and hands the estimators the as-built layout
(``r_i``, ``theta_i``).  It belongs to one layout: the nominal layout in
metres, named by :meth:`gfopt.Layout.content_hash`.
"""

from __future__ import annotations

import dataclasses
import json
from importlib import resources
from pathlib import Path

import numpy as np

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
            name=f"{layout.name} as built",
            length_unit="m",
        )

    def correct(self, readings) -> np.ndarray:
        """``(a - b) / (1 + s)`` for readings ``(T, N)``."""
        a = np.asarray(readings, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != len(self.ids):
            raise GfoptError(
                f"readings have shape {a.shape}, expected (T, {len(self.ids)})", where="readings"
            )
        return (a - self.bias) / (1.0 + self.scale_factor)

    def apply(self, layout: Layout, readings) -> tuple[Layout, np.ndarray]:
        """(as-built layout, corrected readings): what the estimators use."""
        return self.as_built(layout), self.correct(readings)


def calibration_schema() -> dict:
    """The JSON Schema of a version-1 calibration file."""
    text = resources.files("gfopt").joinpath("schema/calibration-v1.schema.json").read_text()
    return json.loads(text)


def write_calibration(record: dict, path: str | Path) -> None:
    """Write a calibration record (``CalibrationFit.to_dict()``) atomically, after validating it."""
    import jsonschema

    jsonschema.validate(record, calibration_schema())
    write_text_atomic(path, json.dumps(record, indent=2) + "\n")


def read_calibration(path: str | Path, layout: Layout | None = None) -> Calibration:
    """Read a calibration file; with `layout`, check that it belongs to it.

    Raises:
        FormatError: not a version-1 gfopt calibration (the message names the field).
        GfoptError: a calibration of another layout (hash mismatch).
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
        raise FormatError(f"not a gfopt calibration file (format != {CALIBRATION_FORMAT!r})", where=where)
    if record.get("version") != CALIBRATION_VERSION:
        raise FormatError(
            f"calibration version {record.get('version')!r}; this gfopt reads version "
            f"{CALIBRATION_VERSION}",
            where=where,
        )
    try:
        jsonschema.validate(record, calibration_schema())
    except jsonschema.ValidationError as exc:
        field = "/".join(str(p) for p in exc.absolute_path) or "(top level)"
        raise FormatError(f"{field}: {exc.message}", where=where) from None
    elements = record["elements"]
    determined = all(e["position_m"] is not None for e in elements)
    cal = Calibration(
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
    if layout is not None:
        try:
            cal.check_fits(layout)
        except GfoptError as exc:
            raise exc.located(where) from None
    return cal
