"""gfopt: design, analysis and firmware export of gyro-free IMUs.

The public surface is re-exported here; import names from ``gfopt``.
"""

from gfopt.errors import FormatError, GfoptError, LayoutError, RankDeficientError
from gfopt.layout import Layout
from gfopt.geometry import (
    LayoutMetrics,
    analyse,
    centripetal_matrix,
    condition_number,
    coupling_matrix,
    estimator_matrix,
    gdop,
    gdop_lower_bound,
    gdop_parts,
    omega_products,
    regression_matrix,
    specific_force,
)

from gfopt import catalogue, interchange
from gfopt.interchange import read_layout, write_layout

__version__ = "0.1.0"


def __getattr__(name: str):
    # The exact layer imports sympy; load it on first use.
    if name == "symbolic":
        import importlib

        return importlib.import_module("gfopt.symbolic")
    raise AttributeError(f"module 'gfopt' has no attribute {name!r}")

__all__ = [
    "FormatError",
    "GfoptError",
    "Layout",
    "LayoutError",
    "LayoutMetrics",
    "RankDeficientError",
    "analyse",
    "catalogue",
    "interchange",
    "read_layout",
    "write_layout",
    "centripetal_matrix",
    "condition_number",
    "coupling_matrix",
    "estimator_matrix",
    "gdop",
    "gdop_lower_bound",
    "gdop_parts",
    "omega_products",
    "regression_matrix",
    "specific_force",
    "__version__",
]
