"""Recordings in HDF5 (h5py): exact, with every flag and annotation.

Layout of a file (all at the root group)::

    t           (T,)   float64   s
    readings    (T, N) float64   m/s^2 (accelerometers), rad/s (gyros)
    ids         (N,)   UTF-8 strings, element ids
    kinds       (N,)   UTF-8 strings, "accelerometer" | "gyro"
    clipped     (T, N) bool
    dropped     (T,)   int64
    full_scale  (N,)   float64 (inf: not known)
    segment     (T,)   int64    optional
    command     (T,)   float64  optional, rad/s

    attributes: format = "gfopt-recording", version = 1, source (str),
                meta (JSON text), annotations (JSON text)

The readings dataset is compressed (gzip, level 4).  h5py is imported only when
an HDF5 file is read or written.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np

from gfopt._atomic import check_writable, write_bytes_atomic
from gfopt.errors import FormatError, GfoptError
from gfopt.recording._io import FormatPlugin, Source
from gfopt.recording._recording import Recording

__all__ = ["HDF5_MAGIC", "PLUGIN", "VERSION", "detect", "read", "write"]

HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
VERSION = 1
_REQUIRED = ("t", "readings", "ids", "kinds")


def detect(head: bytes) -> bool:
    """True for an HDF5 file (its signature at offset 0)."""
    return head.startswith(HDF5_MAGIC)


def _json(value) -> str:
    return json.dumps(
        value,
        default=lambda o: (
            o.tolist()
            if isinstance(o, np.ndarray)
            else (o.item() if isinstance(o, np.generic) else str(o))
        ),
    )


def read(source: Source, *, layout=None) -> Recording:
    """Read a recording written by :func:`write`.

    Raises:
        FormatError: not HDF5, missing datasets, wrong shapes or values.
    """
    import h5py

    where = source.where
    try:
        with source.stream() as fh, h5py.File(fh, "r") as f:
            if f.attrs.get("format") != "gfopt-recording":
                raise FormatError(
                    "an HDF5 file but not a gfopt recording (attribute format is not "
                    "'gfopt-recording')",
                    where=where,
                )
            version = int(f.attrs.get("version", 0))
            if version > VERSION:
                raise FormatError(
                    f"recording version {version} is newer than this gfopt reads ({VERSION})",
                    where=where,
                )
            missing = [k for k in _REQUIRED if k not in f]
            if missing:
                raise FormatError(
                    f"missing dataset{'s' if len(missing) > 1 else ''} {', '.join(missing)}",
                    where=where,
                )
            get = {k: f[k][()] for k in f.keys() if isinstance(f[k], h5py.Dataset)}
            attrs = dict(f.attrs)
    except GfoptError:
        raise
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise FormatError(f"cannot read HDF5 recording ({exc})", where=where) from None

    def strings(key):
        return tuple(
            v.decode() if isinstance(v, bytes) else str(v) for v in np.asarray(get[key]).ravel()
        )

    try:
        meta = json.loads(attrs.get("meta", "{}"))
        annotations = json.loads(attrs.get("annotations", "{}"))
    except (TypeError, json.JSONDecodeError) as exc:
        raise FormatError(
            f"attribute meta or annotations is not JSON ({exc})", where=where
        ) from None
    rec = Recording(
        t=get["t"],
        ids=strings("ids"),
        kinds=strings("kinds"),
        readings=get["readings"],
        clipped=get.get("clipped"),
        dropped=get.get("dropped"),
        full_scale=get.get("full_scale"),
        segment=get.get("segment"),
        command=get.get("command"),
        source=where,
        format="hdf5",
        meta={**meta, "written_from": attrs.get("source", "")},
        annotations=annotations,
    )
    return rec if layout is None else rec.select(layout)


def write(recording: Recording, path: str | os.PathLike[str]) -> None:
    """Write `recording` to `path` (HDF5), atomically."""
    import h5py

    rec = recording
    target = Path(path)
    check_writable(target)
    buf = io.BytesIO()
    text = h5py.string_dtype("utf-8")
    with h5py.File(buf, "w") as f:
        f.attrs["format"] = "gfopt-recording"
        f.attrs["version"] = VERSION
        f.attrs["source"] = rec.source
        f.attrs["meta"] = _json(rec.meta)
        f.attrs["annotations"] = _json(rec.annotations)
        f.create_dataset("t", data=rec.t)
        f.create_dataset("readings", data=rec.readings, compression="gzip", compression_opts=4)
        f.create_dataset("ids", data=np.array(rec.ids, dtype=object), dtype=text)
        f.create_dataset("kinds", data=np.array(rec.kinds, dtype=object), dtype=text)
        f.create_dataset("clipped", data=rec.clipped, compression="gzip", compression_opts=4)
        f.create_dataset("dropped", data=rec.dropped)
        f.create_dataset("full_scale", data=rec.full_scale)
        if rec.segment is not None:
            f.create_dataset("segment", data=rec.segment)
        if rec.command is not None:
            f.create_dataset("command", data=rec.command)
    write_bytes_atomic(target, buf.getvalue())


PLUGIN = FormatPlugin(
    name="hdf5",
    description="gfopt recording in HDF5 (h5py): t, readings, ids, kinds, clipped, dropped, full_scale",
    detect=detect,
    read=read,
    write=write,
)
