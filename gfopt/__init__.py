"""gfopt: design, analysis and firmware export of gyro-free IMUs.

The public surface is re-exported here; import names from ``gfopt``.

The names are loaded on first use (PEP 562), so that ``import gfopt`` and the
command line start without NumPy, JAX or sympy; ``from gfopt import Layout``
works as usual.  JAX is set up for gfopt (float64, the Layout as a pytree)
whenever it is imported, before or after gfopt: see :mod:`gfopt._jax`.
"""

from __future__ import annotations

from gfopt import _jax, _lazy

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


__getattr__, __dir__ = _lazy.lazy_exports(globals(), _EXPORTS, submodules=_SUBMODULES)
