"""Errors that gfopt reports to users as one line.

Every problem with user input (a file, a layout, an option) is raised as a
:class:`GfoptError`.  Its message names where the problem is (the file, the
sensor or item) and what it is; the CLI prints it on one line and exits with
status 2.
"""

from __future__ import annotations


class GfoptError(ValueError):
    """A user-facing error: bad input, a degenerate layout, an impossible option.

    Args:
        message: what is wrong, in plain words.
        where: the file, sensor or option the problem is in (may be empty).
    """

    def __init__(self, message: str, *, where: str = "") -> None:
        self.message = message
        self.where = where
        super().__init__(f"{where}: {message}" if where else message)

    def located(self, where: str) -> GfoptError:
        """Return the same error with `where` prefixed (e.g. the file name)."""
        inner = f"{where}: {self.where}" if self.where else where
        return type(self)(self.message, where=inner)


class LayoutError(GfoptError):
    """A layout that fails validation (bad numbers, duplicate ids, bad chip)."""


class RankDeficientError(GfoptError):
    """A layout whose regression matrix J has rank below 6."""


class FormatError(GfoptError):
    """A file that is not in a format gfopt reads, or misses fields."""
