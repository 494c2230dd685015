"""gfopt: design, analysis and firmware export of gyro-free IMUs.

The public surface is re-exported here; import names from ``gfopt``.

The names are loaded on first use (PEP 562), so that ``import gfopt`` and the
command line start without NumPy, JAX or sympy; ``from gfopt import Layout``
works as usual.  JAX is set up for gfopt (float64, the Layout as a pytree)
whenever it is imported, before or after gfopt: see :mod:`gfopt._jax`.
"""

from __future__ import annotations

import importlib

from gfopt import _jax

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_EXPORTS = {
    "FormatError": "gfopt.errors",
    "GfoptError": "gfopt.errors",
    "LayoutError": "gfopt.errors",
    "RankDeficientError": "gfopt.errors",
    "Layout": "gfopt.layout",
    "LayoutMetrics": "gfopt.geometry",
    "analyse": "gfopt.geometry",
    "centripetal_matrix": "gfopt.geometry",
    "condition_number": "gfopt.geometry",
    "coupling_matrix": "gfopt.geometry",
    "estimator_matrix": "gfopt.geometry",
    "gdop": "gfopt.geometry",
    "gdop_lower_bound": "gfopt.geometry",
    "gdop_parts": "gfopt.geometry",
    "omega_products": "gfopt.geometry",
    "regression_matrix": "gfopt.geometry",
    "specific_force": "gfopt.geometry",
    "read_layout": "gfopt.interchange",
    "write_layout": "gfopt.interchange",
}
#: Modules listed by ``dir(gfopt)``; any module of gfopt is an attribute once used
#: (``import gfopt; gfopt.geometry.analyse``), as when ``gfopt`` imported them all.
_SUBMODULES = ("catalogue", "errors", "geometry", "interchange", "layout", "symbolic")

__all__ = sorted([*_EXPORTS, "catalogue", "interchange", "__version__"])

_jax.configure_when_imported()


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    elif name.startswith("_"):
        raise AttributeError(f"module 'gfopt' has no attribute {name!r}")
    else:
        try:
            value = importlib.import_module(f"gfopt.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"gfopt.{name}":
                raise
            raise AttributeError(f"module 'gfopt' has no attribute {name!r}") from None
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS, *_SUBMODULES})
