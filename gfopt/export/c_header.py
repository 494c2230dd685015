"""The C99 coefficient header: a layout's estimator in SI units for one cube size.

The header is what a layout becomes on a microcontroller.  It holds the
least-squares estimator ``S = (J^T J)^-1 J^T`` and the coupling matrix
``C = S K`` so that, for readings ``a`` (m/s^2) and angular rate ``w`` (rad/s),

    [w_dot; p] = S a - C q(w),   q(w) = (wx^2, wy^2, wz^2, wx wy, wx wz, wy wz),

with ``w_dot`` in rad/s^2 and ``p`` (the specific force at the block's origin)
in m/s^2.  It also holds the map from each ADXL345's raw X/Y/Z registers to
the layout's signals and, on request, the same matrices in Q-format ``int32``.

With a :class:`gfopt.calibrate.Calibration` of one built unit, S and C are those
of the unit as built (:meth:`Calibration.as_built`) and the header also holds
each element's bias and scale correction, ``a_i' = (a_i - b_i) / (1 + s_i)``:
in m/s^2 for the float path, in raw counts (Q-format ``int32``) for the
integer path; the firmware's core applies them (``GFOPT_CALIBRATED``).

Chip-axis convention.  A layout element's direction is the body-frame
direction of the axis that produces that signal.  For a triaxial chip whose
three elements are ``j = 1, 2, 3`` in layout order, the chip's own X, Y and Z
registers *are* those three elements, each with sign ``+1``: mounting the chip
rotated (axes ``±`` body axes or any rotation) is already expressed by the
directions, so the raw register needs no sign.  Physical chips are numbered
``0..M-1`` in the order of the layout's chip ids; chip ``k`` sits on I2C bus
``k // 2`` at address ``0x53`` (even ``k``) or ``0x1D`` (odd ``k``).  A
single-axis layout, or one without chips, gets the identity map (signal ``i``
is raw channel ``i``: chip ``i // 3``, axis ``i % 3``, sign ``+1``) unless a
`chip_map` names, per signal, the chip, axis and sign it is wired to.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import string
from collections.abc import Mapping, Sequence
from importlib import resources
from typing import TYPE_CHECKING, Any

import numpy as np

from gfopt import units
from gfopt._atomic import write_text_atomic
from gfopt.errors import GfoptError
from gfopt.layout import Layout

if TYPE_CHECKING:
    from gfopt.calibrate import Calibration

__all__ = [
    "ADXL345_LSB_MPS2",
    "SCALE_CORRECTION_FRAC_BITS",
    "metric_layout",
    "ChipChannel",
    "chip_channels",
    "fixed_point_frac_bits",
    "fixed_point_rate_format",
    "layout_coefficients",
    "render_c_header",
    "write_c_header",
]

#: ADXL345 full-resolution scale: 3.9 mg per LSB, in m/s^2 per LSB.
ADXL345_LSB_MPS2 = units.mg_to_mps2(3.9)

_AXES = ("X", "Y", "Z")
#: Entries of S below this fraction of its scale are round-off and written as 0.
_SNAP = 1e-12
_ROWS = (
    "wdot_x [rad/s^2]",
    "wdot_y [rad/s^2]",
    "wdot_z [rad/s^2]",
    "a_x [m/s^2]",
    "a_y [m/s^2]",
    "a_z [m/s^2]",
)


class ChipChannel(tuple):
    """(chip, axis, sign): signal comes from register `axis` (0=X..2=Z) of `chip`, times `sign`."""

    __slots__ = ()

    def __new__(cls, chip: int, axis: int, sign: int) -> ChipChannel:
        return super().__new__(cls, (int(chip), int(axis), int(sign)))

    @property
    def chip(self) -> int:
        return self[0]

    @property
    def axis(self) -> int:
        return self[1]

    @property
    def sign(self) -> int:
        return self[2]


def _parse_channel(sensor: str, value: Any) -> ChipChannel:
    where = f"chip map entry {sensor}"
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 3:
        raise GfoptError("expected (chip, axis, sign)", where=where)
    chip, axis, sign = value
    if isinstance(axis, str):
        if axis.upper() not in _AXES:
            raise GfoptError(f"axis {axis!r} is not X, Y or Z", where=where)
        axis = _AXES.index(axis.upper())
    if not isinstance(chip, (int, np.integer)) or chip < 0:
        raise GfoptError(f"chip {chip!r} is not a non-negative integer", where=where)
    if axis not in (0, 1, 2):
        raise GfoptError(f"axis {axis!r} is not 0, 1 or 2", where=where)
    if sign not in (1, -1):
        raise GfoptError(f"sign {sign!r} is not +1 or -1", where=where)
    return ChipChannel(chip, axis, sign)


def chip_channels(layout: Layout, chip_map: Mapping[str, Any] | None = None) -> list[ChipChannel]:
    """The raw ADXL345 channel behind each signal, in layout order.

    See the module docstring for the convention.  `chip_map`, when given,
    maps every sensor id to ``(chip, axis, sign)`` with axis ``0..2`` or
    ``"X"/"Y"/"Z"`` and sign ``±1``; no two signals may share a channel.
    """
    if chip_map is not None:
        missing = [s for s in layout.ids if s not in chip_map]
        extra = [s for s in chip_map if s not in layout.ids]
        if missing or extra:
            raise GfoptError(
                f"chip map must name every sensor once (missing {missing}, unknown {extra})",
                where="chip map",
            )
        channels = [_parse_channel(s, chip_map[s]) for s in layout.ids]
    elif layout.chip_ids and all(c is not None for c in layout.chips):
        order = {chip: k for k, chip in enumerate(layout.chip_ids)}
        channels = []
        for i, chip in enumerate(layout.chips):
            j = layout.chip_members(chip).index(i)
            channels.append(ChipChannel(order[chip], j, 1))
    else:
        channels = [ChipChannel(i // 3, i % 3, 1) for i in range(layout.n_sensors)]
    seen: dict[tuple[int, int], str] = {}
    for sensor, ch in zip(layout.ids, channels):
        key = (ch.chip, ch.axis)
        if key in seen:
            raise GfoptError(
                f"chip {ch.chip} axis {_AXES[ch.axis]} is wired to both {seen[key]} and {sensor}",
                where="chip map",
            )
        seen[key] = sensor
    return channels


def metric_layout(layout: Layout, edge_m: float | None) -> Layout:
    """`layout` in metres: rescaled to a cube of edge `edge_m`, or converted from its unit."""
    if not isinstance(layout, Layout):
        raise GfoptError(f"expected a Layout, got {type(layout).__name__}", where="export")
    if edge_m is not None:
        if not isinstance(edge_m, (int, float)) or not math.isfinite(edge_m) or edge_m <= 0:
            raise GfoptError(
                f"cube edge must be a positive number of metres, got {edge_m}", where="--edge"
            )
        if layout.cube_edge is None:
            raise GfoptError(
                "layout does not live on a cube; it cannot be rescaled", where=layout.name
            )
        return layout.scaled_to(float(edge_m), "m")
    if layout.length_unit == "normalised":
        raise GfoptError(
            "layout is normalised (L/2 = 1); give the cube edge in metres", where="--edge"
        )
    scale = units.metres_per(layout.length_unit)
    if scale == 1.0:
        return layout
    edge = None if layout.cube_edge is None else layout.cube_edge * scale
    return layout.replace(positions=layout.positions * scale, length_unit="m", cube_edge=edge)


def layout_coefficients(
    layout: Layout, edge_m: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(S (6, N), C (6, 6)) in SI units, float64, for `layout` on a cube of edge `edge_m`.

    An entry of C at or below the decoupling tolerance of its part
    (:func:`gfopt.geometry.coupling_tolerance`, the one tolerance gfopt decides
    decoupling with) is written as an exact zero, so the firmware skips exactly
    the terms that gfopt calls decoupled.  Entries of S below 1e-12 of S's
    scale are round-off and written as zeros too (no decoupling decision).

    Raises:
        GfoptError: J has rank below 6 (the message names what is not observed).
    """
    from gfopt.geometry import (
        centripetal_matrix,
        check_rank,
        coupling_tolerance,
        estimator_matrix,
        regression_matrix,
    )

    metric = metric_layout(layout, edge_m)
    J = np.asarray(regression_matrix(metric.positions, metric.directions))
    check_rank(J, layout.name)
    S = np.asarray(estimator_matrix(J))
    K = np.asarray(centripetal_matrix(metric.positions, metric.directions))
    C = S @ K
    s_tol = _SNAP * float(np.max(np.abs(S)))
    tol_angular, tol_linear = coupling_tolerance(metric.positions)
    c_tol = np.array([tol_angular] * 3 + [tol_linear] * 3)[:, None]
    return np.where(np.abs(S) < s_tol, 0.0, S), np.where(np.abs(C) <= c_tol, 0.0, C)


def fixed_point_frac_bits(matrix: np.ndarray) -> int:
    """The most fractional bits F with every ``round(x * 2^F)`` inside int32 (F <= 62)."""
    peak = float(np.max(np.abs(matrix))) if matrix.size else 0.0
    if peak == 0.0:
        return 30
    return min(62, int(math.floor(math.log2((2**31 - 1) / peak))))


#: ADXL345 full scale at full resolution: counts -4096..4095 (+-16 g).
_FULL_SCALE_COUNTS = 4096


def fixed_point_rate_format(
    metric: Layout, S: np.ndarray, C: np.ndarray, sample_rate_hz: float
) -> tuple[int, float]:
    """(W, rate_max): w in Q(W) int32 and ``wdot``, ``p`` in Q(2W) int64 never overflow.

    ``rate_max`` is 4 x the angular rate at which the outermost element reads
    16 g of centripetal force (beyond it that chip saturates anyway).  W is
    the most fractional bits with ``2 * rate_max * max(1, |C|)`` inside int32
    (so each ``C_rc w_a`` fits too) and with the bound of ``S a - C q(w)`` for
    full-scale counts, times 4, inside int64 at Q(2W).

    Raises:
        GfoptError: a rate of 1 Hz or less (h must fit Q31), or no W > 0.
    """
    if sample_rate_hz <= 1.0:
        raise GfoptError("the fixed-point estimator needs a sample rate above 1 Hz", where="--rate")
    full = _FULL_SCALE_COUNTS * ADXL345_LSB_MPS2
    r_max = float(np.max(np.linalg.norm(metric.positions, axis=1)))
    rate_max = 4.0 * math.sqrt(full / r_max)
    c_max = float(np.max(np.abs(C)))
    bits = int(math.floor(math.log2((2**31 - 1) / (2 * rate_max * max(1.0, c_max)))))
    bound = float(np.max(np.abs(S).sum(1) * full + np.abs(C).sum(1) * rate_max**2))
    bits = min(bits, int(math.floor((62 - math.log2(4 * bound)) / 2)), 30)
    if bits <= 0:
        raise GfoptError(
            f"no fixed-point format holds rates up to {rate_max:.3g} rad/s", where=metric.name
        )
    return bits, rate_max


def _quantise(matrix: np.ndarray, frac_bits: int) -> np.ndarray:
    q = np.round(matrix * 2.0**frac_bits)
    return np.clip(q, -(2**31) + 1, 2**31 - 1).astype(np.int64)


def _float_literal(x: float) -> str:
    if x == 0.0:
        return "0.0f"
    text = f"{float(np.float32(x)):.9g}"
    if "e" not in text and "." not in text:
        text += ".0"
    return text + "f"


def _rows(matrix: np.ndarray, fmt) -> str:
    """Matrix rows as C initialisers, one per line, each named in a comment."""
    return "\n".join(
        f"    {{{', '.join(fmt(v) for v in row)}}}, /* {_ROWS[r]} */"
        for r, row in enumerate(matrix)
    )


def _guard(name: str) -> str:
    return "GFOPT_LAYOUT_" + re.sub(r"[^A-Za-z0-9]", "_", name).upper() + "_H"


def _template(name: str) -> string.Template:
    """A header template shipped with the package (``gfopt/export/templates/``)."""
    text = resources.files("gfopt.export").joinpath("templates", name).read_text()
    return string.Template(text)


def _int32_literal(v: int) -> str:
    return f"{int(v)}" if v != -(2**31) else "INT32_MIN"


def _fixed_point_block(
    metric: Layout,
    S: np.ndarray,
    C: np.ndarray,
    sample_rate_hz: float,
    scale_correction: np.ndarray | None,
) -> str:
    counts = S * ADXL345_LSB_MPS2
    fs, fc = fixed_point_frac_bits(S), fixed_point_frac_bits(C)
    # With a calibration the core folds k_i into the counts coefficients at init
    # (S diag(k)): their format leaves room for the largest k (and its rounding).
    folded = (
        counts
        if scale_correction is None
        else (np.abs(counts) * np.maximum(scale_correction, 1.0)[None, :] * (1.0 + 2.0**-20))
    )
    fn = fixed_point_frac_bits(folded)
    rate_bits, rate_max = fixed_point_rate_format(metric, S, C, sample_rate_hz)
    return _template("gfopt_layout_fixed.h.in").substitute(
        estimator_frac_bits=fs,
        centripetal_frac_bits=fc,
        counts_frac_bits=fn,
        rate_frac_bits=rate_bits,
        rate_max=_float_literal(rate_max),
        estimator_q_rows=_rows(_quantise(S, fs), _int32_literal),
        centripetal_q_rows=_rows(_quantise(C, fc), _int32_literal),
        estimator_counts_q_rows=_rows(_quantise(counts, fn), _int32_literal),
    )


#: k_i = 1 / (1 + s_i) in Q30 int32 on the integer path (k < 2).
SCALE_CORRECTION_FRAC_BITS = 30
#: Largest |bias| the integer path takes, in counts: the ADXL345's full scale (16 g).
_MAX_BIAS_COUNTS = _FULL_SCALE_COUNTS


def _checked_corrections(calibration: Calibration) -> tuple[np.ndarray, np.ndarray]:
    """(bias in m/s^2, k = 1 / (1 + s)), after checking that the integer path can hold them."""
    bias = np.asarray(calibration.bias, dtype=np.float64)
    scale = np.asarray(calibration.scale_factor, dtype=np.float64)
    for sensor, b, s in zip(calibration.ids, bias, scale):
        where = f"calibration element {sensor}"
        if not math.isfinite(b) or abs(b) >= _MAX_BIAS_COUNTS * ADXL345_LSB_MPS2:
            raise GfoptError(
                f"bias {b:g} m/s^2 is not finite or beyond the ADXL345's 16 g", where=where
            )
        if not math.isfinite(s) or not -0.5 < s < 1.0:
            raise GfoptError(f"scale-factor error {s:g} is outside (-0.5, 1)", where=where)
    return bias, 1.0 / (1.0 + scale)


def _calibration_text(calibration: Calibration) -> tuple[str, str]:
    """(what the calibration is, in one line; sha256 of its file content or '(none)')."""
    record = calibration.record
    text = f"unit of {calibration.layout_name}"
    if record is None:
        return text, "(none: not read from a file)"
    command = (record.get("provenance") or {}).get("command")
    if command:
        text += f", from `{command}`"
    digest = hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()
    return " ".join(text.split()).replace("*/", "* /"), digest  # one line, inside a comment


def _calibration_block(calibration: Calibration, bias: np.ndarray, k: np.ndarray) -> str:
    counts = bias / ADXL345_LSB_MPS2
    fb = min(30, fixed_point_frac_bits(counts))
    text, digest = _calibration_text(calibration)
    return _template("gfopt_layout_calibration.h.in").substitute(
        calibration_label=calibration.label,
        calibration_text=text,
        calibration_hash=digest,
        calibration_layout_hash=calibration.layout_hash,
        bias_mps2=", ".join(_float_literal(v) for v in bias),
        scale_correction=", ".join(_float_literal(v) for v in k),
        bias_counts_frac_bits=fb,
        scale_correction_frac_bits=SCALE_CORRECTION_FRAC_BITS,
        bias_counts_q=", ".join(_int32_literal(v) for v in _quantise(counts, fb)),
        scale_correction_q=", ".join(
            _int32_literal(v) for v in _quantise(k, SCALE_CORRECTION_FRAC_BITS)
        ),
    )


def _check_rate(sample_rate_hz) -> None:
    if (
        not isinstance(sample_rate_hz, (int, float))
        or not math.isfinite(sample_rate_hz)
        or sample_rate_hz <= 0
    ):
        raise GfoptError(
            f"sample rate must be a positive number of hertz, got {sample_rate_hz}", where="--rate"
        )


def _chip_map_rows(layout: Layout, channels: list[ChipChannel]) -> str:
    """The rows of ``gfopt_chip_map``: (chip, axis, sign) per sensor, with a comment."""
    return "\n".join(
        f"    {{{ch.chip}u, {ch.axis}u, {ch.sign:+d}}}, /* {sensor} = "
        f"{'+' if ch.sign > 0 else '-'}chip {ch.chip} {_AXES[ch.axis]} */"
        for sensor, ch in zip(layout.ids, channels)
    )


def render_c_header(
    layout: Layout,
    *,
    edge_m: float | None,
    sample_rate_hz: float = 100.0,
    fixed_point: bool = False,
    chip_map: Mapping[str, Any] | None = None,
    calibration: Calibration | None = None,
) -> str:
    """The C99 header for `layout` on a cube of edge `edge_m` metres.

    The text comes from ``templates/gfopt_layout.h.in`` (and
    ``gfopt_layout_fixed.h.in`` with `fixed_point`), filled in here.

    Args:
        layout: the layout; a normalised one needs `edge_m`.  Its gyro
            elements, if any, are left out (the firmware is gyro-free).
        edge_m: cube edge in metres, or ``None`` for a layout already in a
            physical length unit.
        sample_rate_hz: the sample rate the firmware runs at (Hz, > 0).
        fixed_point: also emit Q-format ``int32`` copies of the matrices.
        chip_map: optional wiring, sensor id -> (chip, axis, sign).
        calibration: the calibration of one built unit of `layout` at this
            size: the matrices become those of the unit as built and the
            header holds its per-element corrections
            (``templates/gfopt_layout_calibration.h.in``).  ``None``: the
            nominal layout, no corrections (the header is unchanged).

    Returns:
        The header text.

    Raises:
        GfoptError: a normalised layout without an edge, a non-positive edge
            or rate, a rank-deficient layout, a bad chip map, a calibration of
            another layout (or size), or corrections the integer path cannot
            hold (|bias| >= 16 g, scale-factor error outside (-0.5, 1)).
    """
    import gfopt

    _check_rate(sample_rate_hz)
    if layout.has_gyros:
        # The firmware is gyro-free: it reads the accelerometers alone.
        if calibration is not None:
            raise GfoptError(
                "a calibration of a board with gyros cannot go into the gyro-free header; "
                "export the accelerometer layout and calibrate it alone",
                where=layout.name,
            )
        layout = layout.accelerometers()
    metric = metric_layout(layout, edge_m)
    geometry, k, calibration_block = metric, None, ""
    if calibration is not None:
        geometry = calibration.as_built(metric)  # checks the layout hash first
        bias, k = _checked_corrections(calibration)
        calibration_block = _calibration_block(calibration, bias, k)
    S, C = layout_coefficients(geometry)
    channels = chip_channels(layout, chip_map)
    geometry_hash = metric.content_hash()
    return _template("gfopt_layout.h.in").substitute(
        version=gfopt.__version__,
        name=layout.name,
        n_sensors=layout.n_sensors,
        n_layout_chips=len(layout.chip_ids),
        n_chips=max(ch.chip for ch in channels) + 1,
        layout_hash=layout.content_hash(),
        geometry_hash=geometry_hash,
        geometry_hash_bytes=", ".join(f"0x{b:02x}u" for b in bytes.fromhex(geometry_hash[:16])),
        edge_text="none" if metric.cube_edge is None else f"{metric.cube_edge:.9g} m",
        guard=_guard(layout.name),
        sample_rate=_float_literal(sample_rate_hz),
        cube_edge=_float_literal(metric.cube_edge or 0.0),
        count_to_mps2=_float_literal(ADXL345_LSB_MPS2),
        sensor_ids=", ".join(f'"{sid}"' for sid in layout.ids),
        estimator_rows=_rows(S, _float_literal),
        centripetal_rows=_rows(C, _float_literal),
        chip_map_rows=_chip_map_rows(layout, channels),
        fixed_point=_fixed_point_block(geometry, S, C, sample_rate_hz, k) if fixed_point else "",
        calibration=calibration_block,
    )


def write_c_header(layout: Layout, path: str | os.PathLike[str], **options: Any) -> None:
    """Render the header (see :func:`render_c_header`) and write it to `path` atomically."""
    text = render_c_header(layout, **options)
    write_text_atomic(path, text)
