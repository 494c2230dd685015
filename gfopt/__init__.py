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

__version__ = "0.1.0"

__all__ = [
    "FormatError",
    "GfoptError",
    "Layout",
    "LayoutError",
    "LayoutMetrics",
    "RankDeficientError",
    "analyse",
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
