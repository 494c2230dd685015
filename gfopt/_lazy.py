"""Names of a package loaded on first use (PEP 562), so that importing it stays cheap.

A package lists its public names and the private module each comes from; the
module is imported when a name is first read, and the value is kept in the
package's namespace (later reads are plain attribute reads)::

    _HOMES = {"gfopt.simulate._run": ("Run", "simulate"), ...}
    _EXPORTS = exports_by_name(_HOMES)
    __all__ = sorted(_EXPORTS)
    __getattr__, __dir__ = lazy_exports(globals(), _EXPORTS)

This module imports nothing but :mod:`importlib`: it is on the path of
``import gfopt`` and ``gfopt --help``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["exports_by_name", "lazy_exports"]


def exports_by_name(homes: Mapping[str, Iterable[str]]) -> dict[str, str]:
    """``{name: module}`` from ``{module: names}``."""
    return {name: module for module, names in homes.items() for name in names}


def lazy_exports(
    namespace: dict[str, Any],
    exports: Mapping[str, str],
    *,
    submodules: Iterable[str] | None = None,
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The package's ``__getattr__`` and ``__dir__``.

    Args:
        namespace: the package's ``globals()``; a loaded name is stored there.
        exports: public name -> the module that defines it.
        submodules: with it, any other public name is tried as a sub-module
            (``gfopt.geometry`` after a bare ``import gfopt``), and these are
            listed by ``dir()``; without it, only `exports` are found.

    Returns:
        ``(__getattr__, __dir__)``: the first raises :class:`AttributeError`
        for a name it cannot find, as a module does; the second lists the
        namespace, `exports` and `submodules`.
    """
    package = namespace["__name__"]
    listed = () if submodules is None else tuple(submodules)

    def missing(name: str) -> AttributeError:
        return AttributeError(f"module {package!r} has no attribute {name!r}")

    def __getattr__(name: str) -> Any:
        if name in exports:
            value = getattr(importlib.import_module(exports[name]), name)
        elif submodules is None or name.startswith("_"):
            raise missing(name)
        else:
            try:
                value = importlib.import_module(f"{package}.{name}")
            except ModuleNotFoundError as exc:
                if exc.name != f"{package}.{name}":
                    raise
                raise missing(name) from None
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *exports, *listed})

    return __getattr__, __dir__
