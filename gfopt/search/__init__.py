"""Layout search: find the best sensor layout on a cube and say how far from optimal it is.

* :class:`SearchProblem` says what is searched for (elements or chips, mount
  set, alignment, objective, decoupling).
* :func:`search` runs it: cvxpy relaxation (bounds and seeds), batched
  multistart local search in JAX/optimistix with an augmented Lagrangian for
  decoupling, Newton polish, local swaps of discrete choices, exact
  enumeration of finite design spaces, and the exact symbolic check.
* :func:`relax` and :func:`certified_bound` are the convex relaxation and the
  dual certificate on their own; :func:`pareto_front` sweeps kappa against GDOP.

See ``docs/search.md`` for the method and the proofs.
"""

from gfopt.search._discrete import ExactResult, exact_search
from gfopt.search._mounts import MOUNTS, Mount, proper_axis_rotations
from gfopt.search._problem import DECOUPLE_MODES, MIN_CHIPS, OBJECTIVES, SearchProblem
from gfopt.search._relax import CandidateSet, Relaxation, candidate_set, certified_bound, relax
from gfopt.search._search import FEASIBLE_TOL, Bounds, SearchResult, analytic_bound, search

__all__ = [
    "DECOUPLE_MODES",
    "FEASIBLE_TOL",
    "MIN_CHIPS",
    "MOUNTS",
    "OBJECTIVES",
    "Bounds",
    "CandidateSet",
    "ExactResult",
    "Mount",
    "Relaxation",
    "SearchProblem",
    "SearchResult",
    "analytic_bound",
    "candidate_set",
    "certified_bound",
    "exact_search",
    "proper_axis_rotations",
    "relax",
    "search",
]

from gfopt.search._pareto import PARETO_WEIGHTS, front_rows, pareto_front, write_front

__all__ += ["PARETO_WEIGHTS", "front_rows", "pareto_front", "write_front"]
