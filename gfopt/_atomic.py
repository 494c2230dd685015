"""Atomic file output: write to a temporary file beside the target, then rename."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from gfopt.errors import GfoptError

__all__ = ["atomic_open", "check_writable", "write_bytes_atomic", "write_text_atomic"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_writable(path: str | os.PathLike[str], *, where: str | None = None) -> None:
    """Raise now if `path` can never be written: it is a directory, or lies under a file.

    Commands call this before long work (a search) so that a bad output path
    fails at once; :func:`atomic_open` calls it before every write.  A missing
    parent directory is fine (it is created).

    Raises:
        GfoptError: naming `where` (default: the path).
    """
    target = Path(path)
    where = str(target) if where is None else where
    if target.is_dir():
        raise GfoptError("is a directory; give a file name", where=where)
    directory = target.parent
    blocker = next((p for p in (directory, *directory.parents) if p.exists()), None)
    if blocker is not None and not blocker.is_dir():
        raise GfoptError(f"cannot write: {blocker} is not a directory", where=where)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO]:
    """Open `path` for writing so that it appears whole or not at all.

    The content goes to a temporary file in the same directory, which is
    renamed over `path` only when the block ends without an exception; on an
    exception the temporary file is removed and `path` keeps its old content.
    The file gets the usual mode (0666 less the umask).

    Raises:
        GfoptError: `path` is a directory, lies under a file, or cannot be
            written (e.g. the disk is full); the message names the path.
    """
    target = Path(path)
    directory = target.parent
    where = str(target)
    check_writable(target)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
        # mkstemp makes the file private (0600); give it the mode a plain open() would.
        os.chmod(tmp, 0o666 & ~_umask())
    except OSError as exc:
        raise GfoptError(f"cannot write ({exc.strerror or exc})", where=where) from None
    try:
        with os.fdopen(
            fd, mode, **({} if "b" in mode else {"encoding": "utf-8", "newline": ""})
        ) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise GfoptError(f"cannot write ({exc.strerror or exc})", where=where) from None
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write `text` to `path` atomically."""
    with atomic_open(path, "w") as fh:
        fh.write(text)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write `data` to `path` atomically."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)
