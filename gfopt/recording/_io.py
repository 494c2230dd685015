"""One `read_recording` for every format: small detect/read plugins in one table.

Each format plugin gives ``detect(head: bytes) -> bool`` (is this my format? It
sees the first :data:`HEAD_BYTES` bytes, after xz decompression) and
``read(source, layout) -> Recording``.  :func:`read_recording` tries the
detectors in table order unless ``format=`` names one; the file extension is
never consulted.  An xz-compressed file (recognised by its magic bytes) is
decompressed on the fly, whatever the format inside.
"""

from __future__ import annotations

import dataclasses
import io
import lzma
import os
from collections.abc import Callable
from pathlib import Path
from typing import IO

from gfopt.errors import FormatError, GfoptError
from gfopt.recording._recording import Recording

__all__ = [
    "FORMATS",
    "HEAD_BYTES",
    "MAX_BYTES",
    "FormatPlugin",
    "Source",
    "detect_format",
    "read_recording",
    "write_recording",
]

#: How much of a file the detectors see.
HEAD_BYTES = 65536
#: The largest recording (after decompression) a reader takes, so that a
#: corrupt or hostile file cannot exhaust memory: 2 GiB.
MAX_BYTES = 2 << 30
XZ_MAGIC = b"\xfd7zXZ\x00"


class Source:
    """A recording file opened for a reader: its name, head and (decompressed) bytes."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.where = str(self.path)
        self.name = self.path.name
        try:
            with open(self.path, "rb") as fh:
                magic = fh.read(len(XZ_MAGIC))
        except FileNotFoundError:
            raise FormatError("no such recording file", where=self.where) from None
        except IsADirectoryError:
            raise FormatError("is a directory, not a recording", where=self.where) from None
        except OSError as exc:
            raise FormatError(
                f"cannot read recording ({exc.strerror or exc})", where=self.where
            ) from None
        self.compressed = magic == XZ_MAGIC
        with self.open() as fh:
            self.head = self._read(fh, HEAD_BYTES)

    def open(self) -> IO[bytes]:
        """A binary stream of the content (decompressed when the file is xz)."""
        try:
            return lzma.open(self.path, "rb") if self.compressed else open(self.path, "rb")
        except OSError as exc:
            raise FormatError(
                f"cannot read recording ({exc.strerror or exc})", where=self.where
            ) from None

    def _read(self, fh: IO[bytes], limit: int) -> bytes:
        try:
            return fh.read(limit)
        except (lzma.LZMAError, EOFError) as exc:
            raise FormatError(f"corrupt xz compression ({exc})", where=self.where) from None
        except OSError as exc:
            raise FormatError(
                f"cannot read recording ({exc.strerror or exc})", where=self.where
            ) from None

    def data(self) -> bytes:
        """The whole content, at most :data:`MAX_BYTES` (a larger file is refused)."""
        with self.open() as fh:
            data = self._read(fh, MAX_BYTES + 1)
        if len(data) > MAX_BYTES:
            raise FormatError(
                f"larger than {MAX_BYTES >> 30} GiB; not a recording gfopt reads", where=self.where
            )
        return data

    def stream(self) -> IO[bytes]:
        """A seekable binary stream (the file itself, or the decompressed bytes)."""
        return io.BytesIO(self.data()) if self.compressed else self.open()


@dataclasses.dataclass(frozen=True)
class FormatPlugin:
    """One recording format: its name, what it is, and its detect/read (and write) functions."""

    name: str
    description: str
    detect: Callable[[bytes], bool]
    read: Callable[..., Recording]
    write: Callable[[Recording, Path], None] | None = None


def _plugins() -> dict[str, FormatPlugin]:
    from gfopt.recording import _csv, _hdf5, _mimu

    table = (_hdf5.PLUGIN, _mimu.PLUGIN, _csv.PLUGIN)  # most specific magic first
    return {p.name: p for p in table}


#: The formats, by name, in the order the detectors are tried.
FORMATS: dict[str, FormatPlugin] = {}


def _formats() -> dict[str, FormatPlugin]:
    if not FORMATS:
        FORMATS.update(_plugins())
    return FORMATS


def detect_format(path: str | os.PathLike[str]) -> str:
    """The name of the format of `path`, by content.

    Raises:
        FormatError: no format recognises it (the message lists those tried).
    """
    source = Source(path)
    return _detect(source)


def _detect(source: Source) -> str:
    formats = _formats()
    if not source.head:
        raise FormatError("empty file; not a recording", where=source.where)
    for name, plugin in formats.items():
        if plugin.detect(source.head):
            return name
    raise FormatError(
        f"not a recording gfopt reads (tried {', '.join(formats)}; give --format to force one)",
        where=source.where,
    )


def read_recording(
    path: str | os.PathLike[str], *, layout=None, format: str | None = None
) -> Recording:
    """Read a recording in any supported format (see :data:`FORMATS`).

    Args:
        path: the file; it may be xz-compressed.
        layout: when given, the columns get the layout's element ids and come
            in its order; a file that does not fit the layout is refused.
        format: a format name to force (skips detection).

    Raises:
        FormatError: one line naming the file and the problem.
    """
    formats = _formats()
    if format is not None and format not in formats:
        raise FormatError(
            f"unknown recording format {format!r} (known: {', '.join(formats)})", where="--format"
        )
    source = Source(path)
    name = format if format is not None else _detect(source)
    try:
        return formats[name].read(source, layout=layout)
    except GfoptError as exc:
        if exc.where.startswith(source.where) or exc.where.startswith(str(path)):
            raise
        raise exc.located(source.where) from None


def write_recording(
    recording: Recording, path: str | os.PathLike[str], *, format: str | None = None
) -> None:
    """Write `recording` atomically: HDF5 for ``.h5``/``.hdf5`` names, else gfopt's CSV.

    Args:
        format: ``"csv"`` or ``"hdf5"`` to choose regardless of the name.
    """
    path = Path(path)
    if format is None:
        format = "hdf5" if path.suffix.lower() in (".h5", ".hdf5") else "csv"
    plugin = _formats().get(format)
    if plugin is None or plugin.write is None:
        writable = [n for n, p in _formats().items() if p.write is not None]
        raise FormatError(
            f"cannot write format {format!r} (writable: {', '.join(writable)})", where=str(path)
        )
    plugin.write(recording, path)
