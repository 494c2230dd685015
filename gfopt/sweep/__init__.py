"""Sweeps: many searches, simulations or tables at once, on Dask's distributed scheduler.

* :func:`load_spec` reads a TOML spec (a task kind and a grid whose Cartesian
  product gives the tasks) into a :class:`SweepSpec`; :data:`KINDS` are the
  task kinds (``search``, ``simulate``, ``table``, ``calibrate``) with their parameters.
* :func:`run_sweep` runs the tasks that the output folder has no row for, on an
  embedded cluster of local processes or on an existing ``dask scheduler``,
  and streams one row per task into ``results.parquet`` (or ``.csv``) with
  ``provenance.json`` beside it; :func:`read_results` reads the table back
  (one row per task of the spec, in grid order; rows of other code or specs
  go to ``superseded.FMT``).  :func:`plan_sweep` says what a run would do.
* :class:`Engine` maps a function over many inputs on the same engine (the
  studies' Monte Carlo runs through it).

Dask is imported only when a sweep runs.  See ``docs/sweep.md``.
"""

from gfopt.sweep._cluster import DEFAULT_MEMORY_LIMIT, available_cores
from gfopt.sweep._engine import (
    Engine,
    SweepPlan,
    SweepReport,
    add_engine_arguments,
    plan_sweep,
    run_sweep,
    validate_tasks,
)
from gfopt.sweep._kinds import KINDS, Column, Parameter, TaskKind
from gfopt.sweep._spec import SweepSpec, Task, load_spec, parse_spec
from gfopt.sweep._store import FORMATS, read_results, run_status
from gfopt.sweep._version import code_version
from gfopt.sweep._worker import run_task

__all__ = [
    "DEFAULT_MEMORY_LIMIT",
    "Engine",
    "FORMATS",
    "KINDS",
    "Column",
    "Parameter",
    "SweepPlan",
    "SweepReport",
    "SweepSpec",
    "Task",
    "TaskKind",
    "add_engine_arguments",
    "available_cores",
    "code_version",
    "load_spec",
    "parse_spec",
    "plan_sweep",
    "read_results",
    "run_status",
    "run_sweep",
    "run_task",
    "validate_tasks",
]
