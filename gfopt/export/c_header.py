"""The C99 coefficient header: a layout's estimator in SI units for one cube size.

The header is what a layout becomes on a microcontroller.  It holds the
least-squares estimator ``S = (J^T J)^-1 J^T`` and the coupling matrix
``C = S K`` so that, for readings ``a`` (m/s^2) and angular rate ``w`` (rad/s),

    [w_dot; p] = S a - C q(w),   q(w) = (wx^2, wy^2, wz^2, wx wy, wx wz, wy wz),

with ``w_dot`` in rad/s^2 and ``p`` (the specific force at the block's origin)
in m/s^2.  It also holds the map from each ADXL345's raw X/Y/Z registers to
the layout's signals and, on request, the same matrices in Q-format ``int32``.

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

import math
import os
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gfopt._atomic import write_text_atomic
from gfopt.errors import GfoptError
from gfopt.layout import Layout

__all__ = [
    "ADXL345_LSB_MPS2",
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
ADXL345_LSB_MPS2 = 3.9e-3 * 9.80665

_AXES = ("X", "Y", "Z")
#: Entries below this fraction of the matrix scale are round-off and written as 0.
_SNAP = 1e-12
_ROWS = ("wdot_x [rad/s^2]", "wdot_y [rad/s^2]", "wdot_z [rad/s^2]",
         "a_x [m/s^2]", "a_y [m/s^2]", "a_z [m/s^2]")
_COLUMNS_Q = ("wx^2", "wy^2", "wz^2", "wx*wy", "wx*wz", "wy*wz")


class ChipChannel(tuple):
    """(chip, axis, sign): signal comes from register `axis` (0=X..2=Z) of `chip`, times `sign`."""

    __slots__ = ()

    def __new__(cls, chip: int, axis: int, sign: int) -> "ChipChannel":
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
            raise GfoptError(f"cube edge must be a positive number of metres, got {edge_m}",
                             where="--edge")
        if layout.cube_edge is None:
            raise GfoptError("layout does not live on a cube; it cannot be rescaled",
                             where=layout.name)
        return layout.scaled_to(float(edge_m), "m")
    if layout.length_unit == "normalised":
        raise GfoptError("layout is normalised (L/2 = 1); give the cube edge in metres",
                         where="--edge")
    scale = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "in": 0.0254}[layout.length_unit]
    if scale == 1.0:
        return layout
    edge = None if layout.cube_edge is None else layout.cube_edge * scale
    return layout.replace(positions=layout.positions * scale, length_unit="m", cube_edge=edge)


def layout_coefficients(layout: Layout, edge_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(S (6, N), C (6, 6)) in SI units, float64, for `layout` on a cube of edge `edge_m`."""
    from gfopt.geometry import centripetal_matrix, estimator_matrix, regression_matrix

    metric = metric_layout(layout, edge_m)
    J = np.asarray(regression_matrix(metric.positions, metric.directions))
    if np.linalg.matrix_rank(J) < 6:
        raise GfoptError("regression matrix J has rank below 6; no estimator exists",
                         where=layout.name)
    S = np.asarray(estimator_matrix(J))
    K = np.asarray(centripetal_matrix(metric.positions, metric.directions))
    C = S @ K
    # Round-off (1e-16 relative) would hide exact zeros: a decoupled layout's
    # firmware skips the recursive terms only when its rows are exactly zero.
    s_tol = _SNAP * float(np.max(np.abs(S)))
    c_tol = s_tol * max(float(np.max(np.abs(K))), 1e-300)
    return np.where(np.abs(S) < s_tol, 0.0, S), np.where(np.abs(C) < c_tol, 0.0, C)


def fixed_point_frac_bits(matrix: np.ndarray) -> int:
    """The most fractional bits F with every ``round(x * 2^F)`` inside int32 (F <= 62)."""
    peak = float(np.max(np.abs(matrix))) if matrix.size else 0.0
    if peak == 0.0:
        return 30
    return min(62, int(math.floor(math.log2((2**31 - 1) / peak))))


#: ADXL345 full scale at full resolution: counts -4096..4095 (+-16 g).
_FULL_SCALE_COUNTS = 4096


def fixed_point_rate_format(metric: Layout, S: np.ndarray, C: np.ndarray,
                            sample_rate_hz: float) -> tuple[int, float]:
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
        raise GfoptError("the fixed-point estimator needs a sample rate above 1 Hz",
                         where="--rate")
    full = _FULL_SCALE_COUNTS * ADXL345_LSB_MPS2
    r_max = float(np.max(np.linalg.norm(metric.positions, axis=1)))
    rate_max = 4.0 * math.sqrt(full / r_max)
    c_max = float(np.max(np.abs(C)))
    bits = int(math.floor(math.log2((2**31 - 1) / (2 * rate_max * max(1.0, c_max)))))
    bound = float(np.max(np.abs(S).sum(1) * full + np.abs(C).sum(1) * rate_max**2))
    bits = min(bits, int(math.floor((62 - math.log2(4 * bound)) / 2)), 30)
    if bits <= 0:
        raise GfoptError(f"no fixed-point format holds rates up to {rate_max:.3g} rad/s",
                         where=metric.name)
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


def _matrix(name: str, ctype: str, matrix: np.ndarray, fmt, row_names, cols: str) -> list[str]:
    lines = [f"static const {ctype} {name}[6][{cols}] = {{"]
    for r, row in enumerate(matrix):
        body = ", ".join(fmt(v) for v in row)
        lines.append(f"    {{{body}}}, /* {row_names[r]} */")
    lines.append("};")
    return lines


def _guard(name: str) -> str:
    return "GFOPT_LAYOUT_" + re.sub(r"[^A-Za-z0-9]", "_", name).upper() + "_H"


def render_c_header(
    layout: Layout,
    *,
    edge_m: float | None,
    sample_rate_hz: float = 100.0,
    fixed_point: bool = False,
    chip_map: Mapping[str, Any] | None = None,
) -> str:
    """The C99 header for `layout` on a cube of edge `edge_m` metres.

    Args:
        layout: the layout; a normalised one needs `edge_m`.
        edge_m: cube edge in metres, or ``None`` for a layout already in a
            physical length unit.
        sample_rate_hz: the sample rate the firmware runs at (Hz, > 0).
        fixed_point: also emit Q-format ``int32`` copies of the matrices.
        chip_map: optional wiring, sensor id -> (chip, axis, sign).

    Returns:
        The header text.

    Raises:
        GfoptError: a normalised layout without an edge, a non-positive edge
            or rate, a rank-deficient layout, or a bad chip map.
    """
    import gfopt

    if (not isinstance(sample_rate_hz, (int, float)) or not math.isfinite(sample_rate_hz)
            or sample_rate_hz <= 0):
        raise GfoptError(f"sample rate must be a positive number of hertz, got {sample_rate_hz}",
                         where="--rate")
    metric = metric_layout(layout, edge_m)
    S, C = layout_coefficients(metric)
    channels = chip_channels(layout, chip_map)
    n = layout.n_sensors
    n_chips = max(ch.chip for ch in channels) + 1
    guard = _guard(layout.name)
    edge_text = "none" if metric.cube_edge is None else f"{metric.cube_edge:.9g} m"
    lines = [
        f"/* Generated by gfopt {gfopt.__version__}: do not edit.",
        f" * Layout: {layout.name} ({n} signals, {len(layout.chip_ids)} chips)",
        f" * Layout content hash (sha256 of the geometry as given): {layout.content_hash()}",
        f" * Cube edge: {edge_text}",
        f" * Geometry hash in metres (sha256, sent in the hello frame): {metric.content_hash()}",
        " *",
        " * Estimator (least squares, SI units):",
        " *   [wdot; p] = S a - C q(w)",
        " *   a    readings, m/s^2, one per signal in gfopt_sensor_ids order",
        " *   wdot angular acceleration, rad/s^2; w angular rate, rad/s",
        " *   p    specific force at the block origin, m/s^2",
        " *   q(w) = (wx^2, wy^2, wz^2, wx*wy, wx*wz, wy*wz), rad^2/s^2",
        " * Rows of gfopt_estimator and gfopt_centripetal: wdot_x, wdot_y, wdot_z, a_x, a_y, a_z.",
        " * Columns of gfopt_estimator: signals in gfopt_sensor_ids order.",
        " * Columns of gfopt_centripetal: q(w) in the order above.",
        " */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        "#include <stdint.h>",
        "",
        f"#define GFOPT_LAYOUT_NAME \"{layout.name}\"",
        f"#define GFOPT_LAYOUT_HASH \"{layout.content_hash()}\"",
        f"#define GFOPT_GEOMETRY_HASH \"{metric.content_hash()}\"",
        "/* First 8 bytes of the geometry hash (the layout at this cube size, in metres), as",
        " * sent in the protocol's hello frame so the host can check what the board runs. */",
        "#define GFOPT_GEOMETRY_HASH_BYTES {"
        + ", ".join(f"0x{b:02x}u" for b in bytes.fromhex(metric.content_hash()[:16])) + "}",
        f"#define GFOPT_NUM_SENSORS {n}",
        f"#define GFOPT_NUM_CHIPS {n_chips}",
        f"#define GFOPT_SAMPLE_RATE_HZ {_float_literal(sample_rate_hz)} /* Hz */",
        f"#define GFOPT_CUBE_EDGE_M {_float_literal(metric.cube_edge or 0.0)} /* m (0: not a cube) */",
        "/* ADXL345 full resolution: 3.9 mg per LSB, in m/s^2 per LSB. */",
        f"#define GFOPT_COUNT_TO_MPS2 {_float_literal(ADXL345_LSB_MPS2)}",
        "",
        "/* Signal ids, in the order of the estimator's columns. */",
        "static const char *const gfopt_sensor_ids[GFOPT_NUM_SENSORS] = {",
        "    " + ", ".join(f'"{s}"' for s in layout.ids),
        "};",
        "",
        "/* Estimator S, 6 x N: rows wdot (rad/s^2 per m/s^2, i.e. 1/m) then a (dimensionless). */",
    ]
    lines += _matrix("gfopt_estimator", "float", S, _float_literal, _ROWS, "GFOPT_NUM_SENSORS")
    lines += [
        "",
        "/* Coupling C = S K, 6 x 6: columns q(w) = (wx^2, wy^2, wz^2, wx*wy, wx*wz, wy*wz);",
        " * rows wdot (dimensionless) then a (m). All-zero rows 0-2 (3-5): the angular",
        " * (linear) part is non-recursive. */",
    ]
    lines += _matrix("gfopt_centripetal", "float", C, _float_literal, _ROWS, "6")
    lines += [
        "",
        "/* Wiring: signal i = sign * raw register (0 = DATAX, 1 = DATAY, 2 = DATAZ) of ADXL345",
        " * number chip. Chip k is on I2C bus k / 2 (bus 0 = I2C1 P0.0/P0.1, bus 1 = I2C2",
        " * P0.10/P0.11) at address 0x53 (k even, ALT ADDRESS low) or 0x1D (k odd). For a",
        " * triaxial chip, its X/Y/Z registers are the chip's elements j = 1, 2, 3 in layout",
        " * order, whose directions already give the mounting rotation. */",
        "typedef struct { uint8_t chip; uint8_t axis; int8_t sign; } gfopt_channel_t;",
        "static const gfopt_channel_t gfopt_chip_map[GFOPT_NUM_SENSORS] = {",
    ]
    for sensor, ch in zip(layout.ids, channels):
        lines.append(f"    {{{ch.chip}u, {ch.axis}u, {ch.sign:+d}}}, /* {sensor} = "
                     f"{'+' if ch.sign > 0 else '-'}chip {ch.chip} {_AXES[ch.axis]} */")
    lines.append("};")
    if fixed_point:
        counts = S * ADXL345_LSB_MPS2
        fs, fc, fn = (fixed_point_frac_bits(m) for m in (S, C, counts))
        lines += [
            "",
            "/* Fixed point: each matrix as int32 in Q(F): value = entry / 2^F. */",
            f"#define GFOPT_ESTIMATOR_Q_FRAC_BITS {fs}",
            f"#define GFOPT_CENTRIPETAL_Q_FRAC_BITS {fc}",
            f"#define GFOPT_ESTIMATOR_COUNTS_Q_FRAC_BITS {fn}",
            "#define GFOPT_HAVE_FIXED_POINT 1",
            "/* S in Q(GFOPT_ESTIMATOR_Q_FRAC_BITS), SI units as gfopt_estimator. */",
        ]
        rate_bits, rate_max = fixed_point_rate_format(metric, S, C, sample_rate_hz)
        lines += [
            "/* Fixed-point estimator (the firmware's raw-count path): w in",
            f" * Q(GFOPT_FIXED_RATE_FRAC_BITS) int32, |w| <= GFOPT_FIXED_RATE_MAX (4 x the rate at",
            " * which the outermost element reads 16 g); wdot, p and S a in",
            " * Q(2 * GFOPT_FIXED_RATE_FRAC_BITS) int64. */",
            f"#define GFOPT_FIXED_RATE_FRAC_BITS {rate_bits}",
            f"#define GFOPT_FIXED_RATE_MAX {_float_literal(rate_max)} /* rad/s */",
        ]
        fmt = lambda v: f"{int(v)}" if v != -(2**31) else "INT32_MIN"  # noqa: E731
        lines += _matrix("gfopt_estimator_q", "int32_t", _quantise(S, fs), fmt, _ROWS,
                         "GFOPT_NUM_SENSORS")
        lines.append("/* C in Q(GFOPT_CENTRIPETAL_Q_FRAC_BITS), SI units as gfopt_centripetal. */")
        lines += _matrix("gfopt_centripetal_q", "int32_t", _quantise(C, fc), fmt, _ROWS, "6")
        lines += [
            "/* S scaled to raw ADXL345 counts, Q(GFOPT_ESTIMATOR_COUNTS_Q_FRAC_BITS):",
            " * [wdot; p] = (sum_i entry * counts_i) / 2^F - C q(w). */",
        ]
        lines += _matrix("gfopt_estimator_counts_q", "int32_t", _quantise(counts, fn), fmt,
                         _ROWS, "GFOPT_NUM_SENSORS")
    lines += ["", f"#endif /* {guard} */", ""]
    return "\n".join(lines)


def write_c_header(layout: Layout, path: str | os.PathLike[str], **options: Any) -> None:
    """Render the header (see :func:`render_c_header`) and write it to `path` atomically."""
    text = render_c_header(layout, **options)
    write_text_atomic(path, text)
