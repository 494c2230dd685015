"""The result table of a sweep (Parquet or CSV) and its provenance, kept consistent on disk.

The table is one file, ``results.parquet`` or ``results.csv``, rewritten
atomically (a temporary file renamed over it) as rows arrive, at most once
per `flush_seconds` and at the end.  Whatever stops the sweep (Ctrl-C, a
killed client, a crash), the file on disk is a complete table of the rows
finished up to its last write.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

from gfopt._atomic import write_bytes_atomic, write_text_atomic
from gfopt.errors import GfoptError
from gfopt.sweep._kinds import TaskKind

__all__ = [
    "FORMATS",
    "META_COLUMNS",
    "RUN_COLUMNS",
    "ResultTable",
    "read_results",
    "write_provenance",
]

#: Rows of other code versions or other specs, kept apart from the result table.
SUPERSEDED_NAME = "superseded"

FORMATS = ("parquet", "csv")
#: Columns before a kind's parameters.
META_COLUMNS = (("index", int), ("key", str), ("status", str), ("error", str))
#: Columns after its results: how and where the row was computed (they vary between runs).
RUN_COLUMNS = (
    ("seconds", float),
    ("worker", str),
    ("jax_compiles", int),
    ("jax_cache_hits", int),
    ("code_version", str),
)
TABLE_NAME = "results"
PROVENANCE = "provenance.json"


def schema(kind: TaskKind):
    """The Arrow schema of `kind`'s rows."""
    import pyarrow as pa

    types = {int: pa.int64(), float: pa.float64(), str: pa.string(), bool: pa.bool_()}
    fields = [
        *META_COLUMNS,
        *((p.name, p.type) for p in kind.parameters),
        *((c.name, c.type) for c in kind.results),
        *RUN_COLUMNS,
    ]
    return pa.schema([(name, types[t]) for name, t in fields])


def table_path(directory: Path, name_or_fmt: str, fmt: str | None = None) -> Path:
    """``DIR/results.FMT`` (``table_path(d, fmt)``) or ``DIR/NAME.FMT``."""
    name, fmt = (TABLE_NAME, name_or_fmt) if fmt is None else (name_or_fmt, fmt)
    return Path(directory) / f"{name}.{fmt}"


def existing_format(directory: Path) -> str | None:
    found = [fmt for fmt in FORMATS if table_path(directory, fmt).exists()]
    if len(found) > 1:
        raise GfoptError(
            "holds both results.parquet and results.csv; keep one", where=str(directory)
        )
    return found[0] if found else None


def _read(path: Path, fmt: str, kind: TaskKind):
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    expected = schema(kind)
    try:
        if fmt == "parquet":
            table = pq.read_table(path)
        else:
            table = pcsv.read_csv(
                path,
                convert_options=pcsv.ConvertOptions(
                    column_types=expected, strings_can_be_null=True
                ),
            )
    except (OSError, pa.ArrowException) as exc:
        raise GfoptError(
            f"cannot read the result table ({' '.join(str(exc).split())})", where=str(path)
        ) from None
    if table.schema.names != expected.names:
        raise GfoptError(
            f"holds rows of another kind of sweep (columns "
            f"{', '.join(table.schema.names[4:7])}, ...); use another output folder",
            where=str(path),
        )
    return table.cast(expected)


def read_results(directory: str | Path):
    """The result table in `directory` as a pandas DataFrame, in task order.

    It holds one row per task of the spec that last ran there (rows of other
    code versions or specs are in ``superseded.parquet`` or ``.csv``).
    """
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    directory = Path(directory)
    fmt = existing_format(directory)
    if fmt is None:
        raise GfoptError("no results.parquet or results.csv here", where=str(directory))
    path = table_path(directory, fmt)
    if fmt == "parquet":
        table = pq.read_table(path)
    else:
        table = pcsv.read_csv(path, convert_options=pcsv.ConvertOptions(strings_can_be_null=True))
    return table.to_pandas().sort_values("index", kind="stable").reset_index(drop=True)


class ResultTable:
    """The rows of a sweep's output folder, old and new, keyed by task key.

    Args:
        directory: the output folder (created when the first rows are written).
        kind: the sweep's task kind (fixes the columns).
        fmt: ``parquet`` or ``csv``; ``None`` takes the existing table's format, else Parquet.
    """

    def __init__(self, directory: str | Path, kind: TaskKind, fmt: str | None = None) -> None:
        self.directory = Path(directory)
        if self.directory.exists() and not self.directory.is_dir():
            raise GfoptError("is not a directory", where=str(self.directory))
        found = existing_format(self.directory) if self.directory.is_dir() else None
        if fmt is not None and fmt not in FORMATS:
            raise GfoptError(f"unknown table format {fmt!r} (use parquet or csv)", where="format")
        if fmt is not None and found is not None and fmt != found:
            raise GfoptError(
                f"holds results.{found}; resume it as {found} or use another folder",
                where=str(self.directory),
            )
        self.fmt = fmt or found or "parquet"
        self.kind = kind
        self.path = table_path(self.directory, self.fmt)
        self.rows: dict[str, dict[str, Any]] = {}
        if found is not None:
            for row in _read(self.path, self.fmt, kind).to_pylist():
                self.rows[row["key"]] = row
        self.dirty = False

    def split(self, tasks) -> tuple[dict[str, int], list[str]]:
        """``(reindex, other)`` for the current `tasks`: key -> the task's index for the rows
        that are the spec's tasks; the keys of the rows that are not (other code, other spec)."""
        index = {t.key: t.index for t in tasks}
        reindex = {k: index[k] for k in self.rows if k in index}
        return reindex, [k for k in self.rows if k not in index]

    def prune(self, tasks) -> int:
        """Keep one row per task of `tasks`, at the task's index; move the other rows to
        ``superseded.FMT`` (with those already there).  Returns how many were moved."""
        reindex, other = self.split(tasks)
        for key, i in reindex.items():
            if self.rows[key]["index"] != i:
                self.rows[key] = {**self.rows[key], "index": i}
                self.dirty = True
        if other:
            path = table_path(self.directory, SUPERSEDED_NAME, self.fmt)
            old = (
                {r["key"]: r for r in _read(path, self.fmt, self.kind).to_pylist()}
                if path.exists()
                else {}
            )
            old.update((k, self.rows.pop(k)) for k in other)
            _write(path, self.fmt, self.kind, list(old.values()))
            self.dirty = True
        return len(other)

    def done_keys(self) -> set[str]:
        """Keys of the tasks that have an ``ok`` row (a rerun retries the error rows)."""
        return {k for k, r in self.rows.items() if r["status"] == "ok"}

    def add(self, row: dict[str, Any]) -> None:
        self.rows[row["key"]] = row
        self.dirty = True

    def prepare(self) -> None:
        """Load the writer now (pyarrow and the pandas it imports on first use: over a second
        of one core), so that the first flush does not take that from a busy worker."""
        _encode(self.fmt, self.kind, [])

    def flush(self) -> None:
        """Write every row, in task order, atomically (nothing when nothing changed)."""
        if not self.dirty:
            return

        _write(self.path, self.fmt, self.kind, list(self.rows.values()))
        self.dirty = False


def _encode(fmt: str, kind: TaskKind, rows: list[dict[str, Any]]) -> bytes:
    """`rows` sorted by index (then key), as the bytes of one table."""
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    ordered = sorted(rows, key=lambda r: (r["index"], r["key"]))
    table = pa.Table.from_pylist(ordered, schema=schema(kind))
    buf = io.BytesIO()
    if fmt == "parquet":
        pq.write_table(table, buf)
    else:
        pcsv.write_csv(table, buf)
    return buf.getvalue()


def _write(path: Path, fmt: str, kind: TaskKind, rows: list[dict[str, Any]]) -> None:
    """`rows` sorted by index (then key), as one table written atomically."""
    write_bytes_atomic(path, _encode(fmt, kind, rows))


def write_provenance(directory: Path, record: dict[str, Any]) -> None:
    """Write ``provenance.json``: the sweep, then one entry per run (the latest last)."""
    path = Path(directory) / PROVENANCE
    runs: list = []
    if path.exists():
        try:
            runs = json.loads(path.read_text(encoding="utf-8")).get("runs", [])
        except (OSError, ValueError, AttributeError):
            runs = []
    runs = [_settled(r) for r in runs if r.get("started") != record["run"]["started"]]
    runs.append(record["run"])
    out = {k: v for k, v in record.items() if k != "run"}
    out["runs"] = runs
    write_text_atomic(path, json.dumps(out, indent=2, default=str) + "\n")


def _settled(run: dict[str, Any]) -> dict[str, Any]:
    """A run recorded as running whose process is gone (killed) is marked interrupted."""
    if run.get("status") != "running":
        return run
    import os
    import socket

    pid, host = run.get("pid"), run.get("host")
    if host not in (None, socket.gethostname()) or not isinstance(pid, int):
        return run if isinstance(pid, int) else {**run, "status": "interrupted"}
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return {**run, "status": "interrupted", "note": "its process ended without finishing"}
    except PermissionError:
        pass
    return run


def run_status(directory: Path) -> list[str]:
    """The status of each run recorded in ``DIR/provenance.json`` (killed runs: interrupted)."""
    path = Path(directory) / PROVENANCE
    if not path.exists():
        return []
    runs = json.loads(path.read_text(encoding="utf-8")).get("runs", [])
    return [_settled(r).get("status", "?") for r in runs]
