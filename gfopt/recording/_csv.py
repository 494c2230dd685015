"""gfopt's recording CSV: one row per sample, one column per element, SI units.

Layout of a file (UTF-8; a leading byte-order mark is accepted and ignored)::

    # full_scale: a=156.9 g=34.87          <- optional comment lines first
    t,sample,segment,command,a_a1x,...,g_g1x,...
    0,0,-1,0,0.012,...

Columns, in any order:

``t``
    seconds, strictly increasing (required).
``sample``
    optional: the sample's index in the board's own count (0, 1, ...); a gap
    means samples the board did not deliver (``Recording.dropped``).
``segment``, ``command``
    optional (rate-table recordings): the pose or spin number (``-1`` between),
    and the table's commanded rate in rad/s.
``a_<id>``, ``g_<id>``
    the reading of accelerometer element ``<id>`` in m/s^2, of gyro element
    ``<id>`` in rad/s.

Comment lines before the header are ``# key: value``; the one key read is
``full_scale``, a list of ``name=value`` where name is ``a`` (every
accelerometer), ``g`` (every gyro) or a column name: the clip level in SI.  A
reading at or beyond its full scale is flagged clipped.  Without it the clip
levels are unknown (nothing is flagged), unless the caller gives defaults.

Bounded reads: the header line may be at most :data:`MAX_HEADER_BYTES` long and
the file at most ``MAX_BYTES`` (2 GiB), so a file without line breaks cannot
exhaust memory.  The CSV keeps 12 significant digits; HDF5 is exact.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from gfopt._atomic import write_text_atomic
from gfopt._csv import parse_row
from gfopt.errors import FormatError
from gfopt.recording._io import MAX_BYTES, FormatPlugin, Source
from gfopt.recording._recording import ACCELEROMETER, GYRO, Recording

__all__ = [
    "MAX_HEADER_BYTES",
    "PLUGIN",
    "PREFIX",
    "csv_columns",
    "detect",
    "read",
    "read_table",
    "write",
]

#: The longest header line read (bytes); longer is refused without reading on.
MAX_HEADER_BYTES = 1 << 20
#: The column prefix of each kind.
PREFIX = {ACCELEROMETER: "a_", GYRO: "g_"}
_KIND_OF_PREFIX = {v: k for k, v in PREFIX.items()}
#: Columns a recording may have besides the readings.
AUX_COLUMNS = ("t", "sample", "segment", "command")
_BOM = b"\xef\xbb\xbf"


def csv_columns(ids, kinds) -> list[str]:
    """Reading column names (``a_<id>``/``g_<id>``) for element ids and kinds."""
    return [PREFIX[k] + i for i, k in zip(ids, kinds)]


def detect(head: bytes) -> bool:
    """True when the first line that is not a comment is a header with a ``t`` column."""
    if head.startswith(_BOM):
        head = head[len(_BOM) :]
    for raw in head.split(b"\n")[:64]:
        line = raw.strip()
        if not line or line.startswith(b"#"):
            continue
        try:
            names = [c.strip() for c in line.decode("utf-8").split(",")]
        except UnicodeDecodeError:
            return False
        return "t" in names and all(n in AUX_COLUMNS or n[:2] in _KIND_OF_PREFIX for n in names)
    return False


def _rows(lines: np.ndarray) -> str:
    shown = ", ".join(str(int(v)) for v in lines[:5])
    more = f" (and {len(lines) - 5} more)" if len(lines) > 5 else ""
    return f"line{'s' if len(lines) > 1 else ''} {shown}{more}"


def _full_scale_items(text: str, where: str) -> dict[str, float]:
    out = {}
    for item in text.split():
        name, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = float("nan")
        if not sep or not (number > 0):
            raise FormatError(
                f"full_scale item {item!r}: expected name=positive number", where=where
            )
        out[name] = number
    return out


def read_table(
    source: Source,
    *,
    layout=None,
    expected: tuple[str, ...] | None = None,
    require: tuple[str, ...] = (),
    default_full_scale: dict[str, float] | None = None,
    layout_words: str | None = None,
) -> tuple[Recording, np.ndarray]:
    """The recording in a CSV file and the file line number of each sample.

    Args:
        layout: when given, the reading columns must be exactly its elements
            (``a_``/``g_`` by kind); the result is in the layout's order.
        expected: the exact column set (overrides the layout's, for the
            rate-table recordings of :mod:`gfopt.calibrate`).
        require: auxiliary columns that must be there (e.g. ``segment``).
        default_full_scale: clip level per kind when the file gives none.

    Raises:
        FormatError: one line naming the file (and line) and the problem.
    """
    where = source.where
    with source.open() as fh:
        header_line, comments, consumed = _header(fh, where)
        rest = fh.read(MAX_BYTES + 1)
    if len(rest) > MAX_BYTES:
        raise FormatError("larger than 2 GiB; not a recording gfopt reads", where=where)
    try:
        text = rest.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FormatError(
            f"cannot read recording (not UTF-8: {exc.reason} at byte {exc.start})", where=where
        ) from None
    header_no = consumed  # 1-based line number of the header
    names = [c.strip() for c in header_line.split(",")]
    kinds_wanted = (
        tuple(getattr(layout, "kinds", ()) or (ACCELEROMETER,) * layout.n_sensors) if layout else ()
    )
    if expected is None and layout is not None:
        expected = ("t", *csv_columns(layout.ids, kinds_wanted))
    _check_header(names, expected, require, layout, where, header_no, layout_words)
    body = [(header_no + n + 1, line) for n, line in enumerate(text.splitlines()) if line.strip()]
    if not body:
        raise FormatError("the recording has no samples", where=where)
    data = _parse_body(body, names, where)
    line_no = np.array([n for n, _ in body])
    columns = {name: data[:, i] for i, name in enumerate(names)}
    for name in names:
        bad = ~np.isfinite(columns[name])
        if bad.any():
            raise FormatError(
                f"column {name}: non-finite values at {_rows(line_no[bad])}", where=where
            )
    reading_names = [n for n in names if n not in AUX_COLUMNS]
    if layout is not None:
        reading_names = list(csv_columns(layout.ids, kinds_wanted))
    ids = tuple(n[2:] for n in reading_names)
    kinds = tuple(_KIND_OF_PREFIX[n[:2]] for n in reading_names)
    readings = (
        np.column_stack([columns[c] for c in reading_names])
        if reading_names
        else np.zeros((len(body), 0))
    )
    full_scale = _full_scales(comments, reading_names, kinds, default_full_scale or {}, where)
    t = columns["t"]
    back = np.flatnonzero(np.diff(t) <= 0)
    if len(back):
        raise FormatError(
            f"column t: times must increase strictly ({_rows(line_no[back + 1])})", where=where
        )
    dropped = None
    if "sample" in columns:
        sample = columns["sample"]
        step = np.diff(sample)
        bad = np.flatnonzero((sample != np.round(sample))[1:] | (step < 1)) + 1
        if (sample[0] != np.round(sample[0])) or sample[0] < 0:
            bad = np.r_[0, bad]
        if len(bad):
            raise FormatError(
                f"column sample: must be whole numbers >= 0 that increase ({_rows(line_no[bad])})",
                where=where,
            )
        dropped = np.concatenate([[0], step - 1]).astype(np.int64)
    segment = columns.get("segment")
    if segment is not None:
        bad = (segment != np.round(segment)) | (segment < -1)
        if bad.any():
            raise FormatError(
                f"column segment: must be -1 or a whole number >= 0 ({_rows(line_no[bad])})",
                where=where,
            )
        segment = segment.astype(np.int64)
    meta = {
        "header_line": header_no,
        "comment_lines": len(comments),
        "first_sample": int(columns["sample"][0]) if "sample" in columns else 0,
    }
    rec = Recording(
        t=t,
        ids=ids,
        kinds=kinds,
        readings=readings,
        dropped=dropped,
        full_scale=full_scale,
        segment=segment,
        command=columns.get("command"),
        source=where,
        format="csv",
        meta=meta,
    )
    return rec, line_no


def _header(fh, where: str) -> tuple[str, list[str], int]:
    """The header line, the comment lines before it, and the header's line number (bounded reads)."""
    comments, number = [], 0
    while True:
        raw = fh.readline(MAX_HEADER_BYTES + 1)
        number += 1
        if number == 1 and raw.startswith(_BOM):
            raw = raw[len(_BOM) :]
        if len(raw) > MAX_HEADER_BYTES:
            raise FormatError(
                f"line {number} is longer than {MAX_HEADER_BYTES} bytes; not a recording header",
                where=where,
            )
        if not raw:
            raise FormatError("empty recording (no header)", where=where)
        try:
            line = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise FormatError(
                f"line {number} is not UTF-8 text; not a recording CSV", where=where
            ) from None
        if line.lstrip().startswith("#"):
            comments.append(line.strip().lstrip("#").strip())
            continue
        if not line.strip():
            if number == 1:
                raise FormatError("empty recording (no header)", where=where)
            continue
        return line.rstrip("\r\n"), comments, number


def _check_header(names, expected, require, layout, where, header_no, layout_words) -> None:
    """Refuse missing, unexpected or duplicate columns (the message names them)."""
    at = f"{where}:{header_no}"
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise FormatError(f"duplicate column name {dup}", where=at)
    if "t" not in names:
        raise FormatError("missing column t (the time in s)", where=at)
    if expected is not None:
        missing = [c for c in (*expected, *require) if c not in names]
        allowed = (
            set(expected)
            | set(require)
            | ({"sample", "segment", "command"} if layout_words is None else set())
        )
        extra = [c for c in names if c not in allowed]
        if missing:
            why = layout_words or (
                f"layout {layout.name} has these elements" if layout is not None else "required"
            )
            raise FormatError(
                f"missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)} ({why})",
                where=at,
            )
        if extra:
            raise FormatError(
                f"unexpected column{'s' if len(extra) > 1 else ''} {', '.join(extra)} "
                + (
                    f"(layout {layout.name} has no such element)"
                    if layout is not None
                    else "(not expected)"
                ),
                where=at,
            )
    else:
        missing = [c for c in require if c not in names]
        if missing:
            raise FormatError(
                f"missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)}", where=at
            )
        odd = [n for n in names if n not in AUX_COLUMNS and n[:2] not in _KIND_OF_PREFIX]
        if odd:
            raise FormatError(
                f"unexpected column {odd[0]} (readings are a_<id> or g_<id>; others t, sample, segment, command)",
                where=at,
            )
        empty = [n for n in names if n[:2] in _KIND_OF_PREFIX and not n[2:]]
        if empty:
            raise FormatError(f"column {empty[0]!r} names no element", where=at)


def _parse_body(body: list[tuple[int, str]], names: list[str], where: str) -> np.ndarray:
    """The ``(T, columns)`` numbers; only when NumPy fails are lines read one by one to name the bad one."""
    try:
        data = np.loadtxt(
            io.StringIO("\n".join(line for _, line in body)),
            delimiter=",",
            ndmin=2,
            dtype=np.float64,
        )
    except ValueError:
        data = None
    if data is None or data.shape[1] != len(names):
        for n, line in body:
            parse_row(line.split(","), names, f"{where}:{n}")
        raise FormatError("cannot parse the recording", where=where)
    return data


def _full_scales(comments, names, kinds, defaults, where) -> np.ndarray:
    given: dict[str, float] = {}
    for comment in comments:
        key, sep, value = comment.partition(":")
        if sep and key.strip() == "full_scale":
            given.update(_full_scale_items(value, where))
    unknown = [k for k in given if k not in ("a", "g") and k not in names]
    if unknown:
        raise FormatError(f"full_scale names no column {unknown[0]!r}", where=where)
    out = []
    for name, kind in zip(names, kinds):
        short = PREFIX[kind][0]
        out.append(given.get(name, given.get(short, defaults.get(kind, np.inf))))
    return np.asarray(out, dtype=np.float64)


def read(source: Source, *, layout=None) -> Recording:
    """Read a recording CSV (module docstring)."""
    return read_table(source, layout=layout)[0]


def _format_number(values: np.ndarray, digits: int) -> np.ndarray:
    return np.char.mod(f"%.{digits}g", values)


def write(
    recording: Recording,
    path: str | os.PathLike[str],
    *,
    comments: bool = True,
    sample: bool | None = None,
) -> None:
    """Write `recording` as CSV, atomically.

    Args:
        comments: write the ``# full_scale:`` line when any clip level is known.
        sample: write the ``sample`` column (default: when samples were dropped).
    """
    rec = recording
    names = ["t"]
    cols: list[tuple[np.ndarray, str]] = [(rec.t, "%.12g")]
    if sample if sample is not None else rec.n_dropped > 0:
        first = (
            int(rec.meta.get("first_sample", 0))
            if isinstance(rec.meta.get("first_sample", 0), int)
            else 0
        )
        names.append("sample")
        cols.append((first + np.arange(rec.n_samples) + np.cumsum(rec.dropped), "%d"))
    if rec.segment is not None:
        names.append("segment")
        cols.append((rec.segment, "%d"))
    if rec.command is not None:
        names.append("command")
        cols.append((rec.command, "%.12g"))
    names += csv_columns(rec.ids, rec.kinds)
    buf = io.StringIO()
    finite = np.isfinite(rec.full_scale)
    if comments and finite.any():
        items = []
        for kind, short in ((ACCELEROMETER, "a"), (GYRO, "g")):
            idx = [i for i, k in enumerate(rec.kinds) if k == kind and finite[i]]
            if not idx:
                continue
            values = rec.full_scale[idx]
            if np.all(values == values[0]) and len(idx) == sum(k == kind for k in rec.kinds):
                items.append(f"{short}={float(values[0])!r}")
            else:
                items += [f"{PREFIX[kind]}{rec.ids[i]}={float(rec.full_scale[i])!r}" for i in idx]
        buf.write(f"# full_scale: {' '.join(items)}\n")
    buf.write(",".join(names) + "\n")
    if rec.n_channels:
        table = np.column_stack([c.astype(np.float64) for c, _ in cols] + [rec.readings])
    else:
        table = np.column_stack([c.astype(np.float64) for c, _ in cols])
    fmt = [f for _, f in cols] + ["%.12g"] * rec.n_channels
    np.savetxt(buf, table, fmt=fmt, delimiter=",")
    write_text_atomic(Path(path), buf.getvalue())


PLUGIN = FormatPlugin(
    name="csv",
    description="gfopt recording CSV (t[, sample, segment, command], a_<id>, g_<id>)",
    detect=detect,
    read=read,
    write=write,
)
