"""`gfopt` commands for the search area (registered on the shared app)."""

from __future__ import annotations

from gfopt.cli._app import app  # noqa: F401
